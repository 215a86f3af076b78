"""`humdex experiment hand-retargeting`: the HumDex paper's hand-retargeting trials (table B2) in
simulation: sub-task x hand input (glove, vision) x retargeter, with the paper's row beside."""

from __future__ import annotations

import argparse

COMMAND = ("experiment", "hand-retargeting")
HELP = "run the hand-retargeting trials (scanner, hanger, doll) for each input and retargeter and write the table"


def _names(allowed: tuple[str, ...], what: str):
    def parse(text: str) -> tuple[str, ...]:
        names = tuple(n.strip() for n in text.split(",") if n.strip())
        bad = [n for n in names if n not in allowed]
        if bad or not names:
            raise argparse.ArgumentTypeError(
                f"unknown {what} {', '.join(bad) or '(none)'}; use {','.join(allowed)}"
            )
        return names

    return parse


def register(parser: argparse.ArgumentParser) -> None:
    from humdex.tasks.experiment import INPUTS, METHODS, SUBTASKS
    from humdex.validate import nonnegative_int, output_dir, positive_int

    parser.add_argument(
        "--trials",
        type=positive_int,
        default=30,
        help="episodes per cell (default 30, as the paper)",
    )
    parser.add_argument(
        "--seed",
        type=nonnegative_int,
        default=0,
        help="seed of the first trial; trial k uses seed + k",
    )
    parser.add_argument(
        "--subtasks",
        type=_names(SUBTASKS, "sub-task"),
        default=SUBTASKS,
        help=f"comma-separated subset of {','.join(SUBTASKS)}",
    )
    parser.add_argument(
        "--inputs", type=_names(INPUTS, "input"), default=INPUTS, help="glove,vision"
    )
    parser.add_argument(
        "--methods",
        type=_names(METHODS, "method"),
        default=METHODS,
        help=f"comma-separated subset of {','.join(METHODS)}",
    )
    parser.add_argument(
        "--out", type=output_dir, help="folder for trials.jsonl, grid.json and table.md"
    )


def run(args: argparse.Namespace) -> int:
    import json
    import sys
    from pathlib import Path

    from humdex.tasks.experiment import run_grid, table

    out = Path(args.out) if args.out else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "trials.jsonl").write_text("")

    def report(row: dict) -> None:
        print(
            f"humdex experiment: {row['subtask']} {row['input']}+{row['method']} seed {row['seed']}: "
            f"{'success' if row['success'] else row['failure']} {row['subgoals']}",
            file=sys.stderr,
            flush=True,
        )
        if out is not None:
            with (out / "trials.jsonl").open("a") as f:
                f.write(json.dumps(row) + "\n")

    grid = run_grid(
        args.trials, args.seed, args.subtasks, args.inputs, args.methods, on_result=report
    )
    md = table(grid)
    if out is not None:
        (out / "grid.json").write_text(json.dumps(grid, indent=1) + "\n")
        (out / "table.md").write_text(md + "\n")
    print(md)
    return 0
