"""The task contract: a scene builder, variants, seeded randomisation, a success predicate with
sub-goals and failure reasons, and the scripted operator's phases.

A task's predicate works on a small state record the task reads from the simulation
(`Task.observe`), so it can be checked on hand-built states too. `EpisodeMonitor` turns the
per-tick verdicts into an episode outcome: sub-goals latch once reached, success needs the goal
held for `Task.hold_s`, a fall or a drop ends the episode as a failure, and the time limit ends it
as a timeout.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from humdex.errors import ConfigError


@dataclass(frozen=True)
class Verdict:
    """One tick's judgement: goal met now, sub-goals met now, and a terminal failure (or None)."""

    goal: bool
    subgoals: dict[str, bool]
    failure: str | None = None


@dataclass
class Outcome:
    """How an episode ended."""

    success: bool
    failure: str | None  #: "fell", "dropped", "timeout", ... (None on success)
    subgoals: dict[str, bool]
    time_s: float  #: simulated time at the end

    def as_dict(self) -> dict:
        return {
            "success": self.success,
            "failure": self.failure,
            "subgoals": dict(self.subgoals),
            "time_s": round(self.time_s, 3),
        }


class Task:
    """Base of the tasks. Subclasses set the class attributes and implement the hooks."""

    name: str = "task"
    title: str = "Task"
    success_text: str = ""
    #: variant name -> what it changes
    variants: ClassVar[dict[str, str]] = {}
    subgoal_names: tuple[str, ...] = ()
    time_limit_s: float = 30.0
    hold_s: float = 1.0  #: the goal must hold this long

    # ---- scene -------------------------------------------------------------------------
    def build(self, spec) -> None:
        """Add the task's bodies, materials and cameras to the robot's spec."""
        raise NotImplementedError

    def setup(self, model, data, variant: str, rng: np.random.Generator) -> dict:
        """Place objects and switch materials for `variant` (after the robot's reset); returns
        the scene parameters drawn (for the episode's metadata)."""
        raise NotImplementedError

    # ---- predicate -----------------------------------------------------------------------
    def observe(self, model, data, fell: bool) -> Any:
        """The state record the predicate judges."""
        raise NotImplementedError

    def judge(self, state: Any, reached: dict[str, bool]) -> Verdict:
        """The verdict on `state`, given the sub-goals reached so far in the episode."""
        raise NotImplementedError

    # ---- operator --------------------------------------------------------------------------
    def phases(self, scene) -> list:
        """The scripted operator's phases (humdex.tasks.operator.Phase) for this scene."""
        raise NotImplementedError

    def operator(self, scene, rng: np.random.Generator):
        """The scripted operator playing `phases(scene)` (tasks whose operator needs more override)."""
        from humdex.tasks.operator import ScriptedOperator

        return ScriptedOperator(self.phases(scene), scene, rng)

    def check_variant(self, variant: str) -> str:
        if variant not in self.variants:
            raise ConfigError(
                f"task {self.name} has no variant {variant!r}; use one of "
                f"{', '.join(self.variants)}"
            )
        return variant


@dataclass
class EpisodeMonitor:
    """Accumulates verdicts into an Outcome (see the module docstring)."""

    task: Task
    held_since: float | None = None
    reached: dict[str, bool] = field(default_factory=dict)
    outcome: Outcome | None = None

    def __post_init__(self) -> None:
        self.reached = dict.fromkeys(self.task.subgoal_names, False)

    def update(self, verdict: Verdict, t: float) -> Outcome | None:
        """Feed one tick's verdict at time t; returns the Outcome once the episode is decided."""
        if self.outcome is not None:
            return self.outcome
        for name, ok in verdict.subgoals.items():
            self.reached[name] = self.reached.get(name, False) or bool(ok)
        if verdict.failure is not None:
            self.outcome = Outcome(False, verdict.failure, dict(self.reached), t)
        elif verdict.goal:
            if self.held_since is None:
                self.held_since = t
            if t - self.held_since >= self.task.hold_s - 1e-9:
                self.outcome = Outcome(True, None, dict(self.reached), t)
        else:
            self.held_since = None
        if self.outcome is None and t >= self.task.time_limit_s:
            self.outcome = Outcome(False, "timeout", dict(self.reached), t)
        return self.outcome
