"""Benchmark of the Wuji hand kinematics and the optimization retargeter, printing ONE JSON line.

- kinematics: NumPy fingertips + Jacobian for one hand configuration (what one optimizer
  iteration needs) against MuJoCo's mj_kinematics + mj_jacSite on the built model, and batched
  fingertips per pose against mj_kinematics per pose, in the same run;
- optimizer (target: median <= 0.5 ms per hand per frame on one core): per-frame solve from the
  fixed start on the real MediaPipe recording (as the dataset labels), the run-time call with the
  smoothness term, fingertip error after the per-finger scaling, joint-limit violations; the
  baseline is scipy's bounded least_squares on the same residuals (finite-difference Jacobian),
  the kind of solver the reference Wuji optimizer uses, timed on a subset in the same run;
- known robot poses (coupled) recovered: max fingertip error (target < 1 mm);
- pinch (target: >= 95 %): human thumb-finger gaps under 1.5 cm, share with the robot gap under
  1 cm: the recording's own pinches, the human hand model's pinch variants (random hand sizes),
  and a harsh set: recording frames with only the thumb moved onto one finger at 2-15 mm.

Usage: python bench/hand_optimizer.py [--quick]   (needs ../shared/data/hands for the recording)
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RECORDING = ROOT.parent / "shared" / "data" / "hands" / "mediapipe21_right_dexretargeting.npy"


def _median_us(fn, items, clock=time.perf_counter) -> tuple[float, float, list]:
    times, out = [], []
    for item in items:
        start = clock()
        out.append(fn(item))
        times.append(clock() - start)
    return float(np.median(times) * 1e6), float(np.percentile(times, 95) * 1e6), out


def _scipy_solver(opt):
    """The same cost (fingertips, pinch, coupling) for scipy.optimize.least_squares."""
    from scipy.optimize import least_squares

    def solve(human):
        start = np.clip(opt.initial_guess, opt.lower, opt.upper)
        return least_squares(
            lambda q: opt.residuals(q, human), start, bounds=(opt.lower, opt.upper), method="trf"
        ).x

    return solve


def _pinch_frames(tips: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Recording frames with the thumb moved onto one finger at a gap of 2-15 mm."""
    frames, pairs = [], []
    for t in rng.choice(len(tips), size=min(len(tips), 200), replace=False):
        finger = int(rng.integers(1, 5))
        gap = rng.uniform(0.002, 0.015)
        frame = tips[t].copy()
        direction = frame[0] - frame[finger]
        frame[0] = frame[finger] + direction / np.linalg.norm(direction) * gap
        frames.append(frame)
        pairs.append(finger)
    return np.array(frames), np.array(pairs)


def _model_pinches(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Human-model pinch variants (random hand sizes, 3-12 mm contact gaps): fingertips, pair."""
    from humdex.retarget.hand import human_hand
    from humdex.retarget.hand.keypoints import fingertips_in_wrist

    frames, pairs = [], []
    names = ("pinch_index", "pinch_middle", "pinch_ring", "pinch_little")
    for i in range(n):
        shape = human_hand.HandShape.random(rng)
        angles = human_hand.canonical_pose(names[i % 4], shape, rng)
        frames.append(
            fingertips_in_wrist(human_hand.keypoints(angles, shape), "mediapipe21", "right")
        )
        pairs.append(i % 4 + 1)
    return np.array(frames), np.array(pairs)


def _pinch_result(opt, frames: np.ndarray, pairs: np.ndarray) -> tuple[float, float, int]:
    """Share of frames with human gap < 1.5 cm whose robot gap is < 1 cm; median robot gap (mm)."""
    index = np.arange(len(pairs))
    human = np.linalg.norm(frames[index, pairs] - frames[:, 0], axis=-1)
    robot_tips = opt.kinematics.fingertips(opt.solve_many(frames))
    robot = np.linalg.norm(robot_tips[index, pairs] - robot_tips[:, 0], axis=-1)
    keep = human < 0.015
    return (
        round(float((robot[keep] < 0.01).mean()), 3),
        round(float(np.median(robot[keep]) * 1e3), 2),
        int(keep.sum()),
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer frames (smoke run)")
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})  # one core
    if not RECORDING.is_file():
        print(
            json.dumps(
                {"error": f"recording not found: {RECORDING.name} under ../shared/data/hands"}
            )
        )
        return 2
    import mujoco

    from humdex.assets import wuji_hand_model
    from humdex.retarget.hand.keypoints import fingertips_in_wrist
    from humdex.retarget.hand.kinematics import WujiHandKinematics
    from humdex.retarget.hand.optimizer import HandOptimizer, HandOptimizerConfig

    load_start = os.getloadavg()[0]
    rng = np.random.default_rng(0)
    result: dict = {"load_average_1min_start": round(load_start, 2)}

    # -- kinematics -------------------------------------------------------------------------
    kin = WujiHandKinematics("right")
    poses = rng.uniform(kin.lower, kin.upper, size=(2000 if args.quick else 20000, 20))
    fkj_us, _, _ = _median_us(kin.fingertips_and_jacobian, poses[:2000])
    start = time.perf_counter()
    kin.fingertips(poses)
    batch_ns = (time.perf_counter() - start) / len(poses) * 1e9
    model = wuji_hand_model("right")
    data = mujoco.MjData(model)

    def mujoco_fk(q):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        return data.site_xpos

    mj_us, _, _ = _median_us(mujoco_fk, poses[:2000])
    sites = [model.site(i).id for i in range(model.nsite)]
    jacp = np.zeros((3, model.nv))

    def mujoco_fk_jacobian(q):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        for site in sites:
            mujoco.mj_jacSite(model, data, jacp, None, site)
        return data.site_xpos

    mj_jac_us, _, _ = _median_us(mujoco_fk_jacobian, poses[:2000])
    result.update(
        kinematics_fk_jacobian_us=round(fkj_us, 1),
        mujoco_fk_jacobian_us=round(mj_jac_us, 1),
        kinematics_batched_ns_per_pose=round(batch_ns),
        mujoco_kinematics_us=round(mj_us, 1),
        batched_speedup_vs_mujoco=round(mj_us * 1e3 / batch_ns, 2),
    )

    # -- optimizer on the real recording -----------------------------------------------------
    tips = fingertips_in_wrist(np.load(RECORDING), "mediapipe21", "right")
    if args.quick:
        tips = tips[:150]
    opt = HandOptimizer("right")
    solve_us, solve_p95, solved = _median_us(opt.solve, tips)
    solved = np.array(solved)
    # CPU time of this process: what the solve costs when other processes share the core.
    cpu_us, cpu_p95, _ = _median_us(opt.solve, tips, clock=time.process_time)
    opt.reset()
    call_us, _, called = _median_us(opt, tips)
    called = np.array(called)
    goal = tips * opt.scale[:, None]
    error = np.linalg.norm(opt.kinematics.fingertips(solved) - goal, axis=-1) * 1e3
    run_error = np.linalg.norm(opt.kinematics.fingertips(called) - goal, axis=-1) * 1e3
    violations = int(
        ((solved < opt.lower) | (solved > opt.upper)).sum()
        + ((called < opt.lower) | (called > opt.upper)).sum()
    )
    subset = tips[:: max(1, len(tips) // (20 if args.quick else 60))]
    scipy_us, _, reference = _median_us(_scipy_solver(opt), subset)
    reference = np.array(reference)
    ref_error = (
        np.linalg.norm(opt.kinematics.fingertips(reference) - subset * opt.scale[:, None], axis=-1)
        * 1e3
    )
    ours = (
        np.linalg.norm(
            opt.kinematics.fingertips(np.array([opt.solve(t) for t in subset]))
            - subset * opt.scale[:, None],
            axis=-1,
        )
        * 1e3
    )
    result.update(
        frames=len(tips),
        optimizer_median_us=round(solve_us),
        optimizer_p95_us=round(solve_p95),
        optimizer_cpu_median_us=round(cpu_us),
        optimizer_cpu_p95_us=round(cpu_p95),
        optimizer_call_median_us=round(call_us),
        scipy_least_squares_median_us=round(scipy_us),
        speedup_vs_scipy=round(scipy_us / solve_us, 1),
        mean_fingertip_error_mm=round(float(error.mean()), 2),
        p95_fingertip_error_mm=round(float(np.percentile(error, 95)), 2),
        run_time_mean_fingertip_error_mm=round(float(run_error.mean()), 2),
        scipy_mean_fingertip_error_mm=round(float(ref_error.mean()), 2),
        ours_on_scipy_subset_mean_error_mm=round(float(ours.mean()), 2),
        joint_limit_violations=violations,
        jerk_rad_s3_solve=round(float(np.abs(np.diff(solved, 3, axis=0)).mean() * 30**3), 1),
        jerk_rad_s3_call=round(float(np.abs(np.diff(called, 3, axis=0)).mean() * 30**3), 1),
    )

    # -- known poses ---------------------------------------------------------------------------
    exact = HandOptimizer("right", HandOptimizerConfig(finger_scale=[1.0] * 5, pinch_weight=0.0))
    known = rng.uniform(kin.lower, kin.upper, size=(100 if args.quick else 500, 20))
    for f, ratio in enumerate(exact.config.coupling_ratio):
        known[:, 4 * f + 3] = np.clip(
            ratio * known[:, 4 * f + 2], kin.lower[4 * f + 3], kin.upper[4 * f + 3]
        )
    targets = kin.fingertips(known)
    recovered = kin.fingertips(exact.solve_many(targets))
    result["known_pose_max_error_mm"] = round(
        float(np.linalg.norm(recovered - targets, axis=-1).max() * 1e3), 3
    )

    # -- pinch ---------------------------------------------------------------------------------
    human_gap = np.linalg.norm(tips[:, 1:] - tips[:, :1], axis=-1)
    robot_tips = opt.kinematics.fingertips(solved)
    robot_gap = np.linalg.norm(robot_tips[:, 1:] - robot_tips[:, :1], axis=-1)
    own = human_gap < 0.015
    model_rate, model_gap, model_n = _pinch_result(
        opt, *_model_pinches(40 if args.quick else 200, rng)
    )
    harsh_rate, harsh_gap, harsh_n = _pinch_result(opt, *_pinch_frames(tips, rng))
    result.update(
        pinch_recording_pairs=int(own.sum()),
        pinch_recording_success=round(float((robot_gap[own] < 0.01).mean()), 3)
        if own.any()
        else None,
        pinch_human_model_frames=model_n,
        pinch_human_model_success=model_rate,
        pinch_human_model_median_robot_gap_mm=model_gap,
        pinch_thumb_moved_frames=harsh_n,
        pinch_thumb_moved_success=harsh_rate,
        pinch_thumb_moved_median_robot_gap_mm=harsh_gap,
        load_average_1min_end=round(os.getloadavg()[0], 2),
    )
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
