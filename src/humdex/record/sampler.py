"""What the recorder reads from the bus at each slot: every key of its mode in one MGET, each
value validated against the TWIST2/HumDex contract (a malformed one is recorded as None and
counted), hand tracking's own stamp lifted next to it."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

from humdex.bus import keys


@dataclass
class _Spec:
    field: str
    key: str
    kind: str  # vector | stamp | json
    dim: int = 0
    absent: object = None  #: recorded when the key is not on the bus


def _specs(mode: str, robot: str) -> list[_Spec]:
    specs = [
        _Spec("action_body", keys.action_body(robot), "vector", keys.BODY_ACTION_DIM),
        _Spec("t_action", keys.T_ACTION, "stamp"),
        # HumDex's converter reads it from every frame; zeros: the robot has no neck
        _Spec(
            "action_neck",
            keys.action_neck(robot),
            "vector",
            keys.NECK_DOF,
            absent=[0.0] * keys.NECK_DOF,
        ),
    ]
    for side in keys.SIDES:
        specs += [
            _Spec(
                f"action_wuji_qpos_target_{side}",
                keys.hand_action(side, robot),
                "vector",
                keys.HAND_DOF,
            ),
            _Spec(f"t_action_wuji_hand_{side}", keys.t_hand_action(side, robot), "stamp"),
            _Spec(f"hand_tracking_{side}", keys.hand_tracking(side, robot), "json"),
        ]
    if mode == "robot":
        specs += [
            _Spec("state_body", keys.state_body(robot), "vector", keys.BODY_STATE_DIM),
            _Spec("t_state", keys.T_STATE, "stamp"),
        ]
        for side in keys.SIDES:
            specs += [
                _Spec(
                    f"state_wuji_hand_{side}", keys.hand_state(side, robot), "vector", keys.HAND_DOF
                ),
                _Spec(f"t_state_wuji_hand_{side}", keys.t_hand_state(side, robot), "stamp"),
            ]
    return specs


class BusSampler:
    """Reads every key a mode records in one round trip and validates each value.

    Works on the project's `humdex.bus.Bus` through its raw multi-key read (`get_many`); the
    recorder's keys go beyond the command/state contract (hand tracking, hand-state stamps), so
    this adapter does the decoding itself. A value
    that is not what the contract says is recorded as None and counted in `malformed`.
    """

    def __init__(self, bus, mode: str, robot: str = keys.ROBOT_KEY):
        self.bus = bus
        self.specs = _specs(mode, robot)
        self.names = [s.key for s in self.specs]
        self.malformed: dict[str, int] = {}

    def _bad(self, name: str) -> None:
        self.malformed[name] = self.malformed.get(name, 0) + 1

    def sample(self) -> dict:
        values = {}
        for spec, raw in zip(self.specs, self.bus.get_many(self.names), strict=True):
            values[spec.field] = spec.absent if raw is None else self._decode(spec, raw)
            if spec.kind == "json":
                tracking = values[spec.field]
                stamp = tracking.get("timestamp") if isinstance(tracking, dict) else None
                values["t_" + spec.field] = stamp
        return values

    def _decode(self, spec: _Spec, raw):
        try:
            value = json.loads(raw)
        except (ValueError, TypeError, UnicodeDecodeError):
            self._bad(spec.field)
            return None
        if spec.kind == "stamp":
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not math.isfinite(value)
            ):
                self._bad(spec.field)
                return None
            return int(value)
        if spec.kind == "vector":
            ok = (
                isinstance(value, list)
                and len(value) == spec.dim
                and all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                    for v in value
                )
            )
            if not ok:
                self._bad(spec.field)
                return None
        return value
