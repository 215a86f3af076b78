"""Look at one episode: a PNG contact sheet of frames above its state/action curves, or a short
MP4 with the camera beside the curves and a cursor at the current time.

Works on a LeRobot v3 dataset (the export) and on a recording folder (episode_NNNN folders,
before export), so an operator can check a take right after recording it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from humdex.errors import HumdexError
from humdex.record.groups import ACTION_GROUPS, STATE_GROUPS

#: one colour per group of dimensions (`record.groups`: legends name the joints)
COLOURS = (
    "tab:red",
    "tab:purple",
    "tab:brown",
    "tab:blue",
    "tab:cyan",
    "tab:olive",
    "tab:green",
    "tab:orange",
    "tab:pink",
    "tab:gray",
)
#: the same group (left arm, ...) has the same colour in the state and the action panel
COLOUR_OF = dict(
    zip(
        dict.fromkeys(g.label for g in (*ACTION_GROUPS, *STATE_GROUPS)),
        (*COLOURS, "black"),
        strict=True,
    )
)


class ViewError(HumdexError):
    """The episode to view does not exist or has nothing to show."""


@dataclass
class EpisodeView:
    """What the viewer draws: arrays and a way to fetch frames, whatever the source format."""

    title: str
    fps: float
    state: np.ndarray | None  # (T, 71) or None (human recording)
    action: np.ndarray  # (T, 75)
    _frames: object  # callable(indices) -> (N, H, W, 3) uint8

    def __len__(self) -> int:
        return len(self.action)

    def frames(self, indices: list[int]) -> np.ndarray:
        return self._frames(indices)


def load_view(path: str | Path, episode: int) -> EpisodeView:
    """An episode of a LeRobot dataset (`meta/info.json`) or of a recording folder."""
    path = Path(path)
    if not path.is_dir():
        raise ViewError(f"dataset or recording folder not found: {path}")
    if (path / "meta" / "info.json").is_file():
        from humdex.record.lerobot import LeRobotDataset

        ds = LeRobotDataset(path)
        if not 0 <= episode < ds.num_episodes:
            raise ViewError(f"{path}: episode {episode} out of range (0..{ds.num_episodes - 1})")
        ep = ds.episode(episode)

        def frames(indices):
            lo, hi = min(indices), max(indices) + 1
            clip = ep.frames(lo, hi)  # one decode of the span, then pick
            return clip[np.asarray(indices) - lo]

        return EpisodeView(
            f"{path.name} episode {episode} ({ep.embodiment}): {ep.task}",
            ds.fps,
            ep.state,
            ep.action,
            frames,
        )
    from humdex.record.episode import EpisodeError, episode_name, load_episode
    from humdex.record.lerobot import robot_action, robot_state

    folder = path / episode_name(episode)
    if not folder.is_dir():
        raise ViewError(f"{path}: neither a LeRobot dataset nor a recording with {folder.name}")
    raw = load_episode(folder)
    if len(raw) == 0:
        raise ViewError(f"{folder}: episode has no frames")
    try:
        state = robot_state(raw)
    except EpisodeError:
        state = None  # human data: no robot state
    from humdex.bus.camera import decode_jpeg

    def frames(indices):
        return np.stack([decode_jpeg(raw.image_bytes(i)) for i in indices])

    return EpisodeView(f"{folder.name}: {raw.task}", raw.fps, state, robot_action(raw), frames)


def _plot_curves(
    ax, t: np.ndarray, values: np.ndarray, groups, title: str, joint_names: bool = True
) -> None:
    """One colour per group; the legend names each group's joints (or only the group)."""
    for group in groups:
        lines = ax.plot(
            t, values[:, group.span], color=COLOUR_OF[group.label], linewidth=0.6, alpha=0.8
        )
        lines[0].set_label(group.legend() if joint_names else group.label)
    ax.set_title(title, fontsize=9)
    ax.set_xlim(t[0], t[-1] if len(t) > 1 else t[0] + 1)
    if joint_names:
        ax.legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.005, 1.0), frameon=False)
    else:
        ax.legend(fontsize=6, loc="upper right", ncol=3)
    ax.tick_params(labelsize=7)
    ax.grid(alpha=0.3)


def _curve_figure(view: EpisodeView, width_in: float, height_in: float):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.arange(len(view)) / view.fps
    panels = [(view.action, ACTION_GROUPS, "action (75)")]
    if view.state is not None:
        panels.insert(0, (view.state, STATE_GROUPS, "observation.state (71)"))
    fig, axes = plt.subplots(
        len(panels), 1, figsize=(width_in, height_in), dpi=100, sharex=True, squeeze=False
    )
    for ax, (values, groups, title) in zip(axes[:, 0], panels, strict=True):
        _plot_curves(ax, t, values, groups, title, joint_names=False)
    axes[-1, 0].set_xlabel("time (s)", fontsize=8)
    fig.tight_layout()
    return fig, axes[:, 0]


def render_png(view: EpisodeView, out: Path, n_frames: int = 12, columns: int = 6) -> Path:
    """Contact sheet of `n_frames` evenly spaced frames above the state/action curves."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = min(n_frames, len(view))
    indices = np.linspace(0, len(view) - 1, n).round().astype(int).tolist()
    images = view.frames(indices)
    rows = int(np.ceil(n / columns))
    t = np.arange(len(view)) / view.fps
    panels = [(view.action, ACTION_GROUPS, "action (75)")]
    if view.state is not None:
        panels.insert(0, (view.state, STATE_GROUPS, "observation.state (71)"))
    fig = plt.figure(figsize=(columns * 2.2 + 4.5, rows * 1.8 + 2.6 * len(panels)))
    grid = fig.add_gridspec(
        rows + len(panels), columns, height_ratios=[1.8] * rows + [2.6] * len(panels)
    )
    for k, (i, img) in enumerate(zip(indices, images, strict=True)):
        ax = fig.add_subplot(grid[k // columns, k % columns])
        ax.imshow(img)
        ax.set_title(f"#{i}  {i / view.fps:.1f}s", fontsize=7)
        ax.axis("off")
    for p, (values, groups, title) in enumerate(panels):
        _plot_curves(fig.add_subplot(grid[rows + p, :]), t, values, groups, title)
    fig.suptitle(view.title, fontsize=10)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


def render_video(
    view: EpisodeView, out: Path, max_seconds: float = 20.0, height: int = 360
) -> Path:
    """MP4 of the episode's first `max_seconds`: camera left, curves right with a time cursor."""
    import av
    import matplotlib.pyplot as plt

    n = min(len(view), int(max_seconds * view.fps))
    if n < 1:
        raise ViewError("episode has no frames to render")
    sample = view.frames([0])[0]
    img_w = round(sample.shape[1] * height / sample.shape[0]) // 2 * 2
    plot_w = 640
    fig, axes = _curve_figure(view, plot_w / 100, height / 100)
    fig.canvas.draw()
    background = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    background = background[:height, :plot_w]
    x_of_t = []
    for ax in axes:
        x0 = ax.transData.transform((0, 0))[0]
        x1 = ax.transData.transform((1, 0))[0]
        y_lo, y_hi = ax.get_window_extent().y0, ax.get_window_extent().y1
        x_of_t.append((x0, x1 - x0, int(fig.bbox.height - y_hi), int(fig.bbox.height - y_lo)))
    plt.close(fig)
    out.parent.mkdir(parents=True, exist_ok=True)
    from PIL import Image

    with av.open(str(out), "w") as container:
        stream = container.add_stream(
            "libx264", rate=round(view.fps), options={"crf": "23", "preset": "veryfast"}
        )
        stream.width, stream.height, stream.pix_fmt = img_w + plot_w, height, "yuv420p"
        for start in range(0, n, 30):
            chunk = view.frames(list(range(start, min(n, start + 30))))
            for k, img in enumerate(chunk):
                i = start + k
                canvas = np.empty((height, img_w + plot_w, 3), np.uint8)
                canvas[:, :img_w] = np.asarray(Image.fromarray(img).resize((img_w, height)))
                canvas[:, img_w:] = background
                for x0, scale, top, bottom in x_of_t:
                    x = round(x0 + scale * i / view.fps)
                    if 0 <= x < plot_w:
                        canvas[max(top, 0) : min(bottom, height), img_w + x] = (0, 0, 0)
                frame = av.VideoFrame.from_ndarray(canvas, format="rgb24")
                for packet in stream.encode(frame):
                    container.mux(packet)
        for packet in stream.encode(None):
            container.mux(packet)
    return out
