"""Hand retargeting benchmark: learned finger-wise MLP (NumPy) vs the optimizer, one core.

    python bench/hand_retarget.py [--model M.safetensors] [--side right] [--heldout-frames 1500]
                                  [--train-frames 20000]   # also re-time training (slow)

Prints ONE JSON line: MLP us/frame (single frame, median of repeated timings; the bare network
and the checked call teleop uses) with the same network in eager torch as the in-run baseline,
optimizer ms/frame (median), fingertip errors and jerk of both on the real MediaPipe recording
and on held-out generated sequences, pinch success rates (human gap < 1.5 cm -> robot < 1 cm),
also for mlp_pinch (the MLP plus the pinch closure on pinch frames, and its time on them),
and the MLP training time for 20k pairs: read from the model's training record unless
--train-frames asks to re-run dataset + training here.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from _common import pin_one_core  # noqa: E402

SHARED = Path(__file__).resolve().parents[2] / "shared"
TARGETS = {
    "mlp_us_per_frame": 10.0,
    "optimizer_ms_per_frame": 0.5,
    "mlp_error_margin_mm": 2.0,
    "pinch_success_rate": 0.95,
    "train_seconds_20k": 600.0,
}


def time_single(
    fn, inputs: np.ndarray, repeats: int = 15, number: int = 400, reduce=np.median
) -> float:
    """Median (or `reduce`) over `repeats` of the mean time (us) of `number` single-frame calls."""
    runs = []
    for r in range(repeats):
        x = inputs[r % len(inputs)]
        start = time.perf_counter()
        for _ in range(number):
            fn(x)
        runs.append((time.perf_counter() - start) / number * 1e6)
    return float(reduce(runs))


def torch_baseline_us(model_path: Path, inputs: np.ndarray) -> float | None:
    """The same network in eager torch, one frame per call (no_grad, one thread)."""
    try:
        import torch
    except ImportError:
        return None
    from humdex.retarget.hand.mlp import load_torch, torch_forward

    torch.set_num_threads(1)
    model, config = load_torch(model_path)
    frames = torch.from_numpy(inputs.astype(np.float32))[:, None]

    def call(x):
        with torch.no_grad():
            return torch_forward(model, x, config)

    return time_single(call, frames, repeats=7, number=100)


def retrain_seconds(frames: int, side: str) -> float:
    import tempfile

    from humdex.retarget.hand import dataset, mlp
    from humdex.retarget.hand.kinematics import WujiHandKinematics

    data = dataset.build(frames, side, seed=0)
    lower, upper = WujiHandKinematics(side).joint_limits
    with tempfile.TemporaryDirectory():
        result = mlp.train(
            data["fingertips"],
            data["qpos"],
            side,
            lower,
            upper,
            lr=1e-3,
            patience=30,
            progress=False,
        )
    return result.seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", help="MLP .safetensors (default: the shipped model)")
    parser.add_argument("--side", choices=["left", "right"], default="right")
    parser.add_argument("--heldout-frames", type=int, default=1500)
    parser.add_argument(
        "--train-frames", type=int, default=0, help="re-time dataset+training on this many pairs"
    )
    args = parser.parse_args()
    core = pin_one_core()

    from humdex.retarget.hand import evaluation as ev
    from humdex.retarget.hand.mlp import MLPRetargeter, PinchRefinedMLP, load_tensors
    from humdex.retarget.hand.optimizer import HandOptimizer

    model_path = Path(args.model) if args.model else ev.default_model_path(args.side)
    net = MLPRetargeter.from_file(model_path)
    opt = HandOptimizer(args.side)
    pinch = PinchRefinedMLP(net)
    real = ev.real_recording(args.side, SHARED if SHARED.is_dir() else None)
    heldout, seq = ev.heldout_sequences(args.heldout_frames, args.side, seed=1000)
    sample = (real if real is not None else heldout)[:200]

    out: dict = {
        "bench": "hand_retarget",
        "side": args.side,
        "model": model_path.name,
        "pinned_core": core,
    }
    out["mlp_us_per_frame"] = time_single(net.infer, sample)
    out["mlp_checked_us_per_frame"] = time_single(net, sample)
    out["mlp_us_per_frame_best"] = time_single(net.infer, sample, reduce=min)  # least disturbed run
    base = torch_baseline_us(model_path, sample)
    out["torch_eager_us_per_frame"] = base
    out["mlp_speedup_vs_torch"] = base / out["mlp_us_per_frame"] if base else None
    solve_times = []
    for x in sample:
        start = time.perf_counter()
        opt.solve(x)
        solve_times.append(time.perf_counter() - start)
    out["optimizer_ms_per_frame"] = float(np.median(solve_times) * 1e3)
    out["mlp_speedup_vs_optimizer"] = out["optimizer_ms_per_frame"] * 1e3 / out["mlp_us_per_frame"]

    sets = {"heldout": (heldout, seq)}
    if real is not None:
        sets = {"real": (real, None), **sets}
    for name, (tips, ids) in sets.items():
        for method, rt in (("opt", opt), ("mlp", net), ("mlp_pinch", pinch)):
            result = ev.retarget_sequence(rt, tips, ids)
            m = ev.metrics(result, tips, ids)
            if method == "mlp_pinch":  # its cost where the closure runs (other frames: the MLP)
                closing = np.array([pinch.pinching(x) for x in tips]) & result.valid
                out[f"{name}_mlp_pinch_closure_frames"] = int(closing.sum())
                out[f"{name}_mlp_pinch_us_per_closure_frame"] = (
                    float(np.median(result.latency_us[closing])) if closing.any() else None
                )
            out[f"{name}_{method}_mean_error_mm"] = m["mean_fingertip_error_mm"]
            out[f"{name}_{method}_p95_error_mm"] = m["p95_fingertip_error_mm"]
            out[f"{name}_{method}_mean_jerk"] = m["mean_jerk"]
            out[f"{name}_{method}_pinch_success"] = m["pinch_success_rate"]
            out[f"{name}_{method}_pinch_frames"] = m["pinch_frames"]
            out[f"{name}_{method}_limit_violations"] = m["joint_limit_violations"]
    if real is not None:
        out["real_mlp_minus_opt_error_mm"] = (
            out["real_mlp_mean_error_mm"] - out["real_opt_mean_error_mm"]
        )
        out["real_jerk_ratio_mlp_over_opt"] = out["real_mlp_mean_jerk"] / out["real_opt_mean_jerk"]
    out["heldout_jerk_ratio_mlp_over_opt"] = (
        out["heldout_mlp_mean_jerk"] / out["heldout_opt_mean_jerk"]
    )
    out["heldout_jerk_ratio_mlp_pinch_over_opt"] = (
        out["heldout_mlp_pinch_mean_jerk"] / out["heldout_opt_mean_jerk"]
    )

    training = load_tensors(model_path)[1].training
    if args.train_frames:
        out["train_seconds"] = retrain_seconds(args.train_frames, args.side)
        out["train_seconds_source"] = f"re-run here on {args.train_frames} pairs"
    else:
        out["train_seconds"] = training.get("seconds")
        out["train_seconds_source"] = f"model training record ({training.get('pairs')} pairs)"
    out["targets"] = TARGETS
    print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in out.items()}))


if __name__ == "__main__":
    main()
