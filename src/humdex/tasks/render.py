"""Pictures of task scenes: the head camera and the third-person camera, side by side."""

from __future__ import annotations

from pathlib import Path

import numpy as np


class SceneCameras:
    """Offscreen renderers of a task scene's head camera and third-person camera."""

    def __init__(self, model, width: int = 320, height: int = 240) -> None:
        import mujoco

        from humdex.robots.g1_model import CAMERA_GEOM_GROUPS, HEAD_CAMERA
        from humdex.tasks.scene import THIRD_PERSON_CAMERA

        self._mj = mujoco
        self.renderer = mujoco.Renderer(model, height, width)
        self.head = mujoco.MjvOption()
        self.head.geomgroup[:] = 0
        for group in CAMERA_GEOM_GROUPS:
            self.head.geomgroup[group] = 1
        self.third = mujoco.MjvOption()
        self.third.geomgroup[:] = 0
        self.third.geomgroup[:3] = 1
        self.cameras = (HEAD_CAMERA, THIRD_PERSON_CAMERA)

    def _render(self, data, camera: str, option) -> np.ndarray:
        self.renderer.update_scene(data, camera=camera, scene_option=option)
        flags = self.renderer.scene.flags
        flags[self._mj.mjtRndFlag.mjRND_SHADOW] = 0
        flags[self._mj.mjtRndFlag.mjRND_REFLECTION] = 0
        return self.renderer.render()

    def head_image(self, data) -> np.ndarray:
        return self._render(data, self.cameras[0], self.head)

    def side_by_side(self, data) -> np.ndarray:
        """(H, 2W, 3) uint8: head camera left, third-person camera right."""
        return np.concatenate(
            [self.head_image(data), self._render(data, self.cameras[1], self.third)], axis=1
        )

    def close(self) -> None:
        self.renderer.close()


def render_variants(task, out_dir: str | Path, seed: int = 0) -> list[Path]:
    """One PNG per variant of `task` (seed `seed`): head camera | third-person camera."""
    import imageio.v3 as iio

    from humdex.tasks.episode import TaskScene

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    scene = TaskScene(task, still=True)
    cams = SceneCameras(scene.model)
    paths = []
    try:
        for variant in task.variants:
            scene.reset(variant, seed)
            path = out / f"{task.name}_{variant}.png"
            iio.imwrite(path, cams.side_by_side(scene.data))
            paths.append(path)
    finally:
        cams.close()
    return paths
