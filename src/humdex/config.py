"""Typed configuration: pydantic models loaded from YAML files.

Every configurable part defines a `pydantic.BaseModel` with defaults; `load_config` reads a YAML
file into it and reports a wrong key or type as one clear line naming the file.
"""

from __future__ import annotations

from pathlib import Path
from typing import TypeVar

import yaml
from pydantic import BaseModel, ValidationError

from humdex.errors import ConfigError

M = TypeVar("M", bound=BaseModel)


class StrictModel(BaseModel):
    """Base of humdex's config models: unknown keys are errors, not silently ignored."""

    model_config = {"extra": "forbid"}


def load_config(model: type[M], path: str | Path | None = None, **overrides) -> M:
    """Load `model` from a YAML file (or its defaults when `path` is None), then apply overrides."""
    data: dict = {}
    if path is not None:
        path = Path(path)
        if not path.is_file():
            raise ConfigError(f"config file not found: {path}")
        try:
            loaded = yaml.safe_load(path.read_text()) or {}
        except yaml.YAMLError as exc:  # PyYAML's message spans lines; keep its position and cause
            mark = getattr(exc, "problem_mark", None)
            where = f":{mark.line + 1}" if mark is not None else ""
            problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
            raise ConfigError(f"{path}{where}: not valid YAML: {problem}") from exc
        if not isinstance(loaded, dict):
            raise ConfigError(f"{path}: expected a mapping at the top level")
        data.update(loaded)
    data.update({k: v for k, v in overrides.items() if v is not None})
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        source = path or "options"
        raise ConfigError(f"{source}: {where}: {first['msg']}") from exc


def dump_config(config: BaseModel, path: str | Path) -> None:
    Path(path).write_text(yaml.safe_dump(config.model_dump(mode="json"), sort_keys=False))
