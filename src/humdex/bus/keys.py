"""The Redis key contract of TWIST2/HumDex, so a real G1 running TWIST2's low-level server and
HumDex's own tools interoperate with humdex unchanged. Values are JSON; stamps are int ms."""

from __future__ import annotations

ROBOT_KEY = "unitree_g1_with_hands"
SIDES = ("left", "right")

BODY_ACTION_DIM = 35
BODY_STATE_DIM = 34
HAND_DOF = 20
HAND_MODES = ("follow", "hold", "default")


def action_body(robot: str = ROBOT_KEY) -> str:
    return f"action_body_{robot}"


T_ACTION = "t_action"


def state_body(robot: str = ROBOT_KEY) -> str:
    return f"state_body_{robot}"


T_STATE = "t_state"


def hand_action(side: str, robot: str = ROBOT_KEY) -> str:
    return f"action_wuji_qpos_target_{side}_{robot}"


def t_hand_action(side: str, robot: str = ROBOT_KEY) -> str:
    return f"t_action_wuji_hand_{side}_{robot}"


def hand_state(side: str, robot: str = ROBOT_KEY) -> str:
    return f"state_wuji_hand_{side}_{robot}"


def t_hand_state(side: str, robot: str = ROBOT_KEY) -> str:
    return f"t_state_wuji_hand_{side}_{robot}"


def hand_mode(side: str, robot: str = ROBOT_KEY) -> str:
    return f"wuji_hand_mode_{side}_{robot}"


def hand_tracking(side: str, robot: str = ROBOT_KEY) -> str:
    return f"hand_tracking_{side}_{robot}"
