"""`humdex hand dataset`: paired (human fingertips -> optimizer joints) data for the hand MLP."""

from __future__ import annotations

import argparse
import json

COMMAND = ("hand", "dataset")
HELP = "generate human hands (random motion + canonical poses) and label them with the optimizer"


def register(parser: argparse.ArgumentParser) -> None:
    from humdex.validate import nonnegative_int, output_file, positive_int

    parser.add_argument(
        "--frames", type=positive_int, default=20000, help="number of pairs (default 20000)"
    )
    parser.add_argument("--out", required=True, type=output_file(".npz"), help="output .npz")
    parser.add_argument(
        "--side", choices=["left", "right"], default="right", help="hand side (default right)"
    )
    parser.add_argument(
        "--seed", type=nonnegative_int, default=0, help="random seed of the poses (default 0)"
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    import time

    from humdex.commands.retarget_hand import check_out_folder
    from humdex.errors import HumdexError
    from humdex.retarget.hand import dataset

    if args.frames < 1:
        raise HumdexError(f"--frames must be at least 1, got {args.frames}")
    check_out_folder(args.out)
    start = time.perf_counter()
    data = dataset.build(args.frames, args.side, args.seed, progress=not args.quiet)
    path = dataset.save(data, args.out)
    print(
        json.dumps(
            {
                "out": str(path),
                "frames": len(data["qpos"]),
                "side": args.side,
                "seed": args.seed,
                "seconds": round(time.perf_counter() - start, 2),
                "label_ms_per_frame": round(float(data["label_seconds_per_frame"]) * 1e3, 3),
            }
        )
    )
    return 0
