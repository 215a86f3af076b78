"""The bus interface: the TWIST2/HumDex key contract over a key-value store (Redis or in memory).

Everything about the contract (key names, JSON vectors, int-ms stamps, validation) lives here,
once; a backend only moves strings. Reads are defensive because the other side may be any
process: a value that is not JSON, has the wrong length or holds NaN/inf is ignored (counted in
`malformed`, logged at its first occurrence and every 100th), never returned. Command values
must also lie inside the robot's physical bounds (humdex.robots.limits): a finite 1e20 is
counted and dropped like a NaN.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import time
from abc import ABC, abstractmethod
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from humdex.bus import keys
from humdex.frames import RobotCommand, RobotState
from humdex.robots.limits import body_command_problem, hand_target_problem

log = logging.getLogger("humdex.bus")


def now_ms() -> int:
    """Wall-clock milliseconds since the epoch: the stamp format of the contract."""
    return int(time.time() * 1000)


@dataclass
class CommandSample:
    """The command side of the bus as read at one instant (only well-formed values)."""

    body: np.ndarray | None = None
    body_stamp_ms: int | None = None
    hands: dict[str, np.ndarray] = field(default_factory=dict)
    hand_stamp_ms: dict[str, int] = field(default_factory=dict)
    hand_mode: dict[str, str] = field(default_factory=dict)
    #: keys of TWIST2's command read set that are missing ("missing") or unusable ("malformed")
    #: while a body command is on the bus: a TWIST2 low-level server would crash on each
    twist2_gaps: dict[str, str] = field(default_factory=dict)

    def body_age_s(self, now: int | None = None) -> float:
        """Seconds since the body command was written (inf when there is none)."""
        if self.body is None or self.body_stamp_ms is None:
            return math.inf
        return ((now if now is not None else now_ms()) - self.body_stamp_ms) / 1000.0


class Bus(ABC):
    """Contract-level reads and writes. Subclasses implement `_get_many` / `_set_many`."""

    def __init__(self, robot: str = keys.ROBOT_KEY):
        self.robot = robot
        self.malformed: Counter[str] = Counter()

    # ---- backend ------------------------------------------------------------------------
    @abstractmethod
    def _get_many(self, names: Sequence[str]) -> list[str | bytes | None]:
        """Values of `names` in order (None when absent or unreachable)."""

    @abstractmethod
    def _set_many(self, values: dict[str, str]) -> None:
        """Write all values (atomically where the backend can)."""

    def _set_then_get(
        self, values: dict[str, str], names: Sequence[str]
    ) -> list[str | bytes | None]:
        """Write `values`, then read `names`, in that order; backends that can send both in one
        round trip override it (Redis pipelines MSET and MGET)."""
        self._set_many(values)
        return self._get_many(names)

    def get_many(self, names: Sequence[str]) -> list[str | bytes | None]:
        """Raw values of any keys in one round trip (None when absent or unreachable): for
        readers of keys beyond the command/state contract, such as the recorder's stamps and
        hand tracking. Decoding and validation are the caller's."""
        return self._get_many(names)

    def close(self) -> None:
        """Release the connection; the default has none."""

    # ---- decoding -----------------------------------------------------------------------
    def _warn(self, name: str, why: str) -> None:
        self.malformed[name] += 1
        count = self.malformed[name]
        if count == 1 or count % 100 == 0:
            log.warning("ignored malformed value on %s (%s); %d so far", name, why, count)

    def _vector(self, name: str, raw, dim: int) -> np.ndarray | None:
        if raw is None:
            return None
        try:
            value = json.loads(raw)
        except (ValueError, TypeError, UnicodeDecodeError):
            self._warn(name, "not JSON")
            return None
        if not isinstance(value, list) or len(value) != dim:
            self._warn(name, f"expected a list of {dim} numbers")
            return None
        try:
            vec = np.array(value, dtype=np.float64)
        except (ValueError, TypeError):
            self._warn(name, "non-numeric entries")
            return None
        if vec.shape != (dim,) or not np.isfinite(vec).all():
            self._warn(name, "NaN, inf or nested entries")
            return None
        return vec

    def _bounded(self, name: str, vec: np.ndarray | None, problem) -> np.ndarray | None:
        """`vec` when `problem(vec)` finds nothing wrong; else None, counted as malformed."""
        if vec is None:
            return None
        why = problem(vec)
        if why is not None:
            self._warn(name, f"out of bounds: {why}")
            return None
        return vec

    def _stamp(self, name: str, raw) -> int | None:
        if raw is None:
            return None
        try:
            value = json.loads(raw)
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not math.isfinite(value)
            ):
                raise ValueError
            return int(value)
        except (ValueError, TypeError, UnicodeDecodeError):
            self._warn(name, "stamp is not a number of milliseconds")
            return None

    def _mode(self, name: str, raw) -> str | None:
        if raw is None:
            return None
        text = raw.decode(errors="replace") if isinstance(raw, bytes) else str(raw)
        text = text.strip()
        if text.startswith('"'):  # also accept a JSON string
            with contextlib.suppress(ValueError):
                text = json.loads(text)
        if text not in keys.HAND_MODES:
            self._warn(name, f"mode must be one of {'/'.join(keys.HAND_MODES)}")
            return None
        return text

    # ---- command side -------------------------------------------------------------------
    def publish_command(self, command: RobotCommand, stamp_ms: int | None = None) -> None:
        """Write body, hand targets and modes of `command` with one stamp (now by default), in one
        write. With a body it writes TWIST2's whole read set (`keys.twist2_read_set`): the Dex3
        hand and neck targets too, zeros where the command has none, since TWIST2's low-level
        server crashes on a missing key."""
        stamp = now_ms() if stamp_ms is None else int(stamp_ms)
        values: dict[str, str] = {}
        if command.body is not None:
            values[keys.action_body(self.robot)] = _dump_vector(command.body, keys.BODY_ACTION_DIM)
            for side in keys.SIDES:
                dex3 = command.dex3.get(side)
                values[keys.dex3_hand_action(side, self.robot)] = _dump_vector(
                    np.zeros(keys.DEX3_DOF) if dex3 is None else dex3, keys.DEX3_DOF
                )
            neck = np.zeros(keys.NECK_DOF) if command.neck is None else command.neck
            values[keys.action_neck(self.robot)] = _dump_vector(neck, keys.NECK_DOF)
            values[keys.T_ACTION] = str(stamp)
        for side, target in command.hands.items():
            values[keys.hand_action(side, self.robot)] = _dump_vector(target, keys.HAND_DOF)
            values[keys.t_hand_action(side, self.robot)] = str(stamp)
        for side, mode in command.hand_mode.items():
            if mode not in keys.HAND_MODES:
                raise ValueError(f"hand mode must be one of {keys.HAND_MODES}, got {mode!r}")
            values[keys.hand_mode(side, self.robot)] = mode
        self._set_many(values)

    def read_command(self, sides: Sequence[str] = keys.SIDES) -> CommandSample:
        names = self._command_names(tuple(sides))
        return self._decode_command(names, self._get_many(names), tuple(sides))

    def _command_names(self, sides: tuple[str, ...]) -> list[str]:
        """The command keys for `sides`: body, t_action, then target, stamp and mode per side,
        then the rest of TWIST2's command keys (Dex3 hands, neck), read only to check them."""
        names = [keys.action_body(self.robot), keys.T_ACTION]
        for side in sides:
            names += [
                keys.hand_action(side, self.robot),
                keys.t_hand_action(side, self.robot),
                keys.hand_mode(side, self.robot),
            ]
        return names + list(keys.twist2_command_keys(self.robot))[1:]

    def _decode_command(self, names: list[str], raw: list, sides: tuple[str, ...]) -> CommandSample:
        sample = CommandSample()
        body = self._bounded(
            names[0], self._vector(names[0], raw[0], keys.BODY_ACTION_DIM), body_command_problem
        )
        stamp = self._stamp(names[1], raw[1])
        if body is not None and stamp is not None:
            sample.body, sample.body_stamp_ms = body, stamp
        for i, side in enumerate(sides):
            j = 2 + 3 * i
            target = self._bounded(
                names[j],
                self._vector(names[j], raw[j], keys.HAND_DOF),
                lambda q, side=side: hand_target_problem(side, q),
            )
            hand_stamp = self._stamp(names[j + 1], raw[j + 1])
            if target is not None:
                sample.hands[side] = target
                if hand_stamp is not None:
                    sample.hand_stamp_ms[side] = hand_stamp
            mode = self._mode(names[j + 2], raw[j + 2])
            if mode is not None:
                sample.hand_mode[side] = mode
        if raw[0] is not None:  # a publisher is on the bus: is its key set TWIST2's?
            extra = len(keys.twist2_command_keys(self.robot)) - 1  # read last by _command_names
            values = dict(zip(names[-extra:], raw[-extra:], strict=True))
            for name, dim in keys.twist2_command_keys(self.robot).items():
                if name == names[0]:
                    value, decoded = raw[0], body
                else:
                    value = values[name]
                    decoded = None if value is None else self._vector(name, value, dim)
                if value is None:
                    sample.twist2_gaps[name] = "missing"
                elif decoded is None:
                    sample.twist2_gaps[name] = "malformed"
        return sample

    # ---- state side ---------------------------------------------------------------------
    def publish_state(self, state: RobotState, stamp_ms: int | None = None) -> None:
        """Write the 34-D body state, hand states and their stamps."""
        self._set_many(self._state_values(state, stamp_ms))

    def publish_state_read_command(
        self, state: RobotState, stamp_ms: int | None = None, sides: Sequence[str] = keys.SIDES
    ) -> CommandSample:
        """`publish_state` then `read_command`, in one round trip where the backend allows: the
        boundary between two back-to-back control ticks (the state of one, the command of the next)."""
        sides = tuple(sides)
        names = self._command_names(sides)
        raw = self._set_then_get(self._state_values(state, stamp_ms), names)
        return self._decode_command(names, raw, sides)

    def _state_values(self, state: RobotState, stamp_ms: int | None) -> dict[str, str]:
        stamp = str(now_ms() if stamp_ms is None else int(stamp_ms))
        values = {
            keys.state_body(self.robot): _dump_vector(state.body, keys.BODY_STATE_DIM),
            keys.T_STATE: stamp,
        }
        for side, q in state.hands.items():
            values[keys.hand_state(side, self.robot)] = _dump_vector(q, keys.HAND_DOF)
            values[keys.t_hand_state(side, self.robot)] = stamp
        return values

    def publish_hand_state(self, side: str, q: np.ndarray, stamp_ms: int | None = None) -> None:
        stamp = now_ms() if stamp_ms is None else int(stamp_ms)
        self._set_many(
            {
                keys.hand_state(side, self.robot): _dump_vector(q, keys.HAND_DOF),
                keys.t_hand_state(side, self.robot): str(stamp),
            }
        )

    def read_state(self, sides: Sequence[str] = keys.SIDES) -> RobotState | None:
        """The robot's last published state (timestamp: epoch seconds of t_state), None if absent."""
        names = [keys.state_body(self.robot), keys.T_STATE] + [
            keys.hand_state(s, self.robot) for s in sides
        ]
        raw = self._get_many(names)
        body = self._vector(names[0], raw[0], keys.BODY_STATE_DIM)
        stamp = self._stamp(names[1], raw[1])
        if body is None or stamp is None:
            return None
        hands = {}
        for side, value, name in zip(sides, raw[2:], names[2:], strict=True):
            q = self._vector(name, value, keys.HAND_DOF)
            if q is not None:
                hands[side] = q
        return RobotState(timestamp=stamp / 1000.0, body=body, hands=hands)


def _dump_vector(values, dim: int) -> str:
    """JSON list of `dim` finite floats; anything else is a programming error, refused loudly."""
    vec = np.asarray(values, dtype=np.float64).reshape(-1)
    if vec.shape != (dim,) or not np.isfinite(vec).all():
        raise ValueError(
            f"refusing to publish a vector of shape {vec.shape} with non-finite values"
            if vec.shape == (dim,)
            else f"expected {dim} values, got {vec.shape[0]}"
        )
    return json.dumps(vec.tolist())
