"""A task scene with the simulated robot in it, and one scripted episode through the whole stack.

`TaskScene` compiles a task's scene once per process (the robot's cached model plus the task's
objects) and builds the SimRobot on it; `reset(variant, seed)` draws the scene from the seed
alone. `run_scripted_episode` runs the task's scripted operator through the unchanged teleop
path on one simulated clock, as `humdex.teleop.session.run_fast` does: operator frames into
manual sources at the mocap rate, the teleop loop (retargeting, safety, state machine) at its
rate publishing on an in-process bus, the robot stepping from the bus at its control rate. The
result does not depend on the machine's load.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from humdex.errors import ConfigError
from humdex.tasks.base import EpisodeMonitor, Outcome, Task
from humdex.tasks.operator import GRASP_POINT

_XML_MEMO: dict[tuple[str, bool], str] = {}

KINEMATIC_REFUSAL = (
    "tasks need the physics (policy) mode: the kinematic robot cannot move objects; "
    "run `humdex assets fetch twist2` (or drop --no-policy)"
)


def task_model_xml(task: Task, camera: bool = True) -> str:
    """The MJCF of `task`'s scene (the robot + its objects), built once per process."""
    from humdex.tasks.scene import task_spec

    key = (task.name, camera)
    if key not in _XML_MEMO:
        spec = task_spec(camera=camera)
        task.build(spec)
        spec.compile()
        _XML_MEMO[key] = spec.to_xml()
    return _XML_MEMO[key]


def task_model(task: Task, camera: bool = True):
    """The compiled scene of `task` (the robot + its objects)."""
    import mujoco

    return mujoco.MjModel.from_xml_string(task_model_xml(task, camera))


class TaskScene:
    """A task's scene and the simulated robot standing in it (physics mode only; `still`: a scene
    for pictures only, where the kinematic robot will do since nothing is stepped)."""

    def __init__(
        self, task: Task, mode: str = "auto", camera: bool = True, still: bool = False
    ) -> None:
        from humdex.assets.twist2 import twist2_policy_available
        from humdex.assets.wuji import WUJI_PALM_BODY
        from humdex.robots.g1_model import HAND_PREFIX
        from humdex.robots.sim import SimRobot
        from humdex.tasks.scene import hand_geoms

        if still:
            mode = "kinematic"
        elif mode == "kinematic" or (mode == "auto" and not twist2_policy_available()):
            raise ConfigError(KINEMATIC_REFUSAL)
        self.task = task
        self.robot = SimRobot(
            mode="kinematic" if still else "policy",
            hands=True,
            camera=camera,
            model=task_model(task, camera),
        )
        self.model, self.data = self.robot.model, self.robot.data
        self.hand_geoms = hand_geoms(self.model)
        self.all_hand_geoms = np.concatenate(list(self.hand_geoms.values()))
        self.palm = {
            s: self.model.body(HAND_PREFIX[s] + WUJI_PALM_BODY[s]).id for s in ("left", "right")
        }
        self._shoulder = {
            s: self.model.body(f"{s}_shoulder_pitch_link").id for s in ("left", "right")
        }
        self.params: dict = {}
        self.variant: str | None = None
        self.seed: int | None = None

    def reset(self, variant: str, seed: int) -> dict:
        """The robot's standing reset, then the task's scene for (variant, seed)."""
        import mujoco

        self.task.check_variant(variant)
        self.robot.reset()
        self.params = self.task.setup(self.model, self.data, variant, np.random.default_rng(seed))
        mujoco.mj_forward(self.model, self.data)
        self.variant, self.seed = variant, seed
        return self.params

    def camera_scene(self) -> tuple[str, dict]:
        """What a camera process needs to draw this scene: its MJCF and the run-time edits of
        the current variant (materials, fixed-body placements)."""
        return task_model_xml(self.task, True), {
            "geom_matid": self.model.geom_matid.copy(),
            "body_pos": self.model.body_pos.copy(),
        }

    def grasp_pose(self, side: str) -> tuple[np.ndarray, np.ndarray]:
        """The robot hand's grasp point (world) and palm rotation (world) now."""
        rot = self.data.xmat[self.palm[side]].reshape(3, 3)
        return self.data.xpos[self.palm[side]] + rot @ GRASP_POINT[side], rot.copy()

    def shoulder(self, side: str) -> np.ndarray:
        return self.data.xpos[self._shoulder[side]].copy()

    def pelvis(self) -> np.ndarray:
        return self.robot.pelvis_position


@dataclass
class EpisodeResult:
    """A finished episode: outcome, the scene parameters drawn, and what the stack reported."""

    task: str
    variant: str
    seed: int
    outcome: Outcome
    params: dict
    faults: dict = field(default_factory=dict)
    episode: str | None = None  #: the recorded episode's folder, when it was recorded and kept

    def as_dict(self) -> dict:
        out = {
            "task": self.task,
            "variant": self.variant,
            "seed": self.seed,
            **self.outcome.as_dict(),
            "scene": self.params,
            "faults": self.faults,
        }
        return out if self.episode is None else {**out, "episode": self.episode}


def _fell(robot) -> bool:
    from humdex.robots.outcome import FALL_HEIGHT_M, FALL_TILT_RAD

    rpy = robot.roll_pitch_yaw
    return (
        float(robot.pelvis_position[2]) < FALL_HEIGHT_M
        or max(abs(rpy[0]), abs(rpy[1])) > FALL_TILT_RAD
    )


def run_scripted_episode(
    scene: TaskScene,
    variant: str,
    seed: int,
    hand_method: str = "auto",
    on_step: Callable[[TaskScene, float], None] | None = None,
    loop_hz: float = 100.0,
    source_hz: float = 50.0,
    bus=None,
) -> EpisodeResult:
    """One episode of the task's scripted operator through the full teleop stack (see the module
    docstring); `on_step(scene, t)` runs after every robot control step (recording, video);
    `bus`: the in-process bus to use (a recorder samples it), a fresh one by default."""
    from humdex.bus.inprocess import InProcessBus
    from humdex.runtime.sim import SimRobotRunner
    from humdex.teleop.loop import LoopConfig
    from humdex.teleop.retargeting import BodyStage, build_hand_stages
    from humdex.teleop.session import ManualSource, build_loop

    task = scene.task
    params = scene.reset(variant, seed)
    rng = np.random.default_rng([seed, 1])  # the operator's own randomness, fixed by the seed
    operator = task.operator(scene, rng)
    bus = InProcessBus() if bus is None else bus
    runner = SimRobotRunner(scene.robot, bus, realtime=False)
    body_stage = BodyStage()
    body_stage.calibrate(operator.rest_frame())
    hands, _ = build_hand_stages(hand_method)
    body_src, hand_src = ManualSource("body"), ManualSource("hands", "task-hands")
    loop = build_loop(
        body_src,
        hand_src,
        body_stage,
        hands,
        bus,
        LoopConfig(rate_hz=loop_hz, auto_follow=True, ramp_s=1.0),
    )
    clock = [0.0]
    loop.clock = lambda: clock[0]
    monitor = EpisodeMonitor(task)
    dt = 1.0 / loop_hz
    robot_every = max(round(scene.robot.control_dt / dt), 1)
    next_frame = 0.0
    outcome = None
    k = 0
    while outcome is None:
        t = k * dt
        clock[0] = t
        while next_frame <= t + 1e-9:
            frame, hand_kp = operator.step(next_frame)
            body_src.push(frame, next_frame)
            hand_src.push(hand_kp, next_frame)
            next_frame += 1.0 / source_hz
        loop.tick(t)
        if k % robot_every == robot_every - 1:
            runner.step_once()
            sim_t = scene.robot.sim_time
            state = task.observe(scene.model, scene.data, _fell(scene.robot))
            outcome = monitor.update(task.judge(state, monitor.reached), sim_t)
            if on_step is not None:
                on_step(scene, sim_t)
        k += 1
    faults = {k: v for k, v in loop.faults.counts.items() if k != "transition" and v}
    return EpisodeResult(task.name, variant, seed, outcome, params, faults)
