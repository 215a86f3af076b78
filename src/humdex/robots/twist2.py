"""TWIST2's low-level whole-body tracking controller: observation, policy (ONNX, CPU) and PD law.

Every number here is a measured fact of the released policy: the observation is
1432-D = [35-D command + 92-D proprio] + 10 previous such 127-D frames (oldest first, zeros at
start) + the 35-D command again; the action is 29 joint offsets, clipped to ±10 and scaled by 0.5
around Q_DEFAULT; the policy runs at 50 Hz and PD torques at 1 kHz. The same controller serves
the simulator and (through TWIST2's own server) the real robot, so nothing here knows MuJoCo.
"""

from __future__ import annotations

from collections import deque
from pathlib import Path

import numpy as np

from humdex.errors import AssetError
from humdex.geometry import roll_pitch_yaw_scalar

NUM_JOINTS = 29
COMMAND_DIM = 35
PROPRIO_DIM = 3 + 2 + 3 * NUM_JOINTS  # 92
FRAME_DIM = COMMAND_DIM + PROPRIO_DIM  # 127
HISTORY_LEN = 10
OBS_DIM = FRAME_DIM * (HISTORY_LEN + 1) + COMMAND_DIM  # 1432

POLICY_HZ = 50.0
PD_HZ = 1000.0
ACTION_SCALE = 0.5
ACTION_CLIP = 10.0
ANG_VEL_SCALE = 0.25
DOF_VEL_SCALE = 0.05
#: Ankle velocities (pitch, roll of each leg) are zeroed in the observation, as in training.
ANKLE_INDICES = (4, 5, 10, 11)

_LEG = [-0.2, 0.0, 0.0, 0.4, -0.2, 0.0]
Q_DEFAULT = np.array(
    _LEG
    + _LEG
    + [0.0, 0.0, 0.0]
    + [0.0, 0.4, 0.0, 1.2, 0.0, 0.0, 0.0]
    + [0.0, -0.4, 0.0, 1.2, 0.0, 0.0, 0.0]
)
#: Initial joint pose: Q_DEFAULT with shoulder roll ±0.2 (TWIST2's sim reset), pelvis at 0.793 m.
Q_INITIAL = Q_DEFAULT.copy()
Q_INITIAL[16], Q_INITIAL[23] = 0.2, -0.2
PELVIS_INITIAL_Z = 0.793
#: The safe command: stand at 0.8 m, level, no motion, default joints.
IDLE_COMMAND = np.concatenate([[0.0, 0.0, 0.8, 0.0, 0.0, 0.0], Q_DEFAULT])

_ARM_KP = [40.0, 40.0, 40.0, 40.0, 4.0, 4.0, 4.0]
_ARM_KD = [5.0, 5.0, 5.0, 5.0, 0.2, 0.2, 0.2]
#: PD gains of TWIST2's sim server (the real robot's config uses wrists 20/1; training 40/5).
KP = np.array([100.0, 100.0, 100.0, 150.0, 40.0, 40.0] * 2 + [150.0] * 3 + _ARM_KP * 2)
KD = np.array([2.0, 2.0, 2.0, 4.0, 2.0, 2.0] * 2 + [4.0] * 3 + _ARM_KD * 2)
TORQUE_LIMIT = KP.copy()
WRIST_INDICES = (19, 20, 21, 26, 27, 28)
#: Wrist gains of the real robot's TWIST2 config, the one that carries hands (kp 20, kd 1):
#: TWIST2's sim gains (4 / 0.2) are for the bare arm and let a 0.5 kg Wuji hand sag.
REAL_WRIST_KP, REAL_WRIST_KD = 20.0, 1.0


def pd_gains(wrists: str = "sim") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(kp, kd, torque limit) per joint; `wrists` "sim" (TWIST2's sim server) or "real" (its robot config)."""
    kp, kd = KP.copy(), KD.copy()
    if wrists == "real":
        kp[list(WRIST_INDICES)] = REAL_WRIST_KP
        kd[list(WRIST_INDICES)] = REAL_WRIST_KD
    elif wrists != "sim":
        raise ValueError(f"wrists must be 'sim' or 'real', got {wrists!r}")
    return kp, kd, kp.copy()


def quat_to_roll_pitch_yaw(quat_wxyz: np.ndarray) -> np.ndarray:
    """(roll, pitch, yaw) of a wxyz quaternion, ZYX convention (as TWIST2's quatToEuler)."""
    return np.array(roll_pitch_yaw_scalar(*quat_wxyz.tolist()))


def proprio_observation(
    ang_vel: np.ndarray,
    roll_pitch: np.ndarray,
    q: np.ndarray,
    dq: np.ndarray,
    last_action: np.ndarray,
) -> np.ndarray:
    """The 92-D proprio part: ang vel × 0.25, roll, pitch, q − q_default, dq × 0.05 (ankles 0), last action."""
    dq_obs = np.array(dq, dtype=np.float64) * DOF_VEL_SCALE
    dq_obs[list(ANKLE_INDICES)] = 0.0
    return np.concatenate(
        [
            np.asarray(ang_vel) * ANG_VEL_SCALE,
            roll_pitch[:2],
            np.asarray(q) - Q_DEFAULT,
            dq_obs,
            last_action,
        ]
    )


def pd_torque(
    q_target: np.ndarray,
    q: np.ndarray,
    dq: np.ndarray,
    gains: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """TWIST2's PD law with its torque limits (|τ| ≤ kp, N·m); `gains` from `pd_gains` (default sim)."""
    kp, kd, limit = gains if gains is not None else (KP, KD, TORQUE_LIMIT)
    tau = kp * (q_target - q) - kd * dq
    return np.clip(tau, -limit, limit)


class Twist2Policy:
    """The ONNX network on CPU: (1432,) float observation → (29,) raw action."""

    def __init__(self, path: str | Path | None = None, threads: int = 1):
        import onnxruntime as ort

        if path is None:
            from humdex.assets.twist2 import twist2_policy_path

            path = twist2_policy_path()
        options = ort.SessionOptions()
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
        try:
            self.session = ort.InferenceSession(
                str(path), options, providers=["CPUExecutionProvider"]
            )
        except Exception as exc:  # onnxruntime raises its own untyped errors for bad files
            raise AssetError(f"cannot load the TWIST2 policy {path}: {exc}") from exc
        inputs = self.session.get_inputs()
        self.input_name = inputs[0].name
        width = inputs[0].shape[-1]
        if isinstance(width, int) and width != OBS_DIM:
            raise AssetError(f"{path}: policy expects {width} inputs, TWIST2 uses {OBS_DIM}")

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float32).reshape(1, OBS_DIM)
        return np.asarray(
            self.session.run(None, {self.input_name: x})[0], dtype=np.float64
        ).reshape(NUM_JOINTS)


class Twist2Controller:
    """Holds the policy's memory (10-frame history, last action) and turns state + command into targets.

    Its output is bounded by construction: a non-finite action is refused (counted in
    `rejected_outputs`, the default pose commanded instead) and a finite one is clipped to
    ±ACTION_CLIP, so every target lies within Q_DEFAULT ± ACTION_CLIP·ACTION_SCALE."""

    def __init__(self, policy: Twist2Policy | None = None):
        self.policy = policy if policy is not None else Twist2Policy()
        self.rejected_outputs = 0
        self.reset()

    def reset(self) -> None:
        self.history: deque[np.ndarray] = deque(
            [np.zeros(FRAME_DIM) for _ in range(HISTORY_LEN)], maxlen=HISTORY_LEN
        )
        self.last_action = np.zeros(NUM_JOINTS)

    def observation(
        self,
        command: np.ndarray,
        ang_vel: np.ndarray,
        roll_pitch: np.ndarray,
        q: np.ndarray,
        dq: np.ndarray,
    ) -> np.ndarray:
        """The 1432-D observation for this tick; pushes the current frame into the history."""
        command = np.asarray(command, dtype=np.float64)
        frame = np.concatenate(
            [command, proprio_observation(ang_vel, roll_pitch, q, dq, self.last_action)]
        )
        obs = np.concatenate([frame, np.concatenate(self.history), command])
        self.history.append(frame)
        return obs

    def act(
        self,
        command: np.ndarray,
        ang_vel: np.ndarray,
        roll_pitch: np.ndarray,
        q: np.ndarray,
        dq: np.ndarray,
    ) -> np.ndarray:
        """One 50 Hz policy tick: the 29 PD position targets. The unclipped action is remembered."""
        raw = self.policy(self.observation(command, ang_vel, roll_pitch, q, dq))
        if not np.all(np.isfinite(raw)):
            self.rejected_outputs += 1
            raw = np.zeros(
                NUM_JOINTS
            )  # never turn a NaN into a torque: fall back to the default pose
        self.last_action = raw
        return Q_DEFAULT + np.clip(raw, -ACTION_CLIP, ACTION_CLIP) * ACTION_SCALE
