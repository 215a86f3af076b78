"""`humdex dataset view DATASET --episode N [--out FILE.png|FILE.mp4]`."""

from __future__ import annotations

import argparse

COMMAND = ("dataset", "view")
HELP = "draw an episode: contact sheet and state/action curves (PNG) or a short video (MP4)"


def register(parser: argparse.ArgumentParser) -> None:
    from humdex.validate import nonnegative_int, output_file, positive_float, positive_int

    parser.add_argument("dataset", help="LeRobot dataset folder, or a recording folder")
    parser.add_argument(
        "--episode", type=nonnegative_int, default=0, help="episode index (default 0)"
    )
    parser.add_argument(
        "--out",
        type=output_file(".png", ".mp4"),
        help="output .png or .mp4 (default episode_NNNN.png here)",
    )
    parser.add_argument(
        "--frames", type=positive_int, default=12, help="frames in the contact sheet"
    )
    parser.add_argument(
        "--max-seconds", type=positive_float, default=20.0, help="length of the video"
    )


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from humdex.viz.dataset_view import ViewError, load_view, render_png, render_video

    out = Path(args.out or f"episode_{args.episode:04d}.png")
    view = load_view(args.dataset, args.episode)
    if out.suffix.lower() == ".png":
        render_png(view, out, n_frames=args.frames)
    elif out.suffix.lower() == ".mp4":
        render_video(view, out, max_seconds=args.max_seconds)
    else:
        raise ViewError(f"--out must end in .png or .mp4, got {out.name}")
    print(f"wrote {out}")
    return 0
