import importlib
import pkgutil
import subprocess
import sys

import humdex.commands
from humdex.cli import build_parser, main
from humdex.errors import HumdexError


def _modules():
    for info in pkgutil.iter_modules(humdex.commands.__path__):
        if not info.name.startswith("_"):
            yield importlib.import_module(f"humdex.commands.{info.name}")


def test_every_command_module_is_complete_and_listed():
    text = build_parser().format_help()
    for module in _modules():
        for attr in ("COMMAND", "HELP", "register", "run"):
            assert hasattr(module, attr), f"{module.__name__} lacks {attr}"
        assert module.COMMAND[0] in text


def test_help_exits_zero():
    out = subprocess.run([sys.executable, "-m", "humdex", "--help"], capture_output=True, text=True)
    assert out.returncode == 0
    assert "COMMAND" in out.stdout


def test_no_command_prints_help_and_fails(capsys):
    assert main([]) == 2
    assert "usage: humdex" in capsys.readouterr().out


def test_user_error_is_one_line_and_exit_2(monkeypatch, capsys):
    parser = build_parser()

    def failing(_args):
        raise HumdexError("file walk.bvh: line 3: expected ROOT")

    args = parser.parse_args([])
    args.func = failing
    monkeypatch.setattr(
        "humdex.cli.build_parser", lambda: type("P", (), {"parse_args": lambda s, a: args})()
    )
    assert main([]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["humdex: error: file walk.bvh: line 3: expected ROOT"]
