"""The asset cache folder: downloaded policies and derived files (decimated meshes, built models)."""

from __future__ import annotations

import os
from pathlib import Path


def asset_dir() -> Path:
    """`HUMDEX_ASSET_DIR` when set, else `$XDG_CACHE_HOME/humdex` (default `~/.cache/humdex`)."""
    env = os.environ.get("HUMDEX_ASSET_DIR")
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "humdex"
