"""The `humdex` command.

Each subcommand lives in its own module under `humdex.commands` and declares:

    COMMAND = ("retarget", "body")      # path of the subcommand (group, then name)
    HELP = "one line for --help"
    def register(parser: argparse.ArgumentParser) -> None: ...   # add its arguments
    def run(args: argparse.Namespace) -> int: ...               # do the work

Modules are discovered, so a new capability adds a file and touches nothing here. Command
modules import only the standard library at module level: heavy imports go inside `run`,
which keeps `humdex --help` fast.

User errors (`HumdexError`) and bad arguments are printed as one line `humdex: error: ...`
with exit status 2.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from collections.abc import Sequence

from humdex import __version__
from humdex.errors import HumdexError

_GROUP_HELP = {
    "retarget": "retarget human motion onto the robot (body, hands)",
    "hand": "hand retargeting models: dataset, training, evaluation",
    "assets": "robot models and policies: list them, fetch them (checksums verified)",
    "dataset": "recorded episodes and LeRobot datasets: export, view, stats, repair",
    "train": "train policies",
    "mocap": "motion-capture streams: replay a BVH file as a suit's live stream",
}


class _UsageError(HumdexError):
    """A bad command line (argparse's error), reported like every other user error."""


class _Parser(argparse.ArgumentParser):
    """argparse, but its errors become one `humdex: error:` line naming the subcommand."""

    def error(self, message: str):
        command = self.prog.removeprefix("humdex").strip()
        where = f"{command}: " if command else ""
        raise _UsageError(f"{where}{message} (see `{self.prog} --help`)")


def _command_modules():
    import humdex.commands as package

    for info in sorted(pkgutil.iter_modules(package.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"humdex.commands.{info.name}")
        if hasattr(module, "COMMAND"):
            yield module


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="humdex",
        description="Humanoid whole-body dexterous teleoperation, data collection and imitation "
        "learning for the Unitree G1 with two Wuji hands.",
    )
    parser.add_argument("--version", action="version", version=f"humdex {__version__}")
    top = parser.add_subparsers(dest="command", metavar="COMMAND")
    groups: dict[str, argparse._SubParsersAction] = {}
    for module in _command_modules():
        path = tuple(module.COMMAND)
        if len(path) == 1:
            sub = top.add_parser(path[0], help=module.HELP, description=module.HELP)
        else:
            group = path[0]
            if group not in groups:
                gp = top.add_parser(group, help=_GROUP_HELP.get(group, group))
                groups[group] = gp.add_subparsers(dest=f"{group}_command", metavar="SUBCOMMAND")
                gp.set_defaults(func=_group_help(gp))
            sub = groups[group].add_parser(path[1], help=module.HELP, description=module.HELP)
        module.register(sub)
        sub.set_defaults(func=module.run)
    return parser


def _group_help(parser: argparse.ArgumentParser):
    def show(_args: argparse.Namespace) -> int:
        parser.print_help()
        return 2

    return show


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except _UsageError as exc:
        print(f"humdex: error: {exc}", file=sys.stderr)
        return 2
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except HumdexError as exc:
        print(f"humdex: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("humdex: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
