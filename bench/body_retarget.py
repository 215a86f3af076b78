"""Whole-body retargeting benchmark: IK speed (frames/s, per-frame latency) and quality
(limb-direction error), against plain mink with the same targets measured in the same run, and
the base command's smoothness (per-frame steps and jerk of vx, vy, yaw rate) before and after
the rate filter.

    python bench/body_retarget.py [--runs 5] [--clips a.bvh b.bvh] [--gmr PATH]

Prints ONE JSON line. One thread (single-threaded BLAS; --pin also pins it to one CPU); file
loading excluded. IK throughput = retarget_motion over the whole clip (targets + IK).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from _common import pin_one_core  # noqa: E402

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data" / "mocap"
DEFAULT_CLIPS = [SHARED / "cmu_01_01.bvh", SHARED / "bandai1_bow_active_001.bvh"]
TARGETS = {"frames_per_second": 3500.0, "p99_latency_ms": 0.5, "mean_deg": 3.0, "p95_deg": 7.5,
           "min_root_height_m": 0.4}


def quality(motion, qpos, keypoints) -> dict:
    from humdex.retarget.body import joint_limit_violations
    from humdex.retarget.metrics import human_keypoints, limb_direction_errors, robot_keypoints, summarize

    errors = limb_direction_errors(human_keypoints(motion.positions), robot_keypoints(qpos, keypoints))
    s = summarize(errors)
    return {
        "mean_limb_direction_error_deg": round(s["mean_limb_direction_error_deg"], 3),
        "p95_limb_direction_error_deg": round(s["p95_limb_direction_error_deg"], 3),
        "joint_limit_violations": joint_limit_violations(qpos),
        "nan_values": int(np.isnan(qpos).sum()),
        "min_root_height_m": round(float(qpos[:, 2].min()), 4),
    }


def command_jerk(qpos: np.ndarray, timestamps: np.ndarray) -> dict:
    """The base rates' steps and jerk with the raw backward differences the command used before
    the rate filter (`before`), and as built now (`after`)."""
    from humdex.retarget.command import build_commands, command_smoothness

    t = np.asarray(timestamps, dtype=float) - float(timestamps[0])
    _, raw = build_commands(qpos, t, tau_s=0.0, bounded=False)
    _, filtered = build_commands(qpos, t)
    return {"before": command_smoothness(raw, t), "after": command_smoothness(filtered, t)}


def bench_clip(path: Path, runs: int, baseline: bool) -> dict:
    from humdex.mocap.bvh import load_bvh_motion
    from humdex.retarget import calibration as cal
    from humdex.retarget.body import BodyRetargeter, MinkBodyIK

    motion = load_bvh_motion(path)
    rt = BodyRetargeter()
    frame, where = cal.choose_calibration_frame(motion)
    rt.calibrate(frame)
    qpos = rt.retarget_motion(motion)  # warm-up (and the output judged below)
    rates, cpu_rates = [], []
    for _ in range(runs):
        start, cpu_start = time.perf_counter(), time.process_time()
        again = rt.retarget_motion(motion)
        rates.append(len(motion) / (time.perf_counter() - start))
        cpu_rates.append(len(motion) / max(time.process_time() - cpu_start, 1e-9))
    deterministic = bool(np.array_equal(again, qpos))
    # per-frame IK latency (targets prepared for the clip, as in the runs above), 3 passes: the raw
    # p99 of all passes, and the p99 of each frame's best pass (what the code costs when the other
    # processes on this shared machine leave the core alone)
    targets = rt.prepare(motion.positions, motion.quaternions, motion.present)
    passes = np.empty((3, len(motion)))
    for k in range(3):
        rt.reset()
        for t in range(len(motion)):
            start = time.perf_counter()
            rt.solve_frame(targets, t, float(motion.timestamps[t]))
            passes[k, t] = time.perf_counter() - start
    ik = passes[:, 1:]  # frame 0 is the warm start from the standing pose
    # streaming: one HumanFrame at a time, its targets prepared on arrival
    rt.reset()
    stream = np.empty(len(motion))
    for t in range(len(motion)):
        f = motion.frame(t)
        start = time.perf_counter()
        rt.retarget(f)
        stream[t] = time.perf_counter() - start
    result = {
        "frames": len(motion),
        "skeleton": motion.source.rsplit(":", 1)[-1],
        "calibration": where,
        "frames_per_second": round(float(np.median(rates)), 1),
        "frames_per_second_runs": [round(r, 1) for r in rates],
        # the same runs counted in this process's CPU time: what the code needs when the other
        # processes on a shared machine do not take the core away
        "frames_per_second_cpu_time": round(float(np.median(cpu_rates)), 1),
        "latency_ms_p50": round(float(np.percentile(ik, 50)) * 1e3, 4),
        "latency_ms_p99": round(float(np.percentile(ik, 99)) * 1e3, 4),
        "latency_ms_p99_best_of_3": round(float(np.percentile(ik.min(axis=0), 99)) * 1e3, 4),
        "stream_latency_ms_p50": round(float(np.percentile(stream[1:], 50)) * 1e3, 4),
        "stream_latency_ms_p99": round(float(np.percentile(stream[1:], 99)) * 1e3, 4),
        "deterministic": deterministic,
        **quality(motion, qpos, rt.config.keypoints),
        "command": command_jerk(qpos, motion.timestamps),
    }
    if baseline:
        mk = MinkBodyIK(rt)
        start = time.perf_counter()
        q_mink = mk.retarget_motion(motion)
        mink_fps = len(motion) / (time.perf_counter() - start)
        result["plain_mink"] = {"frames_per_second": round(mink_fps, 1), **quality(motion, q_mink, rt.config.keypoints)}
        result["speedup_vs_plain_mink"] = round(result["frames_per_second"] / mink_fps, 2)
    return result


def bench_gmr(gmr_path: Path, path: Path) -> dict:
    """GMR (a local checkout, never committed) on the same canonical frames, same process."""
    sys.path.insert(0, str(gmr_path))
    try:
        from general_motion_retargeting import GeneralMotionRetargeting  # type: ignore

        from humdex.mocap.bvh import load_bvh_motion
        from humdex.retarget.metrics import human_keypoints, limb_direction_errors, robot_keypoints, summarize

        motion = load_bvh_motion(path)
        names = {"pelvis": "Hips", "spine": "Spine", "chest": "Spine2", "neck": "Neck", "head": "Head",
                 "left_shoulder": "LeftArm", "left_elbow": "LeftForeArm", "left_wrist": "LeftHand",
                 "right_shoulder": "RightArm", "right_elbow": "RightForeArm", "right_wrist": "RightHand",
                 "left_hip": "LeftUpLeg", "left_knee": "LeftLeg", "left_ankle": "LeftFoot",
                 "left_toe": "LeftToe", "right_hip": "RightUpLeg", "right_knee": "RightLeg",
                 "right_ankle": "RightFoot", "right_toe": "RightToe"}
        from humdex.frames import JOINT_INDEX

        def frame_dict(t):
            out = {}
            for canon, name in names.items():
                j = JOINT_INDEX[canon]
                if motion.present[j]:
                    out[name] = (motion.positions[t, j], motion.quaternions[t, j])
            out["LeftFootMod"], out["RightFootMod"] = out["LeftFoot"], out["RightFoot"]
            return out

        height = float(np.ptp(motion.positions[0][motion.present][:, 2])) + 0.1
        gmr = GeneralMotionRetargeting(src_human="bvh_lafan1", tgt_robot="unitree_g1", actual_human_height=height)
        frames = [frame_dict(t) for t in range(len(motion))]
        start = time.perf_counter()
        qpos = np.stack([np.asarray(gmr.retarget(f), dtype=float) for f in frames])
        fps = len(frames) / (time.perf_counter() - start)
        errors = limb_direction_errors(human_keypoints(motion.positions), robot_keypoints(qpos))
        return {"frames_per_second": round(fps, 1), **{k: round(v, 3) for k, v in summarize(errors).items()}}
    except Exception as exc:  # a foreign checkout: report, never crash the benchmark
        return {"error": f"{type(exc).__name__}: {exc}"}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clips", nargs="*", type=Path, default=DEFAULT_CLIPS)
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--pin", action="store_true",
                        help="pin to one CPU (on a shared, loaded machine this can only be slower)")
    parser.add_argument("--no-baseline", action="store_true", help="skip the plain-mink baseline")
    parser.add_argument("--gmr", type=Path, default=None, help="local GMR checkout to run side by side")
    args = parser.parse_args()
    core = pin_one_core() if args.pin else None
    missing = [str(c) for c in args.clips if not c.is_file()]
    if missing:
        print(json.dumps({"benchmark": "body_retarget", "error": f"missing clips: {missing}"}))
        return 2
    clips = {}
    for clip in args.clips:
        clips[clip.stem] = bench_clip(clip, args.runs, not args.no_baseline)
        if args.gmr is not None:
            clips[clip.stem]["gmr"] = bench_gmr(args.gmr, clip)
    met = all(
        c["frames_per_second"] >= TARGETS["frames_per_second"] and c["latency_ms_p99"] <= TARGETS["p99_latency_ms"]
        and c["mean_limb_direction_error_deg"] <= TARGETS["mean_deg"]
        and c["p95_limb_direction_error_deg"] <= TARGETS["p95_deg"]
        and c["joint_limit_violations"] == 0 and c["nan_values"] == 0
        and c["min_root_height_m"] >= TARGETS["min_root_height_m"]
        for c in clips.values()
    )
    print(json.dumps({
        "benchmark": "body_retarget",
        "cores": os.cpu_count(),
        "threads": 1,
        "pinned_core": core,
        "load_average_1min": round(os.getloadavg()[0], 2),
        "runs": args.runs,
        "clips": clips,
        "targets": TARGETS,
        "all_targets_met": met,
    }))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
