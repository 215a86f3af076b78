"""`humdex hand train`: fit the finger-wise MLP to a paired dataset; safetensors + JSON config."""

from __future__ import annotations

import argparse
import json

COMMAND = ("hand", "train")
HELP = "train the learned hand retargeter (finger-wise MLP) on pairs from `humdex hand dataset`"


def register(parser: argparse.ArgumentParser) -> None:
    from humdex.validate import (
        existing_file,
        nonnegative_float,
        nonnegative_int,
        open_fraction,
        output_file,
        positive_float,
        positive_int,
    )

    parser.add_argument("dataset", type=existing_file, help=".npz from `humdex hand dataset`")
    parser.add_argument(
        "--out",
        required=True,
        type=output_file(".safetensors"),
        help="output .safetensors (a .json copy of its config is written beside it)",
    )
    parser.add_argument(
        "--epochs", type=positive_int, default=300, help="maximum epochs (default 300)"
    )
    parser.add_argument(
        "--lr",
        type=positive_float,
        default=1e-3,
        help="AdamW learning rate (default 1e-3; the HumDex paper's 1e-4 underfits in 300 epochs of 20k pairs)",
    )
    parser.add_argument(
        "--batch-size",
        type=positive_int,
        default=2048,
        help="pairs per step, at least 2 (default 2048)",
    )
    parser.add_argument(
        "--patience",
        type=positive_int,
        default=30,
        help="early stopping: epochs without validation improvement",
    )
    parser.add_argument(
        "--val-fraction",
        type=open_fraction,
        default=0.1,
        help="share of pairs held out for early stopping, under 0.5 (default 0.1)",
    )
    parser.add_argument(
        "--pinch-weight",
        type=positive_float,
        default=1.0,
        help="weight of frames with a human thumb-finger gap under 3 cm in the MSE (1: plain MSE)",
    )
    parser.add_argument(
        "--tip-weight",
        type=nonnegative_float,
        default=0.2,
        help="add this weight times the MSE of fingertips and thumb-finger gaps (cm) through "
        "differentiable kinematics (default 0.2, as the shipped models; 0: the HumDex paper's joint MSE "
        "only, which averages the optimizer's two-branch labels and misses tips by ~1 mm more)",
    )
    parser.add_argument("--seed", type=nonnegative_int, default=0, help="random seed (default 0)")
    parser.add_argument(
        "--threads", type=nonnegative_int, default=0, help="torch CPU threads (0: torch's default)"
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    import math

    from humdex.commands.retarget_hand import check_out_folder
    from humdex.errors import HumdexError
    from humdex.retarget.hand import dataset, mlp
    from humdex.retarget.hand.kinematics import WujiHandKinematics

    finite = all(
        math.isfinite(v) for v in (args.val_fraction, args.lr, args.pinch_weight, args.tip_weight)
    )
    if (
        not finite
        or args.epochs < 1
        or args.batch_size < 2
        or not 0 < args.val_fraction < 0.5
        or args.lr <= 0
        or args.pinch_weight <= 0
        or args.tip_weight < 0
    ):
        raise HumdexError(
            "need --epochs >= 1, --batch-size >= 2, 0 < --val-fraction < 0.5 and --lr > 0, "
            "--pinch-weight > 0, --tip-weight >= 0 (finite numbers)"
        )
    check_out_folder(args.out)
    if args.threads > 0:
        import torch

        torch.set_num_threads(args.threads)
    data = dataset.load(args.dataset)
    side = str(data["side"])
    lower, upper = WujiHandKinematics(side).joint_limits
    result = mlp.train(
        data["fingertips"],
        data["qpos"],
        side,
        lower,
        upper,
        epochs=args.epochs,
        lr=args.lr,
        batch_size=args.batch_size,
        val_fraction=args.val_fraction,
        patience=args.patience,
        seed=args.seed,
        pinch_weight=args.pinch_weight,
        tip_weight=args.tip_weight,
        progress=not args.quiet,
    )
    path = mlp.save(result.model, result.config, args.out)
    t = result.config.training
    print(
        json.dumps(
            {
                "out": str(path),
                "side": side,
                "pairs": len(data["qpos"]),
                "epochs_run": t["epochs_run"],
                "best_epoch": t["best_epoch"],
                "best_val_joint_rmse_rad": round(float(t["best_val_joint_rmse_rad"]), 5),
                "train_seconds": round(result.seconds, 2),
            }
        )
    )
    return 0
