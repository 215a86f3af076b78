"""humdex: humanoid whole-body dexterous teleoperation, data collection and imitation learning.

The names below are the Python API (see the README's "Python API" section). They are resolved
on first use, so `import humdex` imports neither NumPy, MuJoCo nor torch.
"""

from __future__ import annotations

from humdex._lazy import lazy_getattr

__version__ = "0.1.0"

_EXPORTS: dict[str, str] = {
    # data types and errors
    "HumanFrame": "frames",
    "HumanMotion": "frames",
    "HandKeypoints": "frames",
    "RobotCommand": "frames",
    "RobotState": "frames",
    "HumdexError": "errors",
    # operator input
    "load_bvh_motion": "mocap.bvh",
    "Skeleton": "mocap.body_model",
    "SyntheticOperator": "mocap.synthetic",
    # retargeting
    "BodyRetargeter": "retarget.body",
    "load_body_config": "retarget.body_config",
    "build_commands": "retarget.command",
    "CommandStream": "retarget.command",
    "HandRetargeter": "retarget.hand.base",
    "MLPRetargeter": "retarget.hand.mlp",
    "HandOptimizer": "retarget.hand.optimizer",
    # robot and bus
    "SimRobot": "robots.sim",
    "RedisBus": "bus.redis_bus",
    "InProcessBus": "bus.inprocess",
    "TeleopLoop": "teleop.loop",
    "LoopConfig": "teleop.loop",
    # data and learning
    "Recorder": "record.recorder",
    "RecorderConfig": "record.recorder",
    "load_episode": "record.episode",
    "export_lerobot": "record.lerobot",
    "ACTPolicy": "policy.act.modeling_act",
    "ACTConfig": "policy.act.configuration_act",
    "load_checkpoint": "policy.act.checkpoint",
}

__getattr__ = lazy_getattr(__name__, _EXPORTS)

__all__ = sorted(_EXPORTS)
