"""Whole-body retargeting benchmark: IK speed (frames/s, per-frame latency) and quality
(limb-direction error), against plain mink with the same targets measured in the same run, and
the base command's smoothness (per-frame steps and jerk of vx, vy, yaw rate) before and after
the rate filter.

    python bench/body_retarget.py [--runs 5] [--clips a.bvh b.bvh] [--gmr PATH [--gmr-frames N]]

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
REPO_DATA = Path(__file__).resolve().parents[1] / "tests" / "data" / "bvh"
DEFAULT_CLIPS = [
    SHARED / f"{n}.bvh"
    for n in ("cmu_01_01", "bandai1_bow_active_001", "freebvh_mixamo", "mocapbank")
]
DEFAULT_CLIPS += sorted(REPO_DATA.glob("*.bvh"))
TARGETS = {
    "frames_per_second": 3500.0,
    "p99_latency_ms": 0.5,
    "mean_deg": 3.0,
    "p95_deg": 7.5,
    "min_root_height_m": 0.4,
    "lower_foot_median_m": [-0.02, 0.03],
    "speedup_vs_gmr": 10.0,
}
#: the metric's old definition: upper arms and thighs from the shoulder- and hip-PITCH links,
#: 4 and 5 cm inboard of the roll joints the limbs swing out about (reported so the change shows)
PITCH_LINK_KEYPOINTS = {
    "left_shoulder": "left_shoulder_pitch_link",
    "right_shoulder": "right_shoulder_pitch_link",
    "left_hip": "left_hip_pitch_link",
    "right_hip": "right_hip_pitch_link",
}


def quality(motion, qpos, keypoints) -> dict:
    """Limb-direction error (roll-link definition, and the old pitch-link one), joint limits,
    NaNs, root height and the lower foot's sole height above the floor (z = 0)."""
    from humdex.retarget.body import joint_limit_violations
    from humdex.retarget.metrics import robot_limb_errors, sole_heights, summarize

    s = summarize(robot_limb_errors(motion.positions, qpos, keypoints))
    old = summarize(
        robot_limb_errors(motion.positions, qpos, {**keypoints, **PITCH_LINK_KEYPOINTS})
    )
    lower = sole_heights(qpos).min(axis=1)
    return {
        "mean_limb_direction_error_deg": round(s["mean_limb_direction_error_deg"], 3),
        "p95_limb_direction_error_deg": round(s["p95_limb_direction_error_deg"], 3),
        "pitch_link_metric": {
            "mean_deg": round(old["mean_limb_direction_error_deg"], 3),
            "p95_deg": round(old["p95_limb_direction_error_deg"], 3),
        },
        "joint_limit_violations": joint_limit_violations(qpos),
        "nan_values": int(np.isnan(qpos).sum()),
        "min_root_height_m": round(float(qpos[:, 2].min()), 4),
        "lower_foot_median_m": round(float(np.median(lower)), 4),
        "lower_foot_p5_p95_m": [round(float(v), 4) for v in np.percentile(lower, [5, 95])],
    }


def command_jerk(qpos: np.ndarray, timestamps: np.ndarray) -> dict:
    """The base rates' steps and jerk with the raw backward differences the command used before
    the rate filter (`before`), and as built now (`after`)."""
    from humdex.retarget.command import build_commands, command_smoothness

    t = np.asarray(timestamps, dtype=float) - float(timestamps[0])
    _, raw = build_commands(qpos, t, tau_s=0.0, bounded=False)
    _, filtered = build_commands(qpos, t)
    return {"before": command_smoothness(raw, t), "after": command_smoothness(filtered, t)}


def bench_clip(
    path: Path, runs: int, baseline: bool, gmr: Path | None = None, gmr_frames: int | None = None
) -> dict:
    from humdex.mocap.bvh import load_bvh_motion
    from humdex.retarget import calibration as cal
    from humdex.retarget.body import BodyRetargeter
    from mink_baseline import MinkBodyIK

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
        result["plain_mink"] = {
            "frames_per_second": round(mink_fps, 1),
            **quality(motion, q_mink, rt.config.keypoints),
        }
        result["speedup_vs_plain_mink"] = round(result["frames_per_second"] / mink_fps, 2)
    if gmr is not None:
        result["gmr"] = bench_gmr(gmr, motion, rt, frame, gmr_frames)
        if "frames_per_second" in result["gmr"]:
            result["speedup_vs_gmr"] = round(
                result["frames_per_second"] / result["gmr"]["frames_per_second"], 1
            )
    return result


#: GMR's BVH body names -> (canonical joint, humdex link whose calibrated offset GMR's target uses)
_GMR_BODIES = {
    "Hips": ("pelvis", None),
    "Spine2": ("chest", "torso_link"),
    **{
        f"{S}{gmr}": (f"{s}_{joint}", f"{s}_{link}")
        for S, s in (("Left", "left"), ("Right", "right"))
        for gmr, joint, link in (
            ("UpLeg", "hip", "hip_yaw_link"),
            ("Leg", "knee", "knee_link"),
            ("FootMod", "ankle", "ankle_roll_link"),
            ("Arm", "shoulder", "shoulder_yaw_link"),
            ("ForeArm", "elbow", "elbow_link"),
            ("Hand", "wrist", "wrist_yaw_link"),
        )
    },
}


def bench_gmr(gmr_path: Path, motion, rt, calibration_frame, frames: int | None) -> dict:
    """GMR (a local checkout, never committed) on the same canonical frames, same process.

    GMR's BVH config carries rotation offsets for LAFAN1's bone axes, which other skeletons do
    not share, so it gets a calibration computed for it from humdex's on the same pose: each
    body's orientation is fed as R_human @ offset_humdex @ offset_gmr^-1, so GMR's target is
    the same R_human @ offset_humdex that humdex's own orientation task uses. Positions are
    shifted so that the human ankle on the floor, scaled by GMR, lands at the G1's standing
    ankle height (GMR puts no foot on the floor of its own).
    """
    sys.path.insert(0, str(gmr_path))
    try:
        import mujoco
        from general_motion_retargeting import GeneralMotionRetargeting  # type: ignore
        from scipy.spatial.transform import Rotation

        from humdex.frames import JOINT_INDEX
        from humdex.geometry import quat_to_matrix
        from humdex.retarget.metrics import sole_geoms

        c = rt.calibration
        n = len(motion) if frames is None else min(frames, len(motion))
        gmr = GeneralMotionRetargeting(src_human="bvh", tgt_robot="unitree_g1")
        # G1 standing at the zero pose: pelvis and ankle-roll link over the lowest sole sphere
        data = mujoco.MjData(gmr.model)
        data.qpos[2], data.qpos[3] = 0.793, 1.0
        mujoco.mj_kinematics(gmr.model, data)
        soles = sole_geoms(gmr.model)
        sole = float((data.geom_xpos[soles, 2] - gmr.model.geom_size[soles, 0]).min())
        ankle_link = float(data.xpos[gmr.model.body("left_ankle_roll_link").id][2]) - sole
        # GMR scales every body about the pelvis by fixed factors times actual_human_height / 1.8
        # (a taller skeleton is scaled UP: a 2.4 m-sized one floats the robot 0.5 m), with no
        # offset between the human's hip-level root and the G1's pelvis, 13 cm above its hips.
        # Calibrated here instead: the human's standing pelvis-to-ankle height maps to the G1's,
        # the arms keep GMR's arm/leg factor ratio (0.75 / 0.9)
        pelvis, ankles = (
            JOINT_INDEX["pelvis"],
            [JOINT_INDEX["left_ankle"], JOINT_INDEX["right_ankle"]],
        )
        human_leg = (
            calibration_frame.positions[pelvis, 2] - calibration_frame.positions[ankles, 2].mean()
        )
        scale = (0.793 - sole - ankle_link) / human_leg
        for body in gmr.human_scale_table:
            arm = any(part in body for part in ("Arm", "Hand"))
            gmr.human_scale_table[body] = scale * (0.75 / 0.9 if arm else 1.0)
        shift = np.array([0.0, 0.0, c.floor_z - ankle_link / scale])
        feeds = {}
        for body, (joint, link) in _GMR_BODIES.items():
            j = JOINT_INDEX[joint]
            if not motion.present[j] or (link is not None and link not in c.link_offsets):
                j, link = JOINT_INDEX["pelvis"], None
            ours = c.pelvis_offset if link is None else c.link_offsets[link]
            theirs = gmr.rot_offsets1[body].as_matrix()
            mats = quat_to_matrix(motion.quaternions[:n, j]) @ ours @ theirs.T
            quats = Rotation.from_matrix(mats).as_quat(scalar_first=True)
            feeds[body] = (motion.positions[:n, j] - shift, quats)
        inputs = [{b: [p[t], q[t]] for b, (p, q) in feeds.items()} for t in range(n)]
        start = time.perf_counter()
        qpos = np.stack([np.asarray(gmr.retarget(f), dtype=float) for f in inputs])
        fps = n / (time.perf_counter() - start)
        clip = type(motion)(
            motion.timestamps[:n],
            motion.positions[:n],
            motion.quaternions[:n],
            motion.present,
            motion.source,
        )
        return {
            "frames": n,
            "frames_per_second": round(fps, 1),
            **quality(clip, qpos, rt.config.keypoints),
        }
    except Exception as exc:  # noqa: BLE001 - a foreign checkout: report, never crash the benchmark
        return {"error": f"{type(exc).__name__}: {exc}"}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clips", nargs="*", type=Path, default=DEFAULT_CLIPS)
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument(
        "--pin",
        action="store_true",
        help="pin to one CPU (on a shared, loaded machine this can only be slower)",
    )
    parser.add_argument("--no-baseline", action="store_true", help="skip the plain-mink baseline")
    parser.add_argument(
        "--gmr", type=Path, default=None, help="local GMR checkout to run side by side"
    )
    parser.add_argument(
        "--gmr-frames", type=int, default=None, help="GMR on the first N frames of each clip only"
    )
    args = parser.parse_args()
    core = pin_one_core() if args.pin else None
    missing = [str(c) for c in args.clips if not c.is_file()]
    if missing:
        print(json.dumps({"benchmark": "body_retarget", "error": f"missing clips: {missing}"}))
        return 2
    clips = {}
    for clip in args.clips:
        clips[clip.stem] = bench_clip(
            clip, args.runs, not args.no_baseline, args.gmr, args.gmr_frames
        )
    met = all(
        c["frames_per_second"] >= TARGETS["frames_per_second"]
        and c["latency_ms_p99"] <= TARGETS["p99_latency_ms"]
        and c["mean_limb_direction_error_deg"] <= TARGETS["mean_deg"]
        and c["p95_limb_direction_error_deg"] <= TARGETS["p95_deg"]
        and c["joint_limit_violations"] == 0
        and c["nan_values"] == 0
        and c["min_root_height_m"] >= TARGETS["min_root_height_m"]
        and TARGETS["lower_foot_median_m"][0]
        <= c["lower_foot_median_m"]
        <= TARGETS["lower_foot_median_m"][1]
        and c.get("speedup_vs_gmr", TARGETS["speedup_vs_gmr"]) >= TARGETS["speedup_vs_gmr"]
        for c in clips.values()
    )
    print(
        json.dumps(
            {
                "benchmark": "body_retarget",
                "cores": os.cpu_count(),
                "threads": 1,
                "pinned_core": core,
                "load_average_1min": round(os.getloadavg()[0], 2),
                "runs": args.runs,
                "clips": clips,
                "targets": TARGETS,
                "all_targets_met": met,
            }
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
