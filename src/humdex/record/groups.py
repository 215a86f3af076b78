"""Named groups of the exported 71-D state and 75-D action (the LeRobot layout, see
`humdex.layout.PolicyState.NAMES` / `PolicyAction.NAMES`), each with the short names of its joints: what the
dataset viewer's legends and `humdex dataset stats` report per group."""

from __future__ import annotations

from dataclasses import dataclass

from humdex.assets.g1 import G1_JOINT_NAMES
from humdex.layout import BodyCommand, PolicyAction, PolicyState


@dataclass(frozen=True)
class Group:
    label: str
    span: slice
    joints: tuple[str, ...]  #: short names, in order

    def legend(self) -> str:
        """`label: a, b, c` with the group's joint names (fingers summarised)."""
        return f"{self.label}: {', '.join(self.joints)}"


def _short(names) -> tuple[str, ...]:
    out = []
    for name in names:
        for prefix in ("left_", "right_"):
            name = name.removeprefix(prefix)
        out.append(name.removesuffix("_joint").replace("_", " "))
    return tuple(out)


def _body_groups(offset: int) -> list[Group]:
    parts = (
        ("left leg", 0, 6),
        ("right leg", 6, 12),
        ("waist", 12, 15),
        ("left arm", 15, 22),
        ("right arm", 22, 29),
    )
    return [
        Group(label, slice(offset + a, offset + b), _short(G1_JOINT_NAMES[a:b]))
        for label, a, b in parts
    ]


_FINGERS = ("fingers 1-5 (thumb..little) x joints 1-4",)


def _hands(offset: int) -> list[Group]:
    return [
        Group("left hand", slice(offset, offset + 20), _FINGERS),
        Group("right hand", slice(offset + 20, offset + 40), _FINGERS),
    ]


STATE_GROUPS: tuple[Group, ...] = (
    Group("base", PolicyState.ROLL_PITCH, ("roll", "pitch")),
    *_body_groups(PolicyState.JOINTS.start),
    *_hands(PolicyState.HANDS["left"].start),
)
ACTION_GROUPS: tuple[Group, ...] = (
    Group("base velocity", BodyCommand.VELOCITY_XY, ("vx", "vy")),
    Group(
        "base pose",
        slice(BodyCommand.ROOT_Z, BodyCommand.ROLL_PITCH.stop),
        ("root z", "roll", "pitch"),
    ),
    Group("yaw rate", slice(BodyCommand.YAW_RATE, BodyCommand.YAW_RATE + 1), ("yaw rate",)),
    *_body_groups(BodyCommand.JOINTS.start),
    *_hands(PolicyAction.HANDS["left"].start),
)
