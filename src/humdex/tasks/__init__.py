"""Simulated manipulation tasks: scenes around the simulated G1, variants, success predicates and
scripted human operators (PickBread, PlaceBasketOnShelf, OpenDoor)."""

from __future__ import annotations

from humdex.errors import ConfigError


def task_names() -> tuple[str, ...]:
    return tuple(_registry())


def _registry() -> dict:
    from humdex.tasks.hang_towel import HangTowel
    from humdex.tasks.open_door import OpenDoor
    from humdex.tasks.pick_bread import PickBread
    from humdex.tasks.place_basket import PlaceBasketOnShelf
    from humdex.tasks.retarget_trials import TRIALS
    from humdex.tasks.scan_pack import ScanPack

    return {
        cls.name: cls
        for cls in (PickBread, PlaceBasketOnShelf, OpenDoor, ScanPack, HangTowel, *TRIALS)
    }


def get_task(name: str):
    """A fresh instance of the task called `name` (one clear error for an unknown name)."""
    tasks = _registry()
    if name not in tasks:
        raise ConfigError(f"unknown task {name!r}; use one of {', '.join(tasks)}")
    return tasks[name]()
