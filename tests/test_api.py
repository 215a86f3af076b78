"""The Python API: a cheap `import humdex`, every exported name resolves, the README example runs."""

from __future__ import annotations

import importlib
import re
import subprocess
import sys
from pathlib import Path

import pytest

import humdex

README = Path(__file__).resolve().parents[1] / "README.md"
PACKAGES = [
    "humdex",
    "humdex.assets",
    "humdex.bus",
    "humdex.mocap",
    "humdex.record",
    "humdex.retarget",
    "humdex.retarget.hand",
    "humdex.robots",
    "humdex.runtime",
    "humdex.teleop",
    "humdex.policy.act",
]


def test_import_humdex_loads_no_heavy_dependency():
    code = (
        "import sys, humdex, humdex.runtime, humdex.robots, humdex.policy.act; "
        "print(sorted(m for m in ('numpy', 'mujoco', 'torch', 'av', 'redis') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("name", PACKAGES)
def test_every_exported_name_resolves(name):
    package = importlib.import_module(name)
    assert package.__all__, f"{name} exports nothing"
    for export in package.__all__:
        value = getattr(package, export)
        assert getattr(value, "__name__", export) == export or not callable(value), (name, export)
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        package.nope  # noqa: B018 - the attribute access is the test


def test_top_level_names_are_the_subpackages_objects():
    from humdex.record.recorder import Recorder
    from humdex.robots.sim import SimRobot

    assert humdex.SimRobot is SimRobot and humdex.Recorder is Recorder


def test_readme_python_api_example_runs(capsys):
    section = README.read_text().split("## Python API", 1)[1].split("\n## ", 1)[0]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    exec(compile(code, "README.md", "exec"), {})
    out = capsys.readouterr().out
    n, err = re.fullmatch(r"(\d+) commands; joint error ([0-9.]+) rad\n", out).groups()
    assert int(n) == 60 and float(err) < 0.01  # the kinematic robot reaches its targets
