"""The 35-D TWIST2 command from a G1 qpos stream.

command = [vx, vy, root z, roll, pitch, yaw rate, 29 joint targets]: the root's planar velocity in
its heading frame (the command carries no absolute position: the low-level policy tracks local
velocities), its height, roll and pitch (ZYX Euler: R = Rz(yaw) Ry(pitch) Rx(roll)), and the yaw
rate. Rates come from the real timestamps, never an assumed frame rate, and yaw differences are
wrapped to (-pi, pi] so a turn through +-180 degrees gives no spike.

Two forms: `build_commands` for a recorded motion (central differences, optional resampling to
the 50 Hz of the low-level controller) and `CommandStream.update(t, qpos)` for the live loop
(causal backward differences).
"""

from __future__ import annotations

import math

import numpy as np

from humdex.errors import HumdexError

COMMAND_SIZE = 35
POLICY_RATE_HZ = 50.0


class CommandError(HumdexError):
    """A qpos stream that cannot become commands (shape, timestamps)."""


def root_euler(quat_wxyz: np.ndarray) -> np.ndarray:
    """(..., 4) wxyz -> (..., 3) roll, pitch, yaw (ZYX convention), vectorised."""
    q = np.asarray(quat_wxyz, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


def _root_euler_one(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """root_euler of one quaternion in plain floats: the live command stream's per-tick path
    (the vectorised form costs ~20 NumPy calls on one quaternion). Tests keep the two equal."""
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(min(max(2 * (w * y - z * x), -1.0), 1.0))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def wrap_angle(a: np.ndarray | float) -> np.ndarray:
    """Angles wrapped to (-pi, pi]."""
    return -(np.mod(-np.asarray(a, dtype=float) + np.pi, 2 * np.pi) - np.pi)


def _check(qpos: np.ndarray, timestamps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    qpos = np.asarray(qpos, dtype=float)
    timestamps = np.asarray(timestamps, dtype=float)
    if qpos.ndim != 2 or qpos.shape[1] != 36:
        raise CommandError(f"qpos must be (T, 36), got {qpos.shape}")
    if timestamps.shape != (len(qpos),):
        raise CommandError(f"timestamps must be ({len(qpos)},), got {timestamps.shape}")
    if len(qpos) and not np.all(np.diff(timestamps) > 0):
        raise CommandError("timestamps must be strictly increasing")
    if not np.isfinite(qpos).all() or not np.isfinite(timestamps).all():
        raise CommandError("qpos or timestamps contain NaN or infinity")
    return qpos, timestamps


def resample(qpos: np.ndarray, timestamps: np.ndarray, rate_hz: float = POLICY_RATE_HZ):
    """qpos at a fixed rate from the first to the last timestamp: positions and joints linearly,
    the root quaternion by slerp. Returns (timestamps (N,), qpos (N, 36))."""
    from scipy.spatial.transform import Rotation, Slerp

    qpos, timestamps = _check(qpos, timestamps)
    if len(qpos) < 2:
        return timestamps.copy(), qpos.copy()
    times = np.arange(timestamps[0], timestamps[-1] + 1e-9, 1.0 / rate_hz)
    out = np.empty((len(times), 36))
    for col in [0, 1, 2, *range(7, 36)]:
        out[:, col] = np.interp(times, timestamps, qpos[:, col])
    rots = Rotation.from_quat(qpos[:, [4, 5, 6, 3]])
    xyzw = Slerp(timestamps, rots)(times).as_quat()
    out[:, 3:7] = xyzw[:, [3, 0, 1, 2]]
    return times, out


def build_commands(qpos: np.ndarray, timestamps: np.ndarray, resample_hz: float | None = None):
    """35-D commands of a recorded qpos stream (central differences on the real timestamps).

    Returns (timestamps, commands (N, 35)); N = T unless `resample_hz` resamples the stream first.
    """
    qpos, timestamps = _check(qpos, timestamps)
    if resample_hz is not None:
        timestamps, qpos = resample(qpos, timestamps, resample_hz)
    n = len(qpos)
    cmd = np.zeros((n, COMMAND_SIZE))
    if n == 0:
        return timestamps, cmd
    euler = root_euler(qpos[:, 3:7])
    yaw = np.unwrap(euler[:, 2])
    if n >= 2:
        vel = np.gradient(qpos[:, :2], timestamps, axis=0)
        yaw_rate = np.gradient(yaw, timestamps)
    else:
        vel, yaw_rate = np.zeros((1, 2)), np.zeros(1)
    c, s = np.cos(euler[:, 2]), np.sin(euler[:, 2])
    cmd[:, 0] = c * vel[:, 0] + s * vel[:, 1]
    cmd[:, 1] = -s * vel[:, 0] + c * vel[:, 1]
    cmd[:, 2] = qpos[:, 2]
    cmd[:, 3] = euler[:, 0]
    cmd[:, 4] = euler[:, 1]
    cmd[:, 5] = yaw_rate
    cmd[:, 6:] = qpos[:, 7:]
    return timestamps, cmd


class CommandStream:
    """Live form for the teleop loop: `update(t, qpos)` -> the 35-D command of that instant.

    Rates are backward differences over the real time since the previous sample, so a late or
    early tick gives the right velocity. The first sample (and any with a non-increasing
    timestamp) has zero rates. Non-finite input raises instead of sending NaN.
    """

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self._t: float | None = None
        self._xy = np.zeros(2)
        self._yaw = 0.0
        self._rates = np.zeros(3)

    def update(self, t: float, qpos: np.ndarray) -> np.ndarray:
        qpos = np.asarray(qpos, dtype=float)
        if qpos.shape != (36,) or not np.isfinite(qpos).all() or not np.isfinite(t):
            raise CommandError("qpos must be 36 finite values and t finite")
        roll, pitch, yaw = _root_euler_one(*qpos[3:7].tolist())
        if self._t is not None and t > self._t:
            dt = t - self._t
            vx, vy = ((qpos[:2] - self._xy) / dt).tolist()
            c, s = math.cos(yaw), math.sin(yaw)
            turn = -(((-(yaw - self._yaw) + math.pi) % (2 * math.pi)) - math.pi)  # wrap_angle
            self._rates = np.array([c * vx + s * vy, -s * vx + c * vy, turn / dt])
        elif self._t is None:
            self._rates = np.zeros(3)
        if self._t is None or t > self._t:
            self._t, self._xy, self._yaw = float(t), qpos[:2].copy(), float(yaw)
        cmd = np.empty(COMMAND_SIZE)
        cmd[0:2] = self._rates[:2]
        cmd[2] = qpos[2]
        cmd[3] = roll
        cmd[4] = pitch
        cmd[5] = self._rates[2]
        cmd[6:] = qpos[7:]
        return cmd


class CommandBuilder(CommandStream):
    """Both forms behind one name: `build(qpos, timestamps)` for a recording and, inherited from
    CommandStream, `update(t, qpos)` for the live loop."""

    @staticmethod
    def build(qpos: np.ndarray, timestamps: np.ndarray, resample_hz: float | None = None):
        return build_commands(qpos, timestamps, resample_hz)


def integrate_commands(commands: np.ndarray, timestamps: np.ndarray, xy0=(0.0, 0.0), yaw0: float = 0.0,
                       scheme: str = "trapezoid") -> tuple[np.ndarray, np.ndarray]:
    """Root path (T, 2) and yaw (T,) obtained by integrating commands: the inverse of building
    them (used to check the builder, and to preview what the policy will be asked to do).

    "trapezoid" matches build_commands' central differences; "backward" is exact for
    CommandStream (v_k = (p_k - p_{k-1}) / dt in the heading frame of sample k).
    """
    commands = np.asarray(commands, dtype=float)
    timestamps = np.asarray(timestamps, dtype=float)
    n = len(commands)
    yaw = np.empty(n)
    xy = np.empty((n, 2))
    yaw[0], xy[0] = yaw0, xy0
    dt = np.diff(timestamps)
    if scheme == "trapezoid":
        yaw[1:] = yaw0 + np.cumsum(0.5 * (commands[1:, 5] + commands[:-1, 5]) * dt)
    else:
        yaw[1:] = yaw0 + np.cumsum(commands[1:, 5] * dt)
    c, s = np.cos(yaw), np.sin(yaw)
    world = np.stack([c * commands[:, 0] - s * commands[:, 1], s * commands[:, 0] + c * commands[:, 1]], axis=1)
    if scheme == "trapezoid":
        xy[1:] = np.asarray(xy0) + np.cumsum(0.5 * (world[1:] + world[:-1]) * dt[:, None], axis=0)
    else:
        xy[1:] = np.asarray(xy0) + np.cumsum(world[1:] * dt[:, None], axis=0)
    return xy, wrap_angle(yaw)
