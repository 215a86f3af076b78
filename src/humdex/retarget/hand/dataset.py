"""Paired training data for the learned hand retargeter: human fingertips -> optimizer joints.

Why this shape: the MLP should learn the optimizer's mapping and nothing else, so each label
depends only on its own input. Every frame is solved from the SAME initial guess (no warm start,
no smoothness to a previous frame), and the input goes through the same wrist-frame function
(`keypoints.fingertips_in_wrist`) that teleoperation uses.

The human side comes from `human_hand`: smooth random motion (continuous sequences), independent
random poses (coverage), and the canonical poses with variations around them, in particular the
thumb-finger contacts, which uniform sampling would almost never produce. Each sequence is drawn
on a different random hand (size and bone proportions), and its keypoints are turned by a random
rigid motion, so the wrist frame really has to be recovered from the palm points, and every keypoint gets a
few millimetres of noise: real trackers (MediaPipe from video) report bones whose lengths vary by
2-4 mm from frame to frame, and the network must not meet inputs outside its training set.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from humdex.errors import HumdexError, ParseError
from humdex.retarget.hand import human_hand as hh
from humdex.retarget.hand.keypoints import fingertips_in_wrist

#: What a frame was drawn from (stored as an int code per frame).
KINDS: tuple[str, ...] = ("motion", "random", "canonical", "contact")
#: Share of the frames per kind; contacts come as short sequences into and out of the pose.
MIX = {"motion": 0.45, "random": 0.20, "canonical": 0.10, "contact": 0.25}
FPS = 30.0
KEYPOINT_NOISE = 0.003  # m per coordinate: trackers' keypoints are not anatomically exact
CANONICAL_COPIES = 5  # variations per solved canonical pose (solving contacts is the slow part)


@dataclass
class HumanData:
    """Generated human hands: keypoints (N, 21, 3) and what each frame is."""

    keypoints: np.ndarray
    hand_scale: np.ndarray  # (N,)
    bone_lengths: np.ndarray  # (N, 5, 3) metres
    sequence: np.ndarray  # (N,) id of the continuous sequence the frame belongs to
    kind: np.ndarray  # (N,) index into KINDS


def _random_rigid(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    from scipy.spatial.transform import Rotation

    return Rotation.random(random_state=rng).as_matrix(), rng.uniform(-0.5, 0.5, 3)


def generate_human(
    frames: int,
    side: str,
    rng: np.random.Generator,
    progress: bool = False,
    mix: dict[str, float] | None = None,
) -> HumanData:
    """`frames` human hand frames mixing the kinds of `mix` (default MIX, see module docstring)."""
    from tqdm import tqdm

    if frames < 1:
        raise HumdexError(f"need at least one frame, got {frames}")
    parts: list[tuple[np.ndarray, hh.HandShape, int]] = []
    mix = {k: float((mix or MIX).get(k, 0.0)) for k in KINDS}
    budget = {k: round(v * frames) for k, v in mix.items()}
    budget["motion"] += frames - sum(budget.values())
    bar = tqdm(total=frames, desc="human hands", unit="frame", disable=not progress)

    def add(angles: np.ndarray, shape: hh.HandShape, kind: str) -> None:
        parts.append((angles, shape, KINDS.index(kind)))
        bar.update(len(angles))

    names = [p.name for p in hh.CANONICAL_POSES]
    contact_names = [p.name for p in hh.CANONICAL_POSES if p.contact is not None]
    left = dict(budget)
    while left["motion"] > 0:
        n = min(left["motion"], int(rng.integers(120, 300)))
        add(hh.random_motion(n, rng, FPS), hh.HandShape.random(rng), "motion")
        left["motion"] -= n
    if left["random"] > 0:  # independent poses, a new hand every 50
        for start in range(0, left["random"], 50):
            n = min(50, left["random"] - start)
            add(hh.random_poses(n, rng), hh.HandShape.random(rng), "random")
    while left["canonical"] > 0:  # each pose solved once per hand, then small variations of it
        shape = hh.HandShape.random(rng)
        poses = np.stack([hh.canonical_pose(name, shape, rng) for name in names])
        copies = poses[None] + rng.normal(0.0, 0.03, size=(CANONICAL_COPIES, *poses.shape))
        copies[0] = poses
        batch = hh.couple(hh.clip_to_ranges(copies.reshape(-1, 5, 4)))[: left["canonical"]]
        add(batch, shape, "canonical")
        left["canonical"] -= len(batch)
    while left["contact"] > 0:  # from a random pose into a contact, hold, and back out
        shape = hh.HandShape.random(rng)
        start = hh.random_poses(1, rng)[0]
        target = hh.canonical_pose(contact_names[int(rng.integers(len(contact_names)))], shape, rng)
        move, hold = int(rng.integers(8, 20)), int(rng.integers(5, 20))
        seq = np.concatenate(
            [
                hh.transition(start, target, move),
                np.repeat(target[None], hold, 0),
                hh.transition(target, start, move),
            ]
        )[: left["contact"]]
        add(seq, shape, "contact")
        left["contact"] -= len(seq)
    bar.close()

    keypoints, scale, bones, sequence, kind = [], [], [], [], []
    for i, (angles, shape, k) in enumerate(parts):
        points = hh.keypoints(angles, shape, side)
        points = points + rng.normal(0.0, KEYPOINT_NOISE, size=points.shape)
        rot, shift = _random_rigid(rng)
        keypoints.append(points @ rot.T + shift)
        scale.append(np.full(len(angles), shape.scale))
        bones.append(np.broadcast_to(shape.bone_lengths, (len(angles), 5, 3)))
        sequence.append(np.full(len(angles), i))
        kind.append(np.full(len(angles), k))
    return HumanData(
        np.concatenate(keypoints),
        np.concatenate(scale),
        np.concatenate(bones),
        np.concatenate(sequence),
        np.concatenate(kind),
    )


def label(fingertips: np.ndarray, side: str, progress: bool = False) -> tuple[np.ndarray, float]:
    """Optimizer joints (N, 20) for fingertips (N, 5, 3), every frame from the same initial guess.

    Returns the labels and the median solve time per frame (seconds).
    """
    import time

    from tqdm import tqdm

    from humdex.retarget.hand.optimizer import HandOptimizer

    optimizer = HandOptimizer(side)
    out = np.empty((len(fingertips), 20))
    times = np.empty(len(fingertips))
    for i in tqdm(
        range(len(fingertips)), desc="label (optimizer)", unit="frame", disable=not progress
    ):
        t0 = time.perf_counter()
        out[i] = solve_fresh(optimizer, fingertips[i])
        times[i] = time.perf_counter() - t0
    return out, float(np.median(times)) if len(times) else 0.0


def solve_fresh(optimizer, targets: np.ndarray) -> np.ndarray:
    """One frame solved from the optimizer's fixed initial guess, with no memory of other frames."""
    return np.asarray(optimizer.solve(targets, init=None), dtype=float)


def build(
    frames: int, side: str = "right", seed: int = 0, progress: bool = False
) -> dict[str, np.ndarray]:
    """The whole paired dataset as arrays (what `humdex hand dataset` saves)."""
    rng = np.random.default_rng(seed)
    human = generate_human(frames, side, rng, progress)
    tips = fingertips_in_wrist(human.keypoints, "mediapipe21", side)
    qpos, seconds = label(tips, side, progress)
    return {
        "fingertips": tips.astype(np.float32),
        "qpos": qpos.astype(np.float32),
        "keypoints": human.keypoints.astype(np.float32),
        "hand_scale": human.hand_scale,
        "bone_lengths": human.bone_lengths,
        "sequence": human.sequence,
        "kind": human.kind,
        "kind_names": np.array(KINDS),
        "side": np.array(side),
        "seed": np.array(seed),
        "fps": np.array(FPS),
        "label_seconds_per_frame": np.array(seconds),
    }


def save(data: dict[str, np.ndarray], path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **data)
    return path if path.suffix == ".npz" else path.with_name(path.name + ".npz")


def load(path: str | Path) -> dict[str, np.ndarray]:
    """A saved dataset, checked: fingertips (N, 5, 3) and qpos (N, 20), finite."""
    from humdex.npfiles import read_npz

    path = Path(path)
    data = read_npz(path, "a hand dataset")
    for key in ("fingertips", "qpos", "side"):
        if key not in data:
            raise ParseError(
                f"{path}: not a hand dataset (no {key!r}; make one with `humdex hand dataset`)"
            )
    tips, qpos = data["fingertips"], data["qpos"]
    if tips.ndim != 3 or tips.shape[1:] != (5, 3) or qpos.shape != (len(tips), 20):
        raise ParseError(
            f"{path}: expected fingertips (N, 5, 3) and qpos (N, 20), got {tips.shape}, {qpos.shape}"
        )
    return data
