"""Files for the bad-input table (tests/test_bad_input.py): the material every case starts from
(a recording and its export, a BVH, a motion, keypoints, a hand dataset, a checkpoint folder) and
the small functions that break one thing in a copy of it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from test_bvh import bvh_text, human_joints
from test_episode import make_recording

SIZE = (64, 48)


def build_material(root: Path) -> Path:
    """Write the material into `root` (see the module docstring)."""
    from humdex.policy.act.configuration_act import act_config
    from humdex.record.lerobot import export_lerobot

    make_recording(root / "rec", episodes=1, frames=3, size=SIZE)
    export_lerobot(root / "rec", root / "ds", progress=False, log=lambda m: None)
    (root / "walk.bvh").write_text(walk_bvh())
    write_motion(root / "motion.npz")
    rng = np.random.default_rng(0)
    tips = rng.normal(size=(8, 5, 3))
    tips *= 0.15 / np.linalg.norm(tips, axis=-1, keepdims=True)
    np.save(root / "tips.npy", tips)
    np.savez(
        root / "hand.npz",
        fingertips=np.repeat(tips, 4, axis=0),
        qpos=np.zeros((32, 20)),
        side=np.array("right"),
    )
    ckpt = root / "ckpt"
    ckpt.mkdir()
    (ckpt / "model.safetensors").write_bytes(b"\x00garbage, not safetensors" * 10)
    (ckpt / "config.json").write_text(
        json.dumps({"act": act_config("tiny").model_dump(mode="json"), "meta": {}})
    )
    ones, zeros = [1.0] * 71, [0.0] * 71
    stats = {
        "state_mean": zeros,
        "state_std": ones,
        "action_mean": [0.0] * 75,
        "action_std": [1.0] * 75,
        "source": "test",
        "frames": 3,
    }
    (ckpt / "stats.json").write_text(
        json.dumps({"deploy_embodiment": "robot", "embodiments": {"robot": stats}})
    )
    return root


def walk_bvh(frame_time="0.033333", frames=5, value=None, depth=0, column=3, height=None) -> str:
    """The generated T-pose human of test_bvh; `value` replaces channel `column` (3: the first
    rotation) of frame 2, `height` the root's Y position from frame 2 on; `depth` > 0 chains that
    many extra JOINT levels under the head."""
    joints, ends = human_joints()
    motion = np.zeros((frames, sum(len(j[3]) for j in joints)))
    motion[:, :3] = joints[0][2]
    text = bvh_text(joints, motion, end_sites=ends)
    lines = text.splitlines()
    if value is not None:
        row = lines[-frames + 2].split()
        row[column] = value
        lines[-frames + 2] = " ".join(row)
    for k in range(2, frames) if height is not None else ():
        row = lines[-frames + k].split()
        row[1] = height
        lines[-frames + k] = " ".join(row)
    text = "\n".join(lines) + "\n"
    text = text.replace("Frame Time: 0.033333333333333333", f"Frame Time: {frame_time}")
    if depth:
        head = text.index("JOINT Head")
        close = text.index("\n", text.index("CHANNELS", head)) + 1
        chain = "".join(
            f"JOINT deep{i}\n{{\nOFFSET 0 1 0\nCHANNELS 1 Xrotation\n" for i in range(depth)
        )
        chain += "}\n" * depth
        text = text[:close] + chain + text[close:]
        extra = np.zeros((frames, depth))
        head_lines = text.split("\nMOTION\n")[1].splitlines()
        rows = [
            " ".join([*r.split(), *map(str, e)]) for r, e in zip(head_lines[2:], extra, strict=True)
        ]
        text = text.split("\nMOTION\n")[0] + "\nMOTION\n" + "\n".join(head_lines[:2] + rows) + "\n"
    return text


def write_motion(path: Path, n=60, fps=30.0, **changes) -> None:
    from humdex.robots import twist2 as tw

    arrays = {
        "fps": np.array(fps),
        "root_pos": np.tile([0.0, 0.0, 0.78], (n, 1)),
        "root_rot_xyzw": np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)),
        "dof_pos": np.tile(tw.Q_DEFAULT, (n, 1)),
    }
    for key, edit in changes.items():
        arrays[key] = edit(arrays[key].copy()) if callable(edit) else edit
    np.savez(path, **arrays)


def truncate(path: Path, keep: float = 0.5) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])


def write(name: str, content: str | bytes):
    def setup(t: Path) -> None:
        path = t / name
        path.parent.mkdir(parents=True, exist_ok=True)
        (path.write_bytes if isinstance(content, bytes) else path.write_text)(content)

    return setup


def edit_json(name: str, edit):
    def setup(t: Path) -> None:
        data = json.loads((t / name).read_text())
        edit(data)
        (t / name).write_text(json.dumps(data))

    return setup


def npz(name: str, **changes):
    return lambda t: write_motion(t / name, **changes)


def nan_stats(data):
    data["embodiments"]["robot"]["action_std"][3] = float("nan")


def zero_std(data):
    data["embodiments"]["robot"]["state_std"][0] = 0.0


def torn_data_json_without_journal(t: Path) -> None:
    (t / "rec" / "episode_0000" / "data.json").write_text('{"in')


def millimetres(t: Path) -> None:
    np.save(t / "mm.npy", np.load(t / "tips.npy") * 1000.0)


def truncated(name: str, keep: float = 0.5):
    return lambda t: truncate(t / name, keep)


def deep_bvh(t: Path) -> None:
    (t / "deep.bvh").write_text(walk_bvh(depth=3000))


def bvh(**kw):
    return write("bad.bvh", walk_bvh(**kw))


def empty_recording(t: Path) -> None:
    (t / "empty" / "episode_0000").mkdir(parents=True)
    (t / "empty" / "episode_0000" / "INCOMPLETE").write_text("no frames\n")


def act_checkpoint(name: str, state_dim: int, action_dim: int):
    """A real (tiny, untrained) ACT checkpoint folder with other vector sizes than the robot's."""

    def setup(t: Path) -> None:
        from humdex.policy.act.checkpoint import save_checkpoint
        from humdex.policy.act.configuration_act import act_config
        from humdex.policy.act.modeling_act import ACTPolicy
        from humdex.policy.act.normalization import Normalizer, compute_stats

        rng = np.random.default_rng(0)
        cfg = act_config("tiny", use_images=False, state_dim=state_dim, action_dim=action_dim)
        stats = compute_stats(rng.normal(size=(16, state_dim)), rng.normal(size=(16, action_dim)))
        save_checkpoint(
            t / name, ACTPolicy(cfg, Normalizer({"robot": stats})), deploy_embodiment="robot"
        )

    return setup
