"""SimRobot: the G1 with two Wuji hands in MuJoCo, behaving like the real robot under TWIST2.

Two modes, chosen by whether the TWIST2 policy file is in the asset cache:
- `policy`: the 35-D command goes to TWIST2's low-level policy at 50 Hz, whose joint targets a PD
  law turns into torques at 1 kHz: balance, walking and falls are physical;
- `kinematic`: without the policy, joints and root are set from the command (root height,
  roll, pitch directly; x, y and yaw integrated from the commanded velocities), so teleoperation,
  recording and viewing still work, only nothing can fall.
In both modes the hands are physical: their joints follow the 20-D targets through MuJoCo position
servos (a PD) within the real hand's limits, and report measured positions.

The body PD of policy mode is TWIST2's explicit law, τ = clip(kp·(target − q) − kd·q̇, ±kp), at
every 1 ms step. By default (`pd="native"`) MuJoCo evaluates it: each body actuator is an affine
actuator, force kp·ctrl − kp·q − kd·q̇ clamped to ±kp, and one `mj_step(nstep=20)` runs a whole
policy tick in C. The model uses MuJoCo's explicit Euler integrator (TWIST2's own sim2sim model
does too; see humdex.robots.g1_model), under which this is the same law as the NumPy reference
(`pd="python"`: torques computed before each step, as TWIST2's sim script does): the two give
the same trajectory to 1e-9 rad (tests/test_twist2.py). The native path saves the 20 Python
round trips per tick (~10 µs each: gathering q, q̇, six ufuncs, writing ctrl, the binding call),
about 10% of a tick. (Under an implicit integrator the paths would differ: implicitfast treats
the native kd·q̇ implicitly, which moved joints by up to 0.015 rad.)
"""

from __future__ import annotations

import time
from collections import Counter, deque

import numpy as np

from humdex.errors import AssetError, HumdexError
from humdex.frames import RobotCommand, RobotState
from humdex.robots import twist2 as tw
from humdex.robots.base import Robot
from humdex.robots.limits import body_command_problem, hand_target_problem

HAND_DOF = 20
SIDES = ("left", "right")
#: Hand modes of the contract: follow the target, hold the last one, return to the default pose.
HAND_MODES = ("follow", "hold", "default")
#: Where the body PD of policy mode is evaluated (see the module docstring).
PD_IMPLEMENTATIONS = ("native", "python")

#: Policy call times kept for statistics: the last hour at the 50 Hz control rate.
POLICY_TIMES_KEPT = 180_000


class SimRobot(Robot):
    """The simulated robot. `mode`: "policy", "kinematic" or "auto" (policy when the file is present);
    `pd`: "native" (MuJoCo evaluates TWIST2's PD law, the default) or "python" (the same law in NumPy);
    `model`: a compiled MjModel of the robot in a larger scene (its hands must match `hands`)."""

    control_dt = 1.0 / tw.POLICY_HZ

    def __init__(
        self,
        mode: str = "auto",
        hands: bool | str = "auto",
        camera: bool = True,
        policy_path: str | None = None,
        wrist_gains: str = "auto",
        pd: str = "native",
        model=None,
    ):
        import mujoco

        from humdex.robots.g1_model import load_g1_sim_model, wuji_available

        if mode not in ("auto", "policy", "kinematic"):
            raise HumdexError(f"unknown sim mode {mode!r}: use policy, kinematic or auto")
        if pd not in PD_IMPLEMENTATIONS:
            raise HumdexError(f"unknown PD implementation {pd!r}: use native or python")
        if mode == "auto":
            from humdex.assets.twist2 import twist2_policy_available

            mode = (
                "policy" if (policy_path is not None or twist2_policy_available()) else "kinematic"
            )
        self.mode = mode
        self.controller = (
            tw.Twist2Controller(tw.Twist2Policy(policy_path)) if mode == "policy" else None
        )
        if hands == "auto":
            hands = wuji_available()
        self.has_hands = bool(hands)
        # With hands mounted the wrists use the real robot's gains (see twist2.pd_gains).
        self.wrist_gains = (
            ("real" if self.has_hands else "sim") if wrist_gains == "auto" else wrist_gains
        )
        self.gains = tw.pd_gains(self.wrist_gains)
        # `model`: a compiled scene holding this robot and more (humdex.tasks adds task objects)
        self.model = (
            model if model is not None else load_g1_sim_model(hands=self.has_hands, camera=camera)
        )
        self.data = mujoco.MjData(self.model)
        self._mj = mujoco
        self.substeps = round(self.control_dt / self.model.opt.timestep)
        self._index_model()
        # Kinematic mode keeps plain torque motors at zero: a native PD there would pull joints to 0.
        self.pd = pd if mode == "policy" else "python"
        if self.pd == "native":
            self._make_body_pd_native()
        # The latest policy call times (ms), bounded: a sim left running for days must not grow.
        self.policy_ms: deque[float] = deque(maxlen=POLICY_TIMES_KEPT)
        self.policy_calls = 0
        #: Commands refused because they were not finite or outside humdex.robots.limits.
        self.rejected: Counter[str] = Counter()
        self.reset()

    # ---- model layout -------------------------------------------------------------------
    def _index_model(self) -> None:
        from humdex.assets.g1 import G1_JOINT_NAMES

        m = self.model
        self._qadr = np.array([m.joint(n).qposadr[0] for n in G1_JOINT_NAMES])
        self._vadr = np.array([m.joint(n).dofadr[0] for n in G1_JOINT_NAMES])
        self._body_act = np.array([m.actuator(n).id for n in G1_JOINT_NAMES])
        lo, hi = m.jnt_range[[m.joint(n).id for n in G1_JOINT_NAMES]].T
        self.joint_lower, self.joint_upper = lo.copy(), hi.copy()
        self.hand_qadr: dict[str, np.ndarray] = {}
        self.hand_act: dict[str, np.ndarray] = {}
        self.hand_lower: dict[str, np.ndarray] = {}
        self.hand_upper: dict[str, np.ndarray] = {}
        if self.has_hands:
            from humdex.robots.g1_model import hand_joint_names

            for side in SIDES:
                names = hand_joint_names(side)
                ids = [m.joint(n).id for n in names]
                self.hand_qadr[side] = m.jnt_qposadr[ids].copy()
                # the hand model's own position servos (humdex.assets.wuji) are the finger PD
                self.hand_act[side] = np.array([m.actuator(f"{n}_actuator").id for n in names])
                self.hand_lower[side], self.hand_upper[side] = m.jnt_range[ids].T.copy()
        self.pelvis_id = m.body("pelvis").id
        # Preallocated buffers: the 1 kHz PD loop gathers q / dq without allocating.
        n = len(self._qadr)
        self._q_buf, self._dq_buf, self._tau_buf, self._tmp_buf = (np.zeros(n) for _ in range(4))
        self._act_slice = slice(int(self._body_act[0]), int(self._body_act[0]) + n)
        if not np.array_equal(
            self._body_act, np.arange(self._act_slice.start, self._act_slice.stop)
        ):
            raise AssetError("unexpected G1 actuator order in the sim model")

    def _make_body_pd_native(self) -> None:
        """Turn the body's torque motors into TWIST2's PD: force = kp·ctrl − kp·q − kd·q̇, |force| ≤ limit."""
        mj, m = self._mj, self.model
        act = self._act_slice
        if not (
            np.all(m.actuator_trntype[act] == mj.mjtTrn.mjTRN_JOINT)
            and np.all(m.actuator_gear[act, 0] == 1.0)
        ):
            raise AssetError(
                "the G1 body actuators must drive their joints directly (gear 1) for the native PD"
            )
        kp, kd, limit = self.gains
        m.actuator_gaintype[act] = mj.mjtGain.mjGAIN_FIXED
        m.actuator_gainprm[act] = 0.0
        m.actuator_gainprm[act, 0] = kp
        m.actuator_biastype[act] = mj.mjtBias.mjBIAS_AFFINE
        m.actuator_biasprm[act] = 0.0
        m.actuator_biasprm[act, 1] = -kp
        m.actuator_biasprm[act, 2] = -kd
        m.actuator_forcelimited[act] = True
        m.actuator_forcerange[act, 0] = -limit
        m.actuator_forcerange[act, 1] = limit

    # ---- Robot interface ------------------------------------------------------------------
    def reset(self) -> None:
        """Standing pose of TWIST2's sim reset; hands open; the idle command."""
        mj = self._mj
        mj.mj_resetData(self.model, self.data)
        self.data.qpos[:3] = (0.0, 0.0, tw.PELVIS_INITIAL_Z)
        self.data.qpos[3:7] = (1.0, 0.0, 0.0, 0.0)
        self.data.qpos[self._qadr] = tw.Q_INITIAL
        self.body_command = tw.IDLE_COMMAND.copy()
        self.hand_targets = {s: self.hand_default(s) for s in self.hand_qadr}
        self.hand_mode = {s: "follow" for s in self.hand_qadr}
        for side, adr in self.hand_qadr.items():
            self.data.qpos[adr] = self.hand_targets[side]
        self._yaw = 0.0
        self._targets = tw.Q_DEFAULT.copy()
        if self.controller is not None:
            self.controller.reset()
        self._apply_hand_targets()
        mj.mj_forward(self.model, self.data)

    def hand_default(self, side: str) -> np.ndarray:
        """The hand's default (open) pose: zero joints, clipped into its limits."""
        return np.clip(np.zeros(HAND_DOF), self.hand_lower[side], self.hand_upper[side])

    def apply(self, command: RobotCommand) -> None:
        body = np.asarray(command.body, dtype=np.float64)
        problem = body_command_problem(body)
        if problem is not None:
            self.rejected["body"] += 1
            raise HumdexError(f"body command refused: {problem}")
        body = body.copy()
        body[6:] = np.clip(body[6:], self.joint_lower, self.joint_upper)
        self.body_command = body
        for side, mode in command.hand_mode.items():
            if side in self.hand_mode and mode in HAND_MODES:
                self.hand_mode[side] = mode
        for side in self.hand_qadr:
            mode = self.hand_mode[side]
            target = command.hands.get(side)
            if mode == "default":
                self.hand_targets[side] = self.hand_default(side)
            elif mode == "follow" and target is not None:
                target = np.asarray(target, dtype=np.float64)
                if hand_target_problem(side, target) is None:
                    self.hand_targets[side] = np.clip(
                        target, self.hand_lower[side], self.hand_upper[side]
                    )
                else:
                    self.rejected[f"hand_{side}"] += 1  # never applied: the hand holds
            # "hold": keep the last target
        self._apply_hand_targets()

    def _apply_hand_targets(self) -> None:
        for side, act in self.hand_act.items():
            self.data.ctrl[act] = self.hand_targets[side]

    def step(self) -> None:
        if self.mode == "policy":
            self._step_policy()
        else:
            self._step_kinematic()

    def _step_policy(self) -> None:
        mj, m, d = self._mj, self.model, self.data
        t0 = time.perf_counter()
        rpy = tw.quat_to_roll_pitch_yaw(d.qpos[3:7])
        self._targets = self.controller.act(
            self.body_command, d.qvel[3:6], rpy, d.qpos[self._qadr], d.qvel[self._vadr]
        )
        self.policy_ms.append((time.perf_counter() - t0) * 1e3)
        self.policy_calls += 1
        if self.pd == "native":
            d.ctrl[self._act_slice] = self._targets  # MuJoCo re-evaluates the PD at every 1 ms step
            mj.mj_step(m, d, nstep=self.substeps)
            return
        kp, kd, limit = self.gains
        qpos, qvel, ctrl, step = d.qpos, d.qvel, d.ctrl, mj.mj_step
        qadr, vadr, act = self._qadr, self._vadr, self._act_slice
        q, dq, tau, tmp = self._q_buf, self._dq_buf, self._tau_buf, self._tmp_buf
        neg_limit = -limit
        bias = kp * self._targets  # τ = kp·(target − q) − kd·dq = bias − kp·q − kd·dq
        for _ in range(self.substeps):  # ufuncs into preallocated buffers: no allocation per step
            qpos.take(qadr, out=q)
            qvel.take(vadr, out=dq)
            np.multiply(kp, q, out=tmp)
            np.subtract(bias, tmp, out=tau)
            np.multiply(kd, dq, out=tmp)
            np.subtract(tau, tmp, out=tau)
            np.minimum(tau, limit, out=tau)
            np.maximum(tau, neg_limit, out=tau)
            ctrl[act] = tau
            step(m, d)

    def _step_kinematic(self) -> None:
        """Pose the body from the command (root xy/yaw integrated); physics only moves the hands."""
        mj, m, d = self._mj, self.model, self.data
        cmd = self.body_command
        dt = self.control_dt
        c, s = np.cos(self._yaw), np.sin(self._yaw)
        root_xy = d.qpos[:2] + dt * np.array([c * cmd[0] - s * cmd[1], s * cmd[0] + c * cmd[1]])
        self._yaw += dt * cmd[5]
        quat = np.zeros(4)
        mj.mju_euler2Quat(quat, np.array([cmd[3], cmd[4], self._yaw]), "XYZ")
        pose = np.concatenate([root_xy, [cmd[2]], quat])
        self._targets = cmd[6:]
        ang_vel = np.array([0.0, 0.0, cmd[5]])
        for _ in range(self.substeps):
            d.qpos[:7] = pose
            d.qpos[self._qadr] = self._targets
            d.qvel[:6] = 0.0
            d.qvel[self._vadr] = 0.0
            d.ctrl[self._body_act] = 0.0
            mj.mj_step(m, d)
        d.qpos[:7] = pose
        d.qpos[self._qadr] = self._targets
        d.qvel[:6] = (0.0, 0.0, 0.0, *ang_vel)
        mj.mj_forward(m, d)

    def state(self) -> RobotState:
        d = self.data
        rpy = tw.quat_to_roll_pitch_yaw(d.qpos[3:7])
        body = np.concatenate([d.qvel[3:6], rpy[:2], d.qpos[self._qadr]])
        hands = {side: d.qpos[adr].copy() for side, adr in self.hand_qadr.items()}
        return RobotState(timestamp=float(d.time), body=body, hands=hands)

    # ---- inspection -----------------------------------------------------------------------
    @property
    def sim_time(self) -> float:
        return float(self.data.time)

    @property
    def pelvis_position(self) -> np.ndarray:
        return self.data.xpos[self.pelvis_id].copy()

    @property
    def roll_pitch_yaw(self) -> np.ndarray:
        return tw.quat_to_roll_pitch_yaw(self.data.qpos[3:7])

    @property
    def joint_positions(self) -> np.ndarray:
        return self.data.qpos[self._qadr].copy()

    def describe_mode(self) -> str:
        """One line for the user: which mode runs and how to get the other."""
        if self.mode == "policy":
            return (
                "sim mode: policy (TWIST2 low-level controller, physics at 1 kHz); "
                "use --no-policy for the kinematic stand-in"
            )
        return (
            "sim mode: kinematic (joints and root set from the command, nothing can fall); "
            "run `humdex assets fetch twist2` for the physical TWIST2 policy mode"
        )
