"""A rollout video: the head-camera frames a deployment saw, written to an MP4 off its 30 Hz loop.

`add(jpeg)` only queues (a full queue drops the frame and counts it, so the loop never waits on
the encoder); a writer thread decodes each JPEG and encodes it with PyAV at the loop's rate.
"""

from __future__ import annotations

import queue
import threading
from pathlib import Path

from humdex.errors import HumdexError


def check_video_path(path: str | Path) -> Path:
    """The video's path, or one clear error before anything starts."""
    path = Path(path)
    if path.suffix.lower() != ".mp4":
        raise HumdexError(f"--video {path}: expected an .mp4 file name")
    if not path.parent.is_dir():
        raise HumdexError(f"--video {path}: folder {path.parent} does not exist")
    return path


class RolloutVideo:
    def __init__(self, path: str | Path, fps: float = 30.0, depth: int = 120) -> None:
        self.path = check_video_path(path)
        self.fps = fps
        self.frames = 0
        self.dropped = 0
        self.error: str | None = None
        self._queue: queue.Queue = queue.Queue(maxsize=depth)
        self._thread = threading.Thread(target=self._run, name="rollout-video", daemon=True)
        self._thread.start()

    def add(self, jpeg: bytes) -> None:
        try:
            self._queue.put_nowait(jpeg)
        except queue.Full:
            self.dropped += 1

    def _run(self) -> None:
        import av

        from humdex.bus.camera import decode_jpeg

        container = stream = None
        try:
            while (jpeg := self._queue.get()) is not None:
                rgb = decode_jpeg(jpeg)
                if stream is None:
                    container = av.open(str(self.path), "w")
                    codec = "libx264" if "libx264" in av.codecs_available else "mpeg4"
                    stream = container.add_stream(codec, rate=round(self.fps))
                    stream.height, stream.width = rgb.shape[0] // 2 * 2, rgb.shape[1] // 2 * 2
                    stream.pix_fmt = "yuv420p"
                rgb = rgb[: stream.height, : stream.width]
                for packet in stream.encode(av.VideoFrame.from_ndarray(rgb, format="rgb24")):
                    container.mux(packet)
                self.frames += 1
        except Exception as exc:  # noqa: BLE001 - a broken video never stops the deployment
            self.error = f"{type(exc).__name__}: {exc}".splitlines()[0]
        finally:
            if stream is not None:
                for packet in stream.encode():
                    container.mux(packet)
                container.close()

    def close(self) -> dict:
        """Finish the file; what was written."""
        self._queue.put(None)
        self._thread.join()
        return {
            "path": str(self.path),
            "frames": self.frames,
            "dropped": self.dropped,
            "error": self.error,
        }
