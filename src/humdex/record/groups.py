"""Named groups of the exported 71-D state and 75-D action (the LeRobot layout, see
`lerobot.state_names` / `action_names`), each with the short names of its joints: what the
dataset viewer's legends and `humdex dataset stats` report per group."""

from __future__ import annotations

from dataclasses import dataclass

from humdex.assets.g1 import G1_JOINT_NAMES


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
    parts = (("left leg", 0, 6), ("right leg", 6, 12), ("waist", 12, 15), ("left arm", 15, 22),
             ("right arm", 22, 29))
    return [Group(label, slice(offset + a, offset + b), _short(G1_JOINT_NAMES[a:b]))
            for label, a, b in parts]


_FINGERS = ("fingers 1-5 (thumb..little) x joints 1-4",)


def _hands(offset: int) -> list[Group]:
    return [Group("left hand", slice(offset, offset + 20), _FINGERS),
            Group("right hand", slice(offset + 20, offset + 40), _FINGERS)]


STATE_GROUPS: tuple[Group, ...] = (
    Group("base", slice(0, 2), ("roll", "pitch")), *_body_groups(2), *_hands(31))
ACTION_GROUPS: tuple[Group, ...] = (
    Group("base velocity", slice(0, 2), ("vx", "vy")),
    Group("base pose", slice(2, 5), ("root z", "roll", "pitch")),
    Group("yaw rate", slice(5, 6), ("yaw rate",)),
    *_body_groups(6), *_hands(35))
