"""`humdex mocap replay FILE --as URI`: play a BVH file as a suit's live stream."""

from __future__ import annotations

import argparse

COMMAND = ("mocap", "replay")
HELP = "play a BVH file as an Xsens, Axis or Rokoko live stream (check a setup without the suit)"

_EPILOG = """streams (--as):
  xsens://HOST:PORT     MVN network streamer datagrams (UDP, default 9763)
  rokoko://HOST:PORT    Rokoko Studio JSON v3 datagrams (UDP, default 14043)
  axis://HOST:PORT      Axis BVH text frames, served over TCP here (default 7001)
  axis+udp://HOST:PORT  Axis BVH binary datagrams (UDP, default 7002)
then, in another shell: humdex teleop --body URI (printed at start).
"""


def register(parser: argparse.ArgumentParser) -> None:
    from humdex.validate import existing_file, nonnegative_float, positive_float

    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = _EPILOG
    parser.add_argument("file", type=existing_file, help="BVH file to play")
    parser.add_argument("--as", dest="uri", required=True, metavar="URI", help="stream to send")
    parser.add_argument("--loop", action="store_true", help="start over at the end of the file")
    parser.add_argument(
        "--speed", type=positive_float, default=1.0, help="playback speed (default 1)"
    )
    parser.add_argument(
        "--tpose",
        type=nonnegative_float,
        default=2.0,
        metavar="S",
        help="seconds of the file's rest pose sent first, for T-pose calibration",
    )
    parser.add_argument("--seconds", type=positive_float, default=None, help="stop after this long")
    parser.add_argument(
        "--hands",
        metavar="FILE.npy",
        type=existing_file,
        default=None,
        help="mediapipe21 keypoints (T, 21, 3) or (T, 2, 21, 3) sent as glove data (xsens, rokoko)",
    )
    parser.add_argument(
        "--hand-side",
        choices=("left", "right"),
        default="right",
        help="side of a one-hand --hands file",
    )
    parser.add_argument(
        "--profile",
        default="auto",
        metavar="NAME|map.yaml",
        help="skeleton profile of FILE for xsens/rokoko (default: detected)",
    )


def run(args: argparse.Namespace) -> int:
    import json
    import sys

    from humdex.mocap.stream_replay import StreamReplayer, receiver_uri

    replayer = StreamReplayer(
        args.file,
        args.uri,
        loop=args.loop,
        speed=args.speed,
        tpose_s=args.tpose,
        hands=args.hands,
        hand_side=args.hand_side,
        profile=args.profile,
    )
    print(
        f"humdex mocap replay: sending {args.file} as {args.uri}; receive with "
        f"--body {receiver_uri(args.uri, args.file)}",
        file=sys.stderr,
        flush=True,
    )
    try:
        stats = replayer.run(seconds=args.seconds)
    except KeyboardInterrupt:
        replayer.stop()
        stats = replayer.stats
    print(json.dumps(stats.as_dict()))
    return 0
