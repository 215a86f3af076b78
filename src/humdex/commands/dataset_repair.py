"""`humdex dataset repair DIR`: rebuild interrupted episodes from their journals."""

from __future__ import annotations

import argparse

COMMAND = ("dataset", "repair")
HELP = "rebuild episodes a killed recorder left without data.json, or mark them incomplete"


def register(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recording", help="recording folder holding episode_NNNN folders")


def run(args: argparse.Namespace) -> int:
    from humdex.record.repair import repair_recording

    results = repair_recording(args.recording)
    for r in results:
        print(f"{r.episode}: {r.message}")
    bad = sum(r.after == "incomplete" for r in results)
    broken = [r.episode for r in results if r.after == "broken"]
    print(f"{len(results)} episodes, {bad} incomplete")
    if broken:
        from humdex.errors import HumdexError

        raise HumdexError(f"cannot repair {', '.join(broken)} (see above); nothing was deleted")
    return 0
