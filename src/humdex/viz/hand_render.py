"""Pictures of the Wuji hand next to the human hand keypoints it retargets (matplotlib, PNG).

Why matplotlib 3D and not a MuJoCo render: the point is to compare poses, so both hands are
drawn as the same kind of skeleton in the same wrist frame and from the same viewpoint, which a
headless CPU renders in well under a second per picture.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

FINGER_COLOURS = ("tab:red", "tab:orange", "tab:green", "tab:blue", "tab:purple")
METHOD_STYLES = {
    "opt": ("-", "opt (optimizer)"),
    "mlp": ("--", "mlp (learned)"),
    "mlp_pinch": (":", "mlp_pinch (learned + pinch closure)"),
}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _setup(ax, title: str) -> None:
    ax.set_title(title, fontsize=9)
    ax.set_xlim(-0.06, 0.10)
    ax.set_ylim(-0.08, 0.08)
    ax.set_zlim(0.0, 0.20)
    ax.set_box_aspect((0.16, 0.16, 0.20))
    ax.view_init(elev=12, azim=25)  # from the palm side, thumb to the left
    ax.set_xlabel("x (palm)", fontsize=7)
    ax.set_ylabel("y", fontsize=7)
    ax.set_zlabel("z (fingers)", fontsize=7)
    ax.tick_params(labelsize=6)


def draw_human(ax, keypoints: np.ndarray) -> None:
    """MediaPipe-21 keypoints (21, 3) in the wrist frame as five chains from the wrist."""
    from humdex.retarget.hand.human_hand import FINGER_KEYPOINTS

    for f, chain in enumerate(FINGER_KEYPOINTS):
        pts = keypoints[[0, *chain]]
        ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], "-o", color=FINGER_COLOURS[f], ms=2, lw=1.5)


def draw_robot(ax, points: np.ndarray, style: str = "-", label: str | None = None) -> None:
    """Robot finger chains (5, 5, 3): joint origins then tip, from the palm origin."""
    for f in range(5):
        pts = np.vstack([np.zeros(3), points[f]])
        ax.plot(
            pts[:, 0],
            pts[:, 1],
            pts[:, 2],
            style,
            color=FINGER_COLOURS[f],
            lw=1.8,
            label=label if f == 0 else None,
        )
        ax.scatter(*points[f, 4], color=FINGER_COLOURS[f], s=8)


def render_pose(
    path: str | Path,
    title: str,
    human_keypoints: np.ndarray,
    robot: dict[str, np.ndarray],
    targets: np.ndarray | None = None,
) -> Path:
    """One PNG: the human keypoints (left) and the robot hand of each method (right)."""
    plt = _pyplot()
    fig = plt.figure(figsize=(7.0, 3.6), dpi=100)
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    _setup(ax, "human keypoints (wrist frame)")
    draw_human(ax, human_keypoints)
    ax = fig.add_subplot(1, 2, 2, projection="3d")
    _setup(ax, "Wuji hand (palm frame)")
    for method, points in robot.items():
        style, label = METHOD_STYLES.get(method, ("-", method))
        draw_robot(ax, points, style, label)
    if targets is not None:
        ax.scatter(
            targets[:, 0],
            targets[:, 1],
            targets[:, 2],
            marker="x",
            color="black",
            s=18,
            label="scaled human tips",
        )
    ax.legend(fontsize=6, loc="upper left")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path


def render_canonical(rows: list[dict], side: str, out_dir: str | Path) -> list[Path]:
    """A PNG per canonical pose (rows from `evaluation.canonical_study`), named canonical_<pose>.png."""
    from humdex.retarget.hand import human_hand as hh
    from humdex.retarget.hand.evaluation import RobotHandPoints
    from humdex.retarget.hand.keypoints import fingertips_in_wrist, keypoints_in_wrist
    from humdex.retarget.hand.optimizer import finger_scales

    robot_points = RobotHandPoints(side)
    scale = finger_scales(side)
    shape = hh.HandShape()
    paths = []
    for pose in dict.fromkeys(r["pose"] for r in rows):
        kp = hh.keypoints(hh.canonical_pose(pose, shape), shape, side)
        mine = [r for r in rows if r["pose"] == pose]
        robot = {r["method"]: robot_points(np.asarray(r["qpos"])) for r in mine}
        verdict = "; ".join(
            f"{r['method']}: {'reached' if r['reached'] else 'MISSED'}"
            f"{', coupling' if r['uninvolved_moved'] else ''}"
            for r in mine
        )
        paths.append(
            render_pose(
                Path(out_dir) / f"canonical_{pose}.png",
                f"{pose}  ({verdict})",
                keypoints_in_wrist(kp, "mediapipe21", side),
                robot,
                fingertips_in_wrist(kp, "mediapipe21", side) * scale[:, None],
            )
        )
    return paths


def render_trajectories(qpos: dict[str, np.ndarray], path: str | Path, fps: float = 30.0) -> Path:
    """Joint trajectories of each method on one sequence: a panel per finger (PNG)."""
    from humdex.retarget.hand.human_hand import FINGERS

    plt = _pyplot()
    fig, axes = plt.subplots(5, 1, figsize=(8, 9), sharex=True, dpi=100)
    for method, q in qpos.items():
        style, label = METHOD_STYLES.get(method, ("-", method))
        t = np.arange(len(q)) / fps
        for f, ax in enumerate(axes):
            for j in range(4):
                ax.plot(
                    t,
                    q[:, 4 * f + j],
                    style,
                    lw=0.9,
                    color=f"C{j}",
                    label=f"{label} j{j + 1}" if f == 0 else None,
                )
    for f, ax in enumerate(axes):
        ax.set_ylabel(f"{FINGERS[f]} (rad)", fontsize=8)
    axes[0].legend(fontsize=6, ncol=4)
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path
