"""Sources named on the command line, e.g. `vmc://127.0.0.1:39539`, `bvh:walk.bvh`,
`manus://127.0.0.1:8000`, `keypoints:glove.npy`, `openxr+redis://127.0.0.1:6379`, `synthetic`.

Options follow a `?`: `bvh:walk.bvh?loop=1`, `keypoints:glove.npy?rate=30&side=right&format=
mediapipe21`, `manus://127.0.0.1:8000?left=SERIAL&right=SERIAL&connect=1`,
`vdmocap:/path/to/libSDK.so`, `vdhand-csv:glove.csv`.

Vendor suits streaming live: `xsens://127.0.0.1:9763` (MVN network streamer, UDP),
`axis://HOST:7001` (Axis BVH text over TCP, Axis is the server), `axis+udp://127.0.0.1:7002`
(binary over UDP), `rokoko://127.0.0.1:14043` (Studio JSON over UDP); `--hands body` takes the
finger joints those streams carry.
"""

from __future__ import annotations

from urllib.parse import parse_qs, urlparse

from humdex.errors import ConfigError
from humdex.mocap.base import MocapSource

BODY_SCHEMES = (
    "synthetic",
    "vmc://HOST:PORT",
    "bvh:FILE",
    "xsens://HOST:PORT",
    "axis://HOST:PORT",
    "axis+udp://HOST:PORT",
    "rokoko://HOST:PORT",
)
HAND_SCHEMES = (
    "synthetic",
    "body",
    "manus://HOST:PORT",
    "openxr+redis://HOST:PORT",
    "keypoints:FILE",
    "vdhand-csv:FILE",
    "vdmocap:SDK_LIBRARY",
    "none",
)


def _split(uri: str) -> tuple[str, str, dict[str, str]]:
    scheme, sep, rest = uri.partition(":")
    if not sep:
        return uri, "", {}
    path, _, query = rest.partition("?")
    options = {k: v[-1] for k, v in parse_qs(query).items()}
    return scheme, path, options


def _host_port(uri: str, default_port: int) -> tuple[str, int]:
    parsed = urlparse(uri.split("?")[0])
    try:
        return parsed.hostname or "127.0.0.1", parsed.port or default_port
    except ValueError as exc:
        raise ConfigError(f"bad port in {uri!r}") from exc


#: the `?name=value` options each scheme understands; any other name is a typo, refused
SCHEME_OPTIONS = {
    "bvh": {"loop", "profile"},
    "manus": {"left", "right", "connect"},
    "keypoints": {"rate", "side", "format", "loop"},
    "vdhand-csv": {"side", "loop"},
    "xsens": {"character"},
    "axis": {"skeleton"},
    "axis+udp": {"skeleton"},
    "rokoko": {"actor"},
}
_TRUE, _FALSE = ("1", "true", "yes", "on"), ("0", "false", "no", "off")


def _check_options(uri: str, scheme: str, options: dict[str, str]) -> dict[str, str]:
    unknown = set(options) - SCHEME_OPTIONS.get(scheme, set())
    if unknown:
        allowed = ", ".join(sorted(SCHEME_OPTIONS.get(scheme, ()))) or "none"
        raise ConfigError(
            f"{uri!r}: unknown option {', '.join(sorted(unknown))} (allowed: {allowed})"
        )
    if options.get("side", "right") not in ("left", "right"):
        raise ConfigError(f"{uri!r}: side must be left or right, got {options['side']!r}")
    return options


def _flag(options: dict[str, str], name: str, default: bool = False) -> bool:
    value = options.get(name, "1" if default else "0").lower()
    if value not in _TRUE + _FALSE:
        raise ConfigError(
            f"option {name}={options[name]!r}: expected 1/0, true/false, yes/no or on/off"
        )
    return value in _TRUE


def _rate(options: dict[str, str], default: float) -> float:
    try:
        return float(options.get("rate", default))
    except ValueError:
        raise ConfigError(f"option rate={options['rate']!r}: expected a number of Hz") from None


def open_body_source(uri: str, skeleton=None, synthetic=None) -> MocapSource:
    """A body source (not yet started) for a CLI URI."""
    scheme, path, options = _split(uri)
    _check_options(uri, scheme, options)
    if scheme == "synthetic":
        return synthetic
    if scheme == "vmc":
        from humdex.mocap.vmc import DEFAULT_PORT, VmcSource

        host, port = _host_port(uri, DEFAULT_PORT)
        return VmcSource(host, port, skeleton=skeleton)
    if scheme == "bvh":
        from humdex.mocap.replay import BvhReplay

        return BvhReplay(path, loop=_flag(options, "loop"), profile=options.get("profile", "auto"))
    if scheme in VENDOR_STREAMS:
        return open_vendor_stream(uri)
    raise ConfigError(f"unknown body source {uri!r}; use one of {', '.join(BODY_SCHEMES)}")


VENDOR_STREAMS = ("xsens", "axis", "axis+udp", "rokoko")


def open_vendor_stream(uri: str) -> MocapSource:
    """The body source of a vendor-stream URI (xsens://, axis://, axis+udp://, rokoko://)."""
    scheme, _, options = _split(uri)
    _check_options(uri, scheme, options)
    if scheme == "xsens":
        from humdex.mocap.xsens import DEFAULT_PORT, XsensSource

        host, port = _host_port(uri, DEFAULT_PORT)
        return XsensSource(host, port, character=_int_option(options, "character", 0, 255))
    if scheme == "rokoko":
        from humdex.mocap.rokoko import DEFAULT_PORT, RokokoSource

        host, port = _host_port(uri, DEFAULT_PORT)
        return RokokoSource(host, port, actor=options.get("actor"))
    from humdex.mocap.axis import TCP_PORT, UDP_PORT, AxisSource

    udp = scheme == "axis+udp"
    host, port = _host_port(uri, UDP_PORT if udp else TCP_PORT)
    return AxisSource(host, port, udp=udp, skeleton=options.get("skeleton"))


def _int_option(options: dict[str, str], name: str, low: int, high: int) -> int:
    value = options.get(name, str(low))
    if not value.isdigit() or not low <= int(value) <= high:
        raise ConfigError(f"option {name}={value!r}: expected a whole number {low}..{high}")
    return int(value)


def open_hand_source(uri: str | None, synthetic=None, body=None) -> MocapSource | None:
    """A hand source (not yet started) for a CLI URI; None for `none`. `body` is the body
    source, whose finger joints `body` takes (a vendor stream that carries them)."""
    if uri in (None, "", "none"):
        return None
    scheme, path, options = _split(uri)
    _check_options(uri, scheme, options)
    if scheme == "synthetic":
        return synthetic.hands
    if scheme == "body":
        if body is None or not hasattr(body, "hands"):
            raise ConfigError(
                "--hands body takes the fingers of a vendor-stream body source "
                "(xsens://, axis://, axis+udp://, rokoko://); this --body has none"
            )
        return body.hands
    if scheme == "manus":
        from humdex.mocap.manus import DEFAULT_PORT, ManusSource

        host, port = _host_port(uri, DEFAULT_PORT)
        serials = {options[s]: s for s in ("left", "right") if s in options}
        return ManusSource(host, port, serials=serials, connect=_flag(options, "connect"))
    if scheme == "openxr+redis":
        from humdex.mocap.openxr_redis import OpenXRRedisSource

        return OpenXRRedisSource("redis:" + uri.split(":", 1)[1].split("?")[0])
    if scheme == "keypoints":
        from humdex.mocap.replay import KeypointReplay

        return KeypointReplay(
            path,
            rate_hz=_rate(options, 30.0),
            format=options.get("format", "mediapipe21"),
            side=options.get("side", "right"),
            loop=_flag(options, "loop", True),
        )
    if scheme == "vdhand-csv":
        import numpy as np

        from humdex.mocap.replay import KeypointReplay
        from humdex.mocap.vdmocap import load_vdhand_csv

        times, points = load_vdhand_csv(path)
        rate = 1.0 / float(np.median(np.diff(times))) if len(times) > 1 else 60.0
        pts = points if points.shape[1] == 2 else points[:, 0]
        return KeypointReplay(
            points=pts,
            rate_hz=rate,
            format="vdhand20",
            side=options.get("side", "right"),
            loop=_flag(options, "loop", True),
        )
    if scheme == "vdmocap":
        from humdex.mocap.vdmocap import VdSdkSource

        return VdSdkSource(path or None)
    raise ConfigError(f"unknown hand source {uri!r}; use one of {', '.join(HAND_SCHEMES)}")
