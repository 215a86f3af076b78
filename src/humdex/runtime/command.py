"""The command a robot is sent each tick and the mode state machine: idle / follow / hold /
default, with a smooth cosine ramp from the command being sent to the new mode's target on every
transition.

- idle: the safe idle command (`[0, 0, 0.8, 0, 0, 0, q_default]`, hands open);
- follow: the operator's retargeted command, live;
- hold: the command that was being sent when hold began, frozen;
- default: the default pose, reached *immediately* (e-stop: no ramp).

The ramp blends from the command sent at the moment of the transition towards the (possibly
moving) target, `out = start + w(s) (target - start)` with `w = (1 - cos(pi s)) / 2`, so the
output is continuous and its velocity is zero at both ends.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

MODES = ("idle", "follow", "hold", "default")

#: TWIST2's default joint pose (its `default_dof_pos`), G1 joint order.
Q_DEFAULT = np.array(
    [-0.2, 0, 0, 0.4, -0.2, 0] * 2
    + [0, 0, 0]
    + [0, 0.4, 0, 1.2, 0, 0, 0]
    + [0, -0.4, 0, 1.2, 0, 0, 0],
    dtype=float,
)
#: The idle (safe) 35-D body command: zero velocities, root height 0.8, level, q_default.
IDLE_BODY = np.concatenate([[0.0, 0.0, 0.8, 0.0, 0.0, 0.0], Q_DEFAULT])
#: Hands open (all Wuji joints at zero).
OPEN_HAND = np.zeros(20)


def cosine_weight(s: float) -> float:
    """Ramp weight in [0, 1] for progress s in [0, 1] (zero slope at both ends)."""
    s = min(max(s, 0.0), 1.0)
    return 0.5 - 0.5 * float(np.cos(np.pi * s))


@dataclass
class Command:
    """The vectors the state machine outputs each tick: 35-D body and 20-D per hand."""

    body: np.ndarray
    hands: dict[str, np.ndarray] = field(default_factory=dict)

    def copy(self) -> Command:
        return Command(self.body.copy(), {k: v.copy() for k, v in self.hands.items()})

    def flat(self) -> np.ndarray:
        return np.concatenate([self.body] + [self.hands[k] for k in sorted(self.hands)])


def idle_command(
    sides: tuple[str, ...] = ("left", "right"),
    hand_limits: tuple[np.ndarray, np.ndarray] | None = None,
) -> Command:
    """The idle command; with `hand_limits`, the open hand moved inside them (the Wuji thumb's
    first joint stops above zero, so an all-zero hand would be clamped on every tick)."""
    hand = OPEN_HAND if hand_limits is None else np.clip(OPEN_HAND, *hand_limits)
    return Command(IDLE_BODY.copy(), {s: hand.copy() for s in sides})


def command_from_state(state_body: np.ndarray, hands: dict[str, np.ndarray]) -> Command:
    """The command that holds the robot where it stands: its measured roll, pitch and joints
    (34-D state: angular velocity 3, roll, pitch, 29 joints), zero rates, the idle height."""
    body = IDLE_BODY.copy()
    body[3:5] = state_body[3:5]
    body[6:] = state_body[5:34]
    return Command(body, {k: np.asarray(v, dtype=float).copy() for k, v in hands.items()})


@dataclass
class Transition:
    time: float
    source: str
    target: str
    reason: str


class StateMachine:
    """Tracks the mode, ramps on transitions and records each transition with its time."""

    def __init__(
        self,
        ramp_s: float = 1.0,
        sides: tuple[str, ...] = ("left", "right"),
        default: Command | None = None,
        idle: Command | None = None,
    ) -> None:
        self.ramp_s = ramp_s
        self.idle = idle or idle_command(sides)
        self.default = default or idle_command(sides)
        self.mode = "idle"
        self.transitions: list[Transition] = []
        self._output = self.idle.copy()
        self._ramp_start: Command | None = None
        self._ramp_t0 = 0.0
        self._ramp_len = 0.0
        self._hold: Command | None = None

    @property
    def ramping(self) -> bool:
        return self._ramp_start is not None

    @property
    def output(self) -> Command:
        """The last command produced by `update`."""
        return self._output

    def set_mode(
        self, mode: str, now: float, reason: str = "", ramp_s: float | None = None
    ) -> bool:
        """Switch to `mode` (ramping from the current output); False when already there."""
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}; expected one of {MODES}")
        if mode == self.mode:
            return False
        self.transitions.append(Transition(now, self.mode, mode, reason))
        self.mode = mode
        self._hold = self._output.copy() if mode == "hold" else None
        length = 0.0 if mode == "default" else (self.ramp_s if ramp_s is None else ramp_s)
        if length > 0:
            self._ramp_start = self._output.copy()
            self._ramp_t0 = now
            self._ramp_len = length
        else:
            self._ramp_start = None
        return True

    def start_from(self, pose: Command, now: float, ramp_s: float | None = None) -> None:
        """Begin at `pose` (the robot's measured pose) and ramp from it into the current mode's
        target, so the first command sent is where the robot is, not a jump to idle."""
        hands = {k: pose.hands.get(k, v).copy() for k, v in self._output.hands.items()}
        self._output = Command(pose.body.copy(), hands)
        self._ramp_start = self._output.copy()
        self._ramp_t0 = now
        self._ramp_len = self.ramp_s if ramp_s is None else ramp_s

    def _target(self, live: Command | None) -> Command:
        if self.mode == "follow" and live is not None:
            return live
        if self.mode == "follow":  # nothing retargeted yet: stay where we are
            return self._output
        if self.mode == "hold" and self._hold is not None:  # set on entering hold
            return self._hold
        if self.mode == "default":
            return self.default
        return self.idle

    def update(self, now: float, live: Command | None = None) -> Command:
        """This tick's command: the mode's target, blended in while a ramp is running.

        `live` is the newest retargeted operator command (used in follow); hand entries missing
        from it keep their previous values.
        """
        target = self._target(live)
        if live is not None and self.mode == "follow":
            hands = {k: target.hands.get(k, v) for k, v in self._output.hands.items()}
            target = Command(target.body, hands)
        if self._ramp_start is not None:
            w = cosine_weight((now - self._ramp_t0) / self._ramp_len)
            start = self._ramp_start
            out = Command(
                start.body + w * (target.body - start.body),
                {k: start.hands[k] + w * (target.hands[k] - start.hands[k]) for k in start.hands},
            )
            if w >= 1.0:
                self._ramp_start = None
        else:
            out = target.copy()
        self._output = out
        return out
