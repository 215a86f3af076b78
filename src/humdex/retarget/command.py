"""The 35-D TWIST2 command from a G1 qpos stream.

command = [vx, vy, root z, roll, pitch, yaw rate, 29 joint targets]: the root's planar velocity in
its heading frame (the command carries no absolute position: the low-level policy tracks local
velocities), its height, roll and pitch (ZYX Euler: R = Rz(yaw) Ry(pitch) Rx(roll)), and the yaw
rate. Rates come from the real timestamps, never an assumed frame rate, and yaw differences are
wrapped to (-pi, pi] so a turn through +-180 degrees gives no spike.

Rates are estimated from the root trajectory by one causal filter, `RootRateFilter`, used by
both forms, so a motion retargeted offline and the same motion teleoperated live give the same
command: backward differences on the real time steps (yaw unwrapped), smoothed by a critically
damped second-order low-pass (two first-order stages with time constant `tau_s`, discretised
exactly for each step, so an irregular step changes nothing), then held inside the range of
rates TWIST2's reference motions reach (`TRAINED_RATES`). A raw difference of a mocap root is
dominated by the pelvis's own sway: on a 120 Hz jump the yaw rate jumps by several rad/s between
frames, which a real base would feel as jerk. The price is a lag of about 2 * tau_s.

Two forms: `build_commands` for a recorded motion (optional resampling to the 50 Hz of the
low-level controller first) and `CommandStream.update(t, qpos)` for the live loop.
`command_smoothness` measures what a command asks of the base (per-frame steps and jerk).
"""

from __future__ import annotations

import math

import numpy as np

from humdex.errors import HumdexError
from humdex.geometry import roll_pitch_yaw, roll_pitch_yaw_scalar, wrap_angle, wrap_angle_scalar

COMMAND_SIZE = 35
POLICY_RATE_HZ = 50.0
#: low-pass time constant of the rate filter (each of its two stages)
RATE_TAU_S = 0.05
#: (low, high) of vx, vy (m/s, heading frame) and yaw rate (rad/s) the commands are held in:
#: the 1st-99th percentiles the TWIST2 reference motions reach, rounded outward
TRAINED_RATES = {"vx": (-0.3, 1.3), "vy": (-0.5, 0.7), "yaw_rate": (-3.0, 3.0)}
_RATE_LOW = np.array([TRAINED_RATES[k][0] for k in ("vx", "vy", "yaw_rate")])
_RATE_HIGH = np.array([TRAINED_RATES[k][1] for k in ("vx", "vy", "yaw_rate")])


class CommandError(HumdexError):
    """A qpos stream that cannot become commands (shape, timestamps)."""


def _check(qpos: np.ndarray, timestamps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    qpos = np.asarray(qpos, dtype=float)
    timestamps = np.asarray(timestamps, dtype=float)
    if qpos.ndim != 2 or qpos.shape[1] != 36:
        raise CommandError(f"qpos must be (T, 36), got {qpos.shape}")
    if timestamps.shape != (len(qpos),):
        raise CommandError(f"timestamps must be ({len(qpos)},), got {timestamps.shape}")
    if len(qpos) and not np.all(np.diff(timestamps) > 0):
        raise CommandError("timestamps must be strictly increasing")
    if not np.isfinite(qpos).all() or not np.isfinite(timestamps).all():
        raise CommandError("qpos or timestamps contain NaN or infinity")
    return qpos, timestamps


def resample(qpos: np.ndarray, timestamps: np.ndarray, rate_hz: float = POLICY_RATE_HZ):
    """qpos at a fixed rate from the first to the last timestamp: positions and joints linearly,
    the root quaternion by slerp. Returns (timestamps (N,), qpos (N, 36))."""
    from scipy.spatial.transform import Rotation, Slerp

    qpos, timestamps = _check(qpos, timestamps)
    if len(qpos) < 2:
        return timestamps.copy(), qpos.copy()
    times = np.arange(timestamps[0], timestamps[-1] + 1e-9, 1.0 / rate_hz)
    out = np.empty((len(times), 36))
    for col in [0, 1, 2, *range(7, 36)]:
        out[:, col] = np.interp(times, timestamps, qpos[:, col])
    rots = Rotation.from_quat(qpos[:, [4, 5, 6, 3]])
    xyzw = Slerp(timestamps, rots)(times).as_quat()
    out[:, 3:7] = xyzw[:, [3, 0, 1, 2]]
    return times, out


class RootRateFilter:
    """Causal root-rate estimator: (t, x, y, yaw) samples -> (vx, vy, yaw rate) in the heading
    frame (see the module docstring). `tau_s=0` gives the raw backward differences and
    `bounded=False` skips the range, for comparison and exact inversion."""

    def __init__(self, tau_s: float = RATE_TAU_S, bounded: bool = True) -> None:
        if not tau_s >= 0:
            raise CommandError("the rate filter's time constant must be >= 0")
        self.tau_s = tau_s
        self.bounded = bounded
        self.reset()

    def reset(self) -> None:
        self._t: float | None = None
        self._xy = (0.0, 0.0)
        self._yaw = 0.0
        self._unwrapped = 0.0  # the yaw, continued through +-pi
        # world vx, vy, yaw rate and the heading (the unwrapped yaw) after each stage: the
        # heading that turns world velocities into the heading frame has the same lag as the
        # rates, so the commands integrate back to the (late) path without drift
        self._stage1 = [0.0, 0.0, 0.0, 0.0]
        self._stage2 = [0.0, 0.0, 0.0, 0.0]
        self.rates = (0.0, 0.0, 0.0)

    def update(self, t: float, x: float, y: float, yaw: float) -> tuple[float, float, float]:
        """The rates at sample `t`; a first or non-increasing sample leaves them unchanged."""
        if self._t is not None and t > self._t:
            dt = t - self._t
            turn = wrap_angle_scalar(yaw - self._yaw)
            self._unwrapped += turn
            raw = ((x - self._xy[0]) / dt, (y - self._xy[1]) / dt, turn / dt, self._unwrapped)
            a = 1.0 if self.tau_s == 0 else -math.expm1(-dt / self.tau_s)
            s1, s2 = self._stage1, self._stage2
            for i in range(4):
                s1[i] += a * (raw[i] - s1[i])
                s2[i] += a * (s1[i] - s2[i])
            c, s = math.cos(s2[3]), math.sin(s2[3])
            vx, vy = c * s2[0] + s * s2[1], -s * s2[0] + c * s2[1]
            rate = s2[2]
            if self.bounded:
                vx = min(max(vx, _RATE_LOW[0]), _RATE_HIGH[0])
                vy = min(max(vy, _RATE_LOW[1]), _RATE_HIGH[1])
                rate = min(max(rate, _RATE_LOW[2]), _RATE_HIGH[2])
            self.rates = (vx, vy, rate)
        if self._t is None:
            self._unwrapped = float(yaw)
            self._stage1[3] = self._stage2[3] = float(yaw)
        if self._t is None or t > self._t:
            self._t, self._xy, self._yaw = float(t), (float(x), float(y)), float(yaw)
        return self.rates


def build_commands(
    qpos: np.ndarray,
    timestamps: np.ndarray,
    resample_hz: float | None = None,
    tau_s: float = RATE_TAU_S,
    bounded: bool = True,
):
    """35-D commands of a recorded qpos stream: the live stream's rate filter run over it.

    Returns (timestamps, commands (N, 35)); N = T unless `resample_hz` resamples the stream first.
    """
    qpos, timestamps = _check(qpos, timestamps)
    if resample_hz is not None:
        timestamps, qpos = resample(qpos, timestamps, resample_hz)
    n = len(qpos)
    cmd = np.zeros((n, COMMAND_SIZE))
    if n == 0:
        return timestamps, cmd
    euler = roll_pitch_yaw(qpos[:, 3:7])
    rates = RootRateFilter(tau_s, bounded)
    cmd[:, [0, 1, 5]] = [
        rates.update(t, x, y, yaw)
        for t, x, y, yaw in zip(
            timestamps.tolist(),
            qpos[:, 0].tolist(),
            qpos[:, 1].tolist(),
            euler[:, 2].tolist(),
            strict=True,
        )
    ]
    cmd[:, 2] = qpos[:, 2]
    cmd[:, 3] = euler[:, 0]
    cmd[:, 4] = euler[:, 1]
    cmd[:, 6:] = qpos[:, 7:]
    return timestamps, cmd


class CommandStream:
    """Live form for the teleop loop: `update(t, qpos)` -> the 35-D command of that instant.

    Rates come from `RootRateFilter` over the real time since the previous sample, so a late or
    early tick gives the right velocity. The first sample (and any with a non-increasing
    timestamp) keeps the previous rates (zero at first). Non-finite input raises instead of
    sending NaN.
    """

    def __init__(self, tau_s: float = RATE_TAU_S, bounded: bool = True) -> None:
        self._rates = RootRateFilter(tau_s, bounded)

    def reset(self) -> None:
        self._rates.reset()

    def update(self, t: float, qpos: np.ndarray) -> np.ndarray:
        qpos = np.asarray(qpos, dtype=float)
        if qpos.shape != (36,) or not np.isfinite(qpos).all() or not np.isfinite(t):
            raise CommandError("qpos must be 36 finite values and t finite")
        roll, pitch, yaw = roll_pitch_yaw_scalar(*qpos[3:7].tolist())
        vx, vy, rate = self._rates.update(float(t), float(qpos[0]), float(qpos[1]), yaw)
        cmd = np.empty(COMMAND_SIZE)
        cmd[0], cmd[1] = vx, vy
        cmd[2] = qpos[2]
        cmd[3] = roll
        cmd[4] = pitch
        cmd[5] = rate
        cmd[6:] = qpos[7:]
        return cmd


def command_smoothness(commands: np.ndarray, timestamps: np.ndarray) -> dict:
    """What a command stream asks of the base: per rate (vx, vy, yaw_rate) its p1/p99, the
    largest change between consecutive commands and the jerk (the rate's second derivative on
    the real time steps: m/s^3, rad/s^3) as RMS and p99 of its magnitude."""
    commands = np.asarray(commands, dtype=float)
    t = np.asarray(timestamps, dtype=float)
    out = {}
    for name, col in (("vx", 0), ("vy", 1), ("yaw_rate", 5)):
        rate = commands[:, col]
        entry = {
            "p1": round(float(np.percentile(rate, 1)), 3),
            "p99": round(float(np.percentile(rate, 99)), 3),
            "max_step": round(float(np.abs(np.diff(rate)).max()), 3) if len(rate) > 1 else 0.0,
        }
        if len(rate) > 2:
            jerk = np.gradient(np.gradient(rate, t), t)
            entry["jerk_rms"] = round(float(np.sqrt(np.mean(jerk**2))), 2)
            entry["jerk_p99"] = round(float(np.percentile(np.abs(jerk), 99)), 2)
        out[name] = entry
    return out


class CommandBuilder(CommandStream):
    """Both forms behind one name: `build(qpos, timestamps)` for a recording and, inherited from
    CommandStream, `update(t, qpos)` for the live loop (the same rate filter)."""

    def build(self, qpos: np.ndarray, timestamps: np.ndarray, resample_hz: float | None = None):
        return build_commands(qpos, timestamps, resample_hz, self._rates.tau_s, self._rates.bounded)


def integrate_commands(
    commands: np.ndarray,
    timestamps: np.ndarray,
    xy0=(0.0, 0.0),
    yaw0: float = 0.0,
    scheme: str = "trapezoid",
) -> tuple[np.ndarray, np.ndarray]:
    """Root path (T, 2) and yaw (T,) obtained by integrating commands: the inverse of building
    them (used to check the builder, and to preview what the policy will be asked to do).

    "backward" is exact for unfiltered, unbounded rates (tau_s=0: v_k = (p_k - p_{k-1}) / dt in
    the heading frame of sample k); filtered rates integrate to the path about 2 * tau_s late.
    """
    commands = np.asarray(commands, dtype=float)
    timestamps = np.asarray(timestamps, dtype=float)
    n = len(commands)
    yaw = np.empty(n)
    xy = np.empty((n, 2))
    yaw[0], xy[0] = yaw0, xy0
    dt = np.diff(timestamps)
    if scheme == "trapezoid":
        yaw[1:] = yaw0 + np.cumsum(0.5 * (commands[1:, 5] + commands[:-1, 5]) * dt)
    else:
        yaw[1:] = yaw0 + np.cumsum(commands[1:, 5] * dt)
    c, s = np.cos(yaw), np.sin(yaw)
    world = np.stack(
        [c * commands[:, 0] - s * commands[:, 1], s * commands[:, 0] + c * commands[:, 1]], axis=1
    )
    if scheme == "trapezoid":
        xy[1:] = np.asarray(xy0) + np.cumsum(0.5 * (world[1:] + world[:-1]) * dt[:, None], axis=0)
    else:
        xy[1:] = np.asarray(xy0) + np.cumsum(world[1:] * dt[:, None], axis=0)
    return xy, wrap_angle(yaw)
