"""Reference-motion replay: stream a G1 motion as 35-D commands through the bus into the robot.

This is TWIST2's own sim2sim check (its motion server feeding its low-level server), used here to
verify the simulated robot: does it fall, how well does it track the reference joints and height.

Reference format (TWIST2's motions, `.npz`): `fps`, `root_pos` (T,3), `root_rot_xyzw` (T,4, not
always unit length: normalised here), `dof_pos` (T,29, MuJoCo G1 order).

The 35-D command of a reference instant follows TWIST2's motion server: root linear velocity
(world finite difference rotated into the root frame) x, y; root height; roll, pitch; root angular
velocity about the root z axis; the 29 joints. (The body retargeting engineer's
`humdex.retarget.command` will build the same command from IK output; this minimal conversion
should then call it.)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from humdex.errors import ParseError
from humdex.robots import twist2 as tw

FALL_TILT_RAD = 1.0


@dataclass
class ReferenceMotion:
    fps: float
    root_pos: np.ndarray  # (T, 3)
    root_quat: np.ndarray  # (T, 4) wxyz, unit
    dof_pos: np.ndarray  # (T, 29)

    @property
    def duration_s(self) -> float:
        return (len(self.root_pos) - 1) / self.fps


def load_reference_motion(path: str | Path) -> ReferenceMotion:
    """Read a TWIST2 `.npz` motion; ParseError (one line) when it is not one."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            fps = float(data["fps"])
            root_pos = np.asarray(data["root_pos"], dtype=np.float64)
            quat_xyzw = np.asarray(data["root_rot_xyzw"], dtype=np.float64)
            dof_pos = np.asarray(data["dof_pos"], dtype=np.float64)
    except FileNotFoundError as exc:
        raise ParseError(f"reference motion not found: {path}") from exc
    except (KeyError, ValueError, OSError) as exc:
        raise ParseError(f"{path}: not a TWIST2 motion (needs fps, root_pos, root_rot_xyzw, dof_pos): {exc}") from exc
    n = len(root_pos)
    if (root_pos.shape != (n, 3) or quat_xyzw.shape != (n, 4) or dof_pos.shape != (n, tw.NUM_JOINTS)
            or n < 2 or not np.isfinite(fps) or fps <= 0):
        raise ParseError(f"{path}: inconsistent shapes root_pos {root_pos.shape}, root_rot_xyzw "
                         f"{quat_xyzw.shape}, dof_pos {dof_pos.shape}, fps {fps}")
    if not (np.isfinite(root_pos).all() and np.isfinite(quat_xyzw).all() and np.isfinite(dof_pos).all()):
        raise ParseError(f"{path}: motion contains NaN or inf")
    norms = np.linalg.norm(quat_xyzw, axis=1, keepdims=True)
    if np.any(norms < 0.5):
        raise ParseError(f"{path}: root quaternions far from unit length (min |q| {norms.min():.3f})")
    quat = (quat_xyzw / norms)[:, [3, 0, 1, 2]]
    quat *= np.where(quat[:, :1] < 0, -1.0, 1.0)
    return ReferenceMotion(fps, root_pos, quat, dof_pos)


def _quat_conj(q):
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def _quat_mul(a, b):
    w1, x1, y1, z1 = np.moveaxis(a, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(b, -1, 0)
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], axis=-1)


def _rotate_inverse(q, v):
    """Rotate world vectors v (N,3) into the frames q (N,4 wxyz)."""
    vq = np.concatenate([np.zeros((len(v), 1)), v], axis=1)
    return _quat_mul(_quat_mul(_quat_conj(q), vq), q)[:, 1:]


def _slerp(q0, q1, t):
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    small = theta < 1e-6
    s = np.sin(theta)
    w0 = np.where(small, 1.0 - t, np.sin((1.0 - t) * theta) / np.where(small, 1.0, s))
    w1 = np.where(small, t, np.sin(t * theta) / np.where(small, 1.0, s))
    out = w0 * q0 + w1 * q1
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def sample_motion(motion: ReferenceMotion, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(root_pos, root_quat, dof_pos) at `times` seconds (linear / slerp interpolation, clamped)."""
    f = np.clip(np.asarray(times) * motion.fps, 0, len(motion.root_pos) - 1)
    i0 = np.minimum(np.floor(f).astype(int), len(motion.root_pos) - 2)
    t = (f - i0)[:, None]
    lerp = lambda a: a[i0] * (1 - t) + a[i0 + 1] * t  # noqa: E731
    return lerp(motion.root_pos), _slerp(motion.root_quat[i0], motion.root_quat[i0 + 1], t), lerp(motion.dof_pos)


def motion_commands(motion: ReferenceMotion, dt: float = 1.0 / tw.POLICY_HZ,
                    seconds: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """35-D commands at the control rate, plus the reference root z and joints for scoring."""
    duration = motion.duration_s if seconds is None else min(seconds, motion.duration_s)
    times = np.arange(int(duration / dt) + 1) * dt
    pos, quat, dof = sample_motion(motion, times)
    pos_next, quat_next, _ = sample_motion(motion, times + dt)
    vel_local = _rotate_inverse(quat, (pos_next - pos) / dt)
    dq = _quat_mul(_quat_conj(quat), quat_next)  # body-frame rotation over dt
    dq *= np.where(dq[:, :1] < 0, -1.0, 1.0)
    ang_local = 2.0 * dq[:, 1:] / dt  # small-angle: ω ≈ 2·vec(dq)/dt
    at_end = times + dt > motion.duration_s + 1e-9
    vel_local[at_end] = 0.0
    ang_local[at_end] = 0.0
    rpy = np.array([tw.quat_to_roll_pitch_yaw(q) for q in quat])
    commands = np.concatenate([vel_local[:, :2], pos[:, 2:3], rpy[:, :2], ang_local[:, 2:3], dof], axis=1)
    return commands, pos[:, 2], dof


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


def replay(robot, bus, motion_path: str | Path, seconds: float | None = None, fast: bool = True,
           progress: bool = False) -> ReplayReport:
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
    policy_start = len(getattr(robot, "policy_ms", []))

    def before_tick(k: int):
        nonlocal fell_at
        if k > 0:  # score the state produced by the previous tick against its reference
            joint_err.append(float(np.mean(np.abs(robot.joint_positions - ref_dof[k - 1]))))
            z = float(robot.pelvis_position[2])
            z_err.append(abs(z - ref_z[k - 1]))
            roll, pitch, _ = robot.roll_pitch_yaw
            if abs(roll) > FALL_TILT_RAD or abs(pitch) > FALL_TILT_RAD or z < min(0.5, ref_z[k - 1] - 0.25):
                fell_at = k * robot.control_dt
                return False
        if k >= len(commands):
            return False
        bus.publish_command(RobotCommand(time.time(), commands[k]))
        return None

    stats = loop.run(seconds=(len(commands) + 1) * robot.control_dt, fast=fast, before_tick=before_tick,
                     progress=progress)
    policy_ms = np.array(getattr(robot, "policy_ms", [])[policy_start:])
    return ReplayReport(
        motion=Path(motion_path).name, seconds=round(stats.sim_s, 3), fell=fell_at is not None, fell_at_s=fell_at,
        mean_joint_error_rad=float(np.mean(joint_err)) if joint_err else float("nan"),
        mean_root_z_error_m=float(np.mean(z_err)) if z_err else float("nan"),
        real_time_factor=stats.sim_s / stats.wall_s if stats.wall_s > 0 else float("nan"),
        policy_ms_p50=float(np.percentile(policy_ms, 50)) if policy_ms.size else None,
        policy_ms_p99=float(np.percentile(policy_ms, 99)) if policy_ms.size else None,
        mode=robot.mode, hands=robot.has_hands,
    )
