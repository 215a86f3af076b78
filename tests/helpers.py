"""Helpers shared by several test files and bench/policy.py (imported as `helpers`; not a test
file itself): a G1 pose as a synthetic human, and a small learnable ACT task."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from humdex.frames import JOINT_INDEX, HumanFrame
from humdex.geometry import matrix_to_quat, quat_to_matrix
from humdex.layout import SIDES, BodyState, PolicyAction, PolicyState
from humdex.policy.act.data import Episode
from humdex.record.lerobot import DatasetError
from humdex.retarget.body_config import BodyRetargetConfig, load_body_config


def human_frame_from_robot(
    qpos: np.ndarray,
    config: BodyRetargetConfig | None = None,
    conventions: dict[str, np.ndarray] | None = None,
    timestamp: float = 0.0,
) -> HumanFrame:
    """A synthetic "human" from a G1 pose: keypoints at the robot's keypoints, each mapped joint's
    orientation = the robot link's, times an optional per-joint convention rotation (a skeleton's
    own bone axes). Used to check that the IK recovers a known robot pose."""
    import mujoco

    from humdex.assets import load_g1
    from humdex.frames import CANONICAL_JOINTS

    config = config or load_body_config()
    model = load_g1()
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    n = len(CANONICAL_JOINTS)
    positions = np.full((n, 3), np.nan)
    quats = np.full((n, 4), np.nan)
    present = np.zeros(n, dtype=bool)
    pelvis = model.body("pelvis").id
    for name, body in config.keypoints.items():
        positions[JOINT_INDEX[name]] = data.xpos[model.body(body).id]
        present[JOINT_INDEX[name]] = True
    quats[JOINT_INDEX["pelvis"]] = data.xquat[pelvis]
    for body, joint in config.orientation_links.items():
        quats[JOINT_INDEX[joint]] = data.xquat[model.body(body).id]
        if joint not in config.keypoints:
            positions[JOINT_INDEX[joint]] = data.xpos[model.body(body).id]
            present[JOINT_INDEX[joint]] = True
    for joint, rot in (conventions or {}).items():
        j = JOINT_INDEX[joint]
        quats[j] = matrix_to_quat(quat_to_matrix(quats[j]) @ rot)
    return HumanFrame(timestamp, positions, quats, present)


def synthetic_episodes(
    n_episodes: int,
    length: int,
    state_dim: int = PolicyState.DIM,
    action_dim: int = PolicyAction.DIM,
    image_size: tuple[int, int] | None = (32, 32),
    embodiment: str = "robot",
    seed: int = 0,
) -> list[Episode]:
    """A small learnable task for tests and benchmarks when no recorded dataset is at hand.

    Each episode moves a 4-D latent from rest towards a random goal plus a periodic motion; the
    actions are a fixed linear image of it (75-D), the state the previous action's first
    `state_dim` entries (as a robot tracking its command would report), and the frame shows a
    square whose position is the goal, so the chunk is predictable from image + state but not
    from either constant.
    """
    rng = np.random.default_rng(seed)
    mix = np.random.default_rng(1234).normal(size=(4, action_dim)) / 2.0
    t = np.arange(length + 1, dtype=np.float64)
    episodes = []
    for e in range(n_episodes):
        goal = rng.uniform(-1, 1, size=2)
        phase = rng.uniform(0, 2 * np.pi)
        latent = np.stack(
            [
                goal[0] * (1 - np.exp(-t / 15)),
                goal[1] * (1 - np.exp(-t / 15)),
                0.5 * np.sin(2 * np.pi * t / 40 + phase),
                0.5 * np.cos(2 * np.pi * t / 40 + phase),
            ],
            axis=1,
        )
        actions = (latent @ mix).astype(np.float32)
        states = np.concatenate([actions[:1], actions[:-1]])[:, :state_dim]
        states = np.pad(states, ((0, 0), (0, max(0, state_dim - states.shape[1]))))
        frames = None
        if image_size is not None:
            h, w = image_size
            frames = np.full((length, h, w, 3), 40, dtype=np.uint8)
            cy = int((goal[1] + 1) / 2 * (h - h // 4))
            cx = int((goal[0] + 1) / 2 * (w - w // 4))
            frames[:, cy : cy + h // 4, cx : cx + w // 4] = (230, 200, 60)
        episodes.append(
            Episode(
                states=states[:length].astype(np.float32),
                actions=actions[1:].astype(np.float32),
                frames=frames,
                embodiment=embodiment,
                index=e,
                source="synthetic",
            )
        )
    return episodes


def write_recording(
    episodes: list[Episode],
    root: str | Path,
    fps: int = 30,
    task: str = "synthetic task",
    human: bool = False,
) -> Path:
    """Write Episodes as a recording folder in the project's episode format (the recorder's
    field names), so the real exporter turns them into a LeRobot dataset: the benchmark and the
    tests go through the same path as recorded data. State (71) is laid back into the 34-D
    body state (zero angular velocity) and the hands; human recordings carry no state."""
    from io import BytesIO

    from PIL import Image

    from humdex.record.episode import FORMAT_VERSION, EpisodeWriter, episode_name

    root = Path(root)
    for e, ep in enumerate(episodes):
        dims = (ep.states.shape[1], ep.actions.shape[1])
        if dims != (PolicyState.DIM, PolicyAction.DIM) or ep.frames is None:
            raise DatasetError("write_recording needs 71-D states, 75-D actions and frames")
        h, w = ep.frames.shape[1:3]
        info = {
            "version": FORMAT_VERSION,
            "fps": fps,
            "task": task,
            "image": {"width": int(w), "height": int(h), "fps": fps},
            "mode": "human" if human else "robot",
        }
        writer = EpisodeWriter(root / episode_name(e), info)
        t0 = 1_700_000_000_000 + e * 10_000_000
        for i in range(len(ep)):
            t = t0 + int(i * 1000 / fps)
            s, a = ep.states[i], ep.actions[i]
            frame = {
                "t_img": t,
                "t_record_ms": t,
                "t_action": t,
                "action_body": a[PolicyAction.BODY].tolist(),
            }
            for side in SIDES:
                frame[f"action_wuji_qpos_target_{side}"] = a[PolicyAction.HANDS[side]].tolist()
                frame[f"t_action_wuji_hand_{side}"] = t
            if not human:
                body = np.zeros(BodyState.DIM)
                body[BodyState.POLICY] = s[PolicyState.BODY]
                frame.update({"state_body": body.tolist(), "t_state": t})
                for side in SIDES:
                    frame[f"state_wuji_hand_{side}"] = s[PolicyState.HANDS[side]].tolist()
                    frame[f"t_state_wuji_hand_{side}"] = t
            buf = BytesIO()
            Image.fromarray(ep.frames[i]).save(buf, format="JPEG", quality=95)
            writer.add_frame(frame, buf.getvalue())
        writer.close()
    return root
