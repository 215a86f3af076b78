"""Recording a task episode on its simulated clock: the project's recorder, ticked at 30 Hz of
simulated time with the head camera rendered from the task scene.

The recorder (humdex.record.recorder) normally paces itself on a live camera's arrivals; here
the episode runs faster than real time, so `EpisodeRecording.on_step` (called after every robot
control step) renders the head camera and ticks the recorder whenever the simulated time reaches
the next 30 Hz slot. The bus it samples is the episode's own in-process bus, so the episodes are
the existing robot-data format (journal, info.json, JPEG images) and export to LeRobot as
recorded ones do. At the end the episode is kept or discarded, with its outcome in its info.
"""

from __future__ import annotations

import io
import time

import numpy as np

from humdex.bus.camera import CameraFrame
from humdex.record.pacing import Tick


class SimHeadCamera:
    """The recorder's camera source: the last head-camera image rendered from the scene."""

    def __init__(self, model, width: int, height: int) -> None:
        from humdex.tasks.render import SceneCameras

        self.cams = SceneCameras(model, width, height)
        self.width, self.height = width, height
        self.frame: CameraFrame | None = None
        self.seq = 0

    def capture(self, data, t: float) -> CameraFrame:
        self.seq += 1
        # t_mono is when the frame arrived on this machine's monotonic clock, as for a live
        # camera: the recorder ages it against that clock (the stamp carries the simulated time)
        self.frame = CameraFrame(
            self.seq,
            round(t * 1000),
            self.width,
            self.height,
            rgb=self.cams.head_image(data).copy(),
            t_mono=time.monotonic(),
        )
        return self.frame

    def latest(self) -> CameraFrame | None:
        return self.frame

    def close(self) -> None:
        self.cams.close()


class EpisodeRecording:
    """One task episode recorded into `out` (see the module docstring); use `on_step` as the
    episode's step hook and `finish(result)` once it ended."""

    def __init__(
        self,
        scene,
        bus,
        out,
        task_text: str,
        width: int = 160,
        height: int = 120,
        fps: float = 30.0,
    ) -> None:
        from humdex.record.recorder import Recorder, RecorderConfig

        self.camera = SimHeadCamera(scene.model, width, height)
        self.recorder = Recorder(
            RecorderConfig(fps=fps, out=str(out), task=task_text),
            bus,
            self.camera,
            status_stream=io.StringIO(),
        )
        self.period = 1.0 / fps
        self.next_slot = 0.0
        self.recorder.request("start")

    def on_step(self, scene, t: float) -> None:
        """Record a frame if the simulated time reached the next slot (robot steps are 50 Hz)."""
        if t + 1e-9 < self.next_slot:
            return
        frame = self.camera.capture(scene.data, t)
        self.recorder.tick(
            Tick(self.next_slot, t, max(0.0, t - self.next_slot), frame, stalled=False)
        )
        self.next_slot += self.period * max(
            1, int(np.floor((t - self.next_slot) / self.period)) + 1
        )

    def finish(self, result, keep: bool) -> str | None:
        """Keep (with the outcome, task, variant, seed and scene in its info) or discard the
        episode; returns the kept episode's folder name."""
        name = self.recorder.current.name if self.recorder.recording else None
        info = {
            "task_name": result.task,
            "variant": result.variant,
            "seed": result.seed,
            "success": result.outcome.success,
            "outcome": result.outcome.as_dict(),
            "scene": result.params,
        }
        self.recorder.end_episode(keep, info)
        self.recorder.close()
        self.camera.close()
        return name if keep else None
