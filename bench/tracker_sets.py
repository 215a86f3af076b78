"""Benchmark of the SlimeVR tracker-set model (humdex.mocap.tracker_sets), ONE JSON line.

For the full skeleton and the 14/10/7-node sets: how far the reconstructed pose is from the
true one, per frame, over a motion (a BVH take given on the command line, else the synthetic
operator's 60 s program): the mean and p95 joint position error relative to the pelvis (what
the retargeter uses), the same for the wrists and ankles, and the wrist orientation error; with
the model's default IMU faults, averaged over `--seeds` draws; a setting with the faults off
shows the inference alone. "full" is a tracker on every segment SlimeVR models; on a BVH with
joints the canonical skeleton lacks (CMU's clavicles, LowerBack) even that is not the motion
itself, since the model moves each canonical bone rigidly with its parent segment.

Usage: python bench/tracker_sets.py [FILE.bvh] [--seeds 5] [--quick]
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from humdex.frames import JOINT_INDEX, HumanMotion
from humdex.mocap.body_model import Skeleton
from humdex.mocap.synthetic import body_pose
from humdex.mocap.tracker_sets import TRACKER_SEGMENT, TRACKER_SETS, TrackerSetModel


def _operator(seconds: float) -> HumanMotion:
    sk = Skeleton.from_height(1.75)
    times = np.arange(0.0, seconds, 0.02)
    frames = [body_pose(t, sk) for t in times]
    rest = sk.fk(np.tile([1.0, 0.0, 0.0, 0.0], (19, 1)), frames[0].positions[0])
    return HumanMotion(
        times,
        np.stack([f.positions for f in frames]),
        np.stack([f.quaternions for f in frames]),
        frames[0].present,
        source="synthetic",
        rest=rest,
    )


def _errors(truth: HumanMotion, out: HumanMotion) -> dict:
    rel_t = truth.positions - truth.positions[:, :1]
    rel_o = out.positions - out.positions[:, :1]
    e = np.linalg.norm(rel_o - rel_t, axis=-1)[:, truth.present]
    names = [n for n, p in zip(JOINT_INDEX, truth.present, strict=True) if p]
    wrists = [names.index(j) for j in ("left_wrist", "right_wrist")]
    ankles = [names.index(j) for j in ("left_ankle", "right_ankle")]
    qw = [JOINT_INDEX["left_wrist"], JOINT_INDEX["right_wrist"]]
    dot = np.abs(np.sum(out.quaternions[:, qw] * truth.quaternions[:, qw], -1)).clip(0, 1)
    return {
        "joint_cm_mean": 100 * float(e.mean()),
        "joint_cm_p95": 100 * float(np.percentile(e, 95)),
        "wrist_cm_mean": 100 * float(e[:, wrists].mean()),
        "ankle_cm_mean": 100 * float(e[:, ankles].mean()),
        "wrist_deg_mean": float(np.degrees(2 * np.arccos(dot)).mean()),
    }


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("file", nargs="?", help="BVH take (default: the synthetic operator)")
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    if args.file:
        from humdex.mocap.bvh import load_bvh_motion

        motion = load_bvh_motion(args.file)
    else:
        motion = _operator(20.0 if args.quick else 60.0)
    seeds = 1 if args.quick else args.seeds
    sets = {"full": tuple(TRACKER_SEGMENT), **{str(k): v for k, v in TRACKER_SETS.items()}}
    out = {
        "bench": "tracker_sets",
        "motion": motion.source,
        "frames": len(motion),
        "seconds": round(float(motion.timestamps[-1] - motion.timestamps[0]), 2),
        "seeds": seeds,
        "defaults": {"drift_deg_per_min": 1.0, "walk_deg_per_sqrt_s": 0.05, "noise_deg": 0.5},
    }
    for name, trackers in sets.items():
        runs = [
            _errors(motion, TrackerSetModel(trackers, seed=s).apply(motion)) for s in range(seeds)
        ]
        clean = _errors(
            motion,
            TrackerSetModel(
                trackers, drift_deg_per_min=0, walk_deg_per_sqrt_s=0, noise_deg=0
            ).apply(motion),
        )
        out[name] = {k: round(float(np.mean([r[k] for r in runs])), 2) for k in runs[0]}
        out[name]["no_imu_faults"] = {k: round(v, 2) for k, v in clean.items()}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
