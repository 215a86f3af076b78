"""The Redis key contract of TWIST2/HumDex, so a real G1 running TWIST2's low-level server and
HumDex's own tools interoperate with humdex unchanged. Values are JSON; stamps are int ms."""

from __future__ import annotations

ROBOT_KEY = "unitree_g1_with_hands"
SIDES = ("left", "right")

BODY_ACTION_DIM = 35
BODY_STATE_DIM = 34
HAND_DOF = 20
HAND_MODES = ("follow", "hold", "default")
DEX3_DOF = 7  #: Unitree Dex3 hand target (TWIST2's hand keys; humdex drives Wuji hands instead)
NECK_DOF = 2  #: neck command [yaw, pitch]


def action_body(robot: str = ROBOT_KEY) -> str:
    return f"action_body_{robot}"


T_ACTION = "t_action"


def dex3_hand_action(side: str, robot: str = ROBOT_KEY) -> str:
    return f"action_hand_{side}_{robot}"


def action_neck(robot: str = ROBOT_KEY) -> str:
    return f"action_neck_{robot}"


def twist2_command_keys(robot: str = ROBOT_KEY) -> dict[str, int]:
    """The command keys TWIST2's low-level servers read every policy tick, in their order, and
    the length of each JSON list. `deploy_real/server_low_level_g1_real.py` (the robot PC) and
    `deploy_real/server_low_level_g1_sim.py` (its sim2sim) GET all four in one pipeline and
    `json.loads` each, so one missing key crashes the server on its first tick; the body drives
    the policy, the Dex3 targets drive Unitree's hands (`--use_hand`), the neck is read but unused.
    `deploy_real/server_data_record.py` (TWIST2's recorder) reads the same four."""
    return {
        action_body(robot): BODY_ACTION_DIM,
        dex3_hand_action("left", robot): DEX3_DOF,
        dex3_hand_action("right", robot): DEX3_DOF,
        action_neck(robot): NECK_DOF,
    }


def twist2_read_set(robot: str = ROBOT_KEY) -> dict[str, int | None]:
    """Every key a publisher of robot commands writes in one atomic write per tick: the TWIST2
    command keys and `t_action` (None: a scalar int-ms stamp, read by TWIST2's
    `server_data_record.py`, by humdex's sim watchdog and recorder)."""
    return {**twist2_command_keys(robot), T_ACTION: None}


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
