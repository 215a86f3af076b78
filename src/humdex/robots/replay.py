"""Reference-motion replay: stream a G1 motion as 35-D commands through the bus into the robot.

This is TWIST2's own sim2sim check (its motion server feeding its low-level server), used here to
verify the simulated robot: does it fall, how well does it track the reference joints and height.

Reference formats (`.npz`): TWIST2's motions, `fps`, `root_pos` (T,3), `root_rot_xyzw` (T,4, not
always unit length: normalised here), `dof_pos` (T,29, MuJoCo G1 order); and this project's own
`humdex retarget body` output, `qpos` (T,36: root xyz, root wxyz, 29 joints) on `timestamps` (T,).

The 35-D commands come from `humdex.retarget.command.build_commands`, the same conversion the
teleoperation path uses for IK output (planar velocity in the heading frame, height, roll,
pitch, yaw rate, 29 joints; resampled to the 50 Hz control rate).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from humdex.errors import ParseError
from humdex.npfiles import read_npz
from humdex.robots import twist2 as tw

FALL_TILT_RAD = 1.0


@dataclass
class ReferenceMotion:
    fps: float
    root_pos: np.ndarray  # (T, 3)
    root_quat: np.ndarray  # (T, 4) wxyz, unit
    dof_pos: np.ndarray  # (T, 29)
    timestamps: np.ndarray | None = None  #: (T,) seconds when not on the fps grid

    def times(self) -> np.ndarray:
        """Seconds of each frame from the first."""
        if self.timestamps is not None:
            return self.timestamps - self.timestamps[0]
        return np.arange(len(self.root_pos)) / self.fps

    @property
    def duration_s(self) -> float:
        return float(self.times()[-1])


def _from_retarget_output(path: Path, data) -> ReferenceMotion:
    """A `humdex retarget body` output: qpos (T, 36) on timestamps (T,)."""
    qpos = np.asarray(data["qpos"], dtype=np.float64)
    times = np.asarray(data["timestamps"], dtype=np.float64)
    n = len(qpos)
    if qpos.shape != (n, 7 + tw.NUM_JOINTS) or times.shape != (n,) or n < 2:
        raise ParseError(
            f"{path}: retarget output with qpos {qpos.shape} and timestamps "
            f"{times.shape}; expected (T, 36) and (T,), T >= 2"
        )
    if not (np.isfinite(qpos).all() and np.isfinite(times).all()):
        raise ParseError(f"{path}: motion contains NaN or inf")
    if not np.all(np.diff(times) > 0):
        raise ParseError(f"{path}: timestamps are not strictly increasing")
    fps = float(1.0 / np.median(np.diff(times)))
    quat_xyzw = qpos[:, [4, 5, 6, 3]]
    return ReferenceMotion(fps, qpos[:, :3], quat_xyzw, qpos[:, 7:], times)


def load_reference_motion(path: str | Path) -> ReferenceMotion:
    """Read a TWIST2 `.npz` motion or a `humdex retarget body` output; ParseError (one line)
    when it is neither."""
    path = Path(path)
    data = read_npz(path, "a TWIST2 motion or `humdex retarget body` output")
    if "qpos" in data and "timestamps" in data:
        motion = _from_retarget_output(path, data)  # root_quat still xyzw here
        return _normalised(path, motion, motion.root_quat)
    missing = [k for k in ("fps", "root_pos", "root_rot_xyzw", "dof_pos") if k not in data]
    if missing:
        raise ParseError(
            f"{path}: not a TWIST2 motion (no {', '.join(map(repr, missing))}) nor "
            "`humdex retarget body` output (qpos, timestamps)"
        )
    try:
        fps = float(data["fps"])
        root_pos = np.asarray(data["root_pos"], dtype=np.float64)
        quat_xyzw = np.asarray(data["root_rot_xyzw"], dtype=np.float64)
        dof_pos = np.asarray(data["dof_pos"], dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ParseError(
            f"{path}: not a TWIST2 motion (fps, root_pos, root_rot_xyzw, dof_pos must "
            f"be numbers): {exc}"
        ) from None
    n = len(root_pos)
    if not np.isfinite(fps) or fps <= 0:
        raise ParseError(f"{path}: fps must be a positive number, got {fps}")
    if root_pos.shape != (n, 3) or quat_xyzw.shape != (n, 4) or dof_pos.shape != (n, tw.NUM_JOINTS):
        raise ParseError(
            f"{path}: inconsistent shapes root_pos {root_pos.shape}, root_rot_xyzw "
            f"{quat_xyzw.shape}, dof_pos {dof_pos.shape}"
        )
    if n < 2:
        raise ParseError(f"{path}: a motion needs at least 2 frames, this one has {n}")
    if not (
        np.isfinite(root_pos).all() and np.isfinite(quat_xyzw).all() and np.isfinite(dof_pos).all()
    ):
        raise ParseError(f"{path}: motion contains NaN or inf")
    return _normalised(path, ReferenceMotion(fps, root_pos, quat_xyzw, dof_pos), quat_xyzw)


def _normalised(path: Path, motion: ReferenceMotion, quat_xyzw: np.ndarray) -> ReferenceMotion:
    """`motion` with its xyzw root quaternions as unit wxyz, w >= 0."""
    norms = np.linalg.norm(quat_xyzw, axis=1, keepdims=True)
    if np.any(norms < 0.5):
        raise ParseError(
            f"{path}: root quaternions far from unit length (min |q| {norms.min():.3f})"
        )
    quat = (quat_xyzw / norms)[:, [3, 0, 1, 2]]
    quat *= np.where(quat[:, :1] < 0, -1.0, 1.0)
    motion.root_quat = quat
    _check_bounds(path, motion)
    return motion


def _check_bounds(path: Path, motion: ReferenceMotion) -> None:
    """Refuse a motion whose commands would leave the robot's bounds (humdex.robots.limits):
    a finite 1e20 height or joint angle is as unusable as a NaN."""
    from humdex.robots.limits import body_command_problem

    with np.errstate(all="ignore"):
        commands, _, _ = motion_commands(motion)
    for k, command in enumerate(commands):
        problem = body_command_problem(command)
        if problem is not None:
            raise ParseError(
                f"{path}: at t = {k / tw.POLICY_HZ:.2f} s the command is outside the "
                f"robot's bounds: {problem}"
            )


def motion_commands(
    motion: ReferenceMotion, dt: float = 1.0 / tw.POLICY_HZ, seconds: float | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """35-D commands at the control rate (humdex.retarget.command), plus the reference root z and
    joints for scoring (which are the command's own height and joint entries)."""
    from humdex.retarget.command import build_commands

    qpos = np.concatenate([motion.root_pos, motion.root_quat, motion.dof_pos], axis=1)
    timestamps = motion.times()
    _, commands = build_commands(qpos, timestamps, resample_hz=1.0 / dt)
    if seconds is not None:
        commands = commands[: round(seconds / dt) + 1]
    return commands, commands[:, 2].copy(), commands[:, 6:].copy()


@dataclass
class ReplayReport:
    motion: str
    seconds: float
    fell: bool
    fell_at_s: float | None
    mean_joint_error_rad: float
    mean_root_z_error_m: float
    real_time_factor: float
    policy_ms_p50: float | None
    policy_ms_p99: float | None
    mode: str
    hands: bool

    def as_dict(self) -> dict:
        return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in self.__dict__.items()}


def replay(
    robot,
    bus,
    motion_path: str | Path,
    seconds: float | None = None,
    fast: bool = True,
    progress: bool = False,
) -> ReplayReport:
    """Stream the motion through `bus` into `robot` (via SimLoop) and score the tracking.

    Falling: |roll| or |pitch| > 1 rad, or the pelvis below min(0.5, reference z − 0.25). Scoring
    stops at a fall. Joint error: mean |q − q_ref| over joints and ticks; height error likewise.
    """
    import time

    from humdex.frames import RobotCommand
    from humdex.robots.sim_process import SimLoop

    motion = load_reference_motion(motion_path)
    commands, ref_z, ref_dof = motion_commands(motion, robot.control_dt, seconds)
    loop = SimLoop(robot, bus)
    joint_err, z_err = [], []
    fell_at = None
    policy_start = getattr(robot, "policy_calls", 0)

    def before_tick(k: int):
        nonlocal fell_at
        if k > 0:  # score the state produced by the previous tick against its reference
            joint_err.append(float(np.mean(np.abs(robot.joint_positions - ref_dof[k - 1]))))
            z = float(robot.pelvis_position[2])
            z_err.append(abs(z - ref_z[k - 1]))
            roll, pitch, _ = robot.roll_pitch_yaw
            if (
                abs(roll) > FALL_TILT_RAD
                or abs(pitch) > FALL_TILT_RAD
                or z < min(0.5, ref_z[k - 1] - 0.25)
            ):
                fell_at = k * robot.control_dt
                return False
        if k >= len(commands):
            return False
        bus.publish_command(RobotCommand(time.time(), commands[k]))
        return None

    stats = loop.run(
        seconds=(len(commands) + 1) * robot.control_dt,
        fast=fast,
        before_tick=before_tick,
        progress=progress,
    )
    calls = getattr(robot, "policy_calls", 0) - policy_start  # this replay's, of the kept ones
    policy_ms = np.array(list(getattr(robot, "policy_ms", ()))[-calls:] if calls else [])
    return ReplayReport(
        motion=Path(motion_path).name,
        seconds=round(stats.sim_s, 3),
        fell=fell_at is not None,
        fell_at_s=fell_at,
        mean_joint_error_rad=float(np.mean(joint_err)) if joint_err else float("nan"),
        mean_root_z_error_m=float(np.mean(z_err)) if z_err else float("nan"),
        real_time_factor=stats.sim_s / stats.wall_s if stats.wall_s > 0 else float("nan"),
        policy_ms_p50=float(np.percentile(policy_ms, 50)) if policy_ms.size else None,
        policy_ms_p99=float(np.percentile(policy_ms, 99)) if policy_ms.size else None,
        mode=robot.mode,
        hands=robot.has_hands,
    )
