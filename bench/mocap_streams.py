"""Benchmark of the vendor-stream sources (Xsens MVN, Rokoko Studio, Noitom Axis), ONE JSON line.

Per source: CPU time to decode one datagram (or Axis text frame) into a canonical frame, median
and p99 over a replayed clip (the synthetic operator as MVN / Rokoko datagrams, an Axis Neuron
skeleton BVH with displacement as Axis binary and text), the datagram size, and the share of one
core a receiver at the vendor's usual rate would use (MVN 60-240 Hz, Rokoko 60-100 Hz, Axis
60-120 Hz; computed at 120 Hz for all).

Usage: python bench/mocap_streams.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from humdex.mocap import axis, rokoko, xsens
from humdex.mocap.body_model import Skeleton
from humdex.mocap.synthetic import body_pose


def _time(src, datagrams, text: bool = False) -> dict:
    times = []
    for data in datagrams:
        start = time.process_time_ns()
        ok = src.handle_stream_bytes(data) if text else src.handle_datagram(data)
        times.append((time.process_time_ns() - start) / 1e3)
        assert ok, src.health.errors
    t = np.array(times)
    return {
        "decode_us_p50": round(float(np.median(t)), 1),
        "decode_us_p99": round(float(np.percentile(t, 99)), 1),
        "bytes": int(np.median([len(d) for d in datagrams])),
        "core_share_at_120hz": round(float(np.median(t)) * 120 / 1e6, 4),
    }


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true")
    n = 200 if parser.parse_args().quick else 2000
    sk = Skeleton.from_height(1.75)
    frames = [body_pose(0.01 * k, sk) for k in range(n)]
    rng = np.random.default_rng(0)
    values = np.zeros((n, 6 * len(axis.AXIS_NEURON_JOINTS)))
    values[:, 1] = 100.0
    for j, row in enumerate(axis.AXIS_NEURON_JOINTS[1:], start=1):
        values[:, 6 * j : 6 * j + 3] = row[2]
    rot = np.r_[
        [c for j in range(len(axis.AXIS_NEURON_JOINTS)) for c in range(6 * j + 3, 6 * j + 6)]
    ]
    values[:, rot] = rng.normal(0, 15, (n, len(rot)))
    out = {
        "bench": "mocap_streams",
        "frames": n,
        "xsens": _time(
            xsens.XsensSource("127.0.0.1", 0),
            [xsens.encode_frame(f, k)[0] for k, f in enumerate(frames)],
        ),
        "rokoko": _time(
            rokoko.RokokoSource("127.0.0.1", 0),
            [rokoko.encode_frame(f, k)[0] for k, f in enumerate(frames)],
        ),
        "axis_binary_udp": _time(
            axis.AxisSource("127.0.0.1", 0, udp=True),
            [axis.encode_binary(v, k, displacement=True) for k, v in enumerate(values)],
        ),
        "axis_text_tcp": _time(
            axis.AxisSource("127.0.0.1", 0), [axis.encode_text(v) for v in values], text=True
        ),
        "note": "CPU time per datagram on this machine; noisy when other processes load it",
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
