"""Episodes as MP4 or GIF videos, written atomically (requires the ``figures`` extra).

* :class:`VideoWriter`: frames (H, W, 3) uint8 to an ``.mp4`` (H.264 through imageio-ffmpeg) or
  ``.gif`` file. Frames go to a temporary file in the destination folder, renamed into place on
  :meth:`VideoWriter.close`, so a video is never seen half-written.
* :class:`RecordEpisodeVideo`: a gymnasium wrapper (the role of gymnasium's RecordVideo) that
  renders every step of the chosen episodes of an ``rgb_array`` env into one video per episode,
  played at ``render_fps = 1/dt`` divided by the frame stride.

The env also works with gymnasium's own ``gymnasium.wrappers.RecordVideo`` (it needs moviepy).
RecordEpisodeVideo is kept beside it because RecordVideo cannot do what the command line needs:
it holds every frame of an episode in memory until the episode ends (1200 frames of 600 x 600
pixels are 1.3 GB), writes MP4 only (no GIF), has no frame stride, and writes the file in place
(an interrupted run leaves a truncated video); this writer streams frames to a temporary file
and renames it when complete.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

#: Video formats by file suffix.
VIDEO_FORMATS = (".mp4", ".gif")


class VideoWriter:
    """Write frames to an MP4 or GIF file; the file appears complete on :meth:`close`.

    Args:
        path: destination; its suffix (``.mp4`` or ``.gif``) selects the format.
        fps: frames per second of playback (> 0).
    """

    def __init__(self, path: str | Path, fps: float) -> None:
        import imageio.v2 as imageio

        self.path = Path(path)
        suffix = self.path.suffix.lower()
        if suffix not in VIDEO_FORMATS:
            raise ValueError(
                f"video path={str(path)!r} is invalid: use a suffix in {VIDEO_FORMATS}"
            )
        if not (np.isfinite(fps) and fps > 0):
            raise ValueError(f"fps={fps!r} is invalid: must be a finite number > 0")
        self.fps = float(fps)
        self.frames = 0
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(
            dir=self.path.parent, prefix=f".{self.path.name}.", suffix=suffix
        )
        os.close(fd)
        self._tmp = Path(tmp)
        if suffix == ".mp4":
            self._writer = imageio.get_writer(
                self._tmp,
                format="FFMPEG",
                mode="I",
                fps=self.fps,
                codec="libx264",
                pixelformat="yuv420p",
                macro_block_size=16,
                quality=7,
            )
        else:
            self._writer = imageio.get_writer(
                self._tmp, format="GIF", mode="I", duration=1000.0 / self.fps, loop=0
            )

    def append(self, frame: np.ndarray) -> None:
        """Add one frame of shape (H, W, 3), dtype uint8 (all frames the same shape)."""
        frame = np.asarray(frame)
        if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
            raise ValueError(
                f"frame shape {frame.shape} dtype {frame.dtype} is invalid: "
                "expected (H, W, 3) uint8"
            )
        self._writer.append_data(frame)
        self.frames += 1

    def close(self) -> Path:
        """Finish the file and move it into place; returns its path."""
        if self._writer is None:
            return self.path
        try:
            self._writer.close()
            self._writer = None
            if self.frames == 0:
                raise ValueError(f"video {str(self.path)!r}: no frames were appended")
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(self._tmp, 0o666 & ~umask)  # mkstemp creates 0600; open it like any file
            os.replace(self._tmp, self.path)
        finally:
            self.abort()
        return self.path

    def abort(self) -> None:
        """Drop the video (the destination is left untouched)."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        if self._tmp.exists():
            self._tmp.unlink()

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


class RecordEpisodeVideo(gym.Wrapper):
    """Record chosen episodes of an ``rgb_array`` env, one video file per episode.

    Episode k (counting resets from 0) is recorded when k is in ``episodes``, to
    ``folder / f"{prefix}{k}{suffix}"``. A video holds the frame after reset and after every
    ``stride``-th step (and always the last), and plays at ``render_fps / stride`` frames per
    second, i.e. in real time. It is finished when the episode ends, at the next reset, or on
    ``close()``; :attr:`paths` lists the files written.

    Args:
        env: an env created with ``render_mode="rgb_array"``.
        folder: output folder.
        episodes: indices of the episodes to record (default: the first).
        fmt: "mp4" or "gif".
        stride: keep every ``stride``-th step's frame (>= 1).
        prefix: file name prefix.
    """

    def __init__(
        self,
        env: gym.Env,
        folder: str | Path,
        episodes: Iterable[int] = (0,),
        fmt: str = "mp4",
        stride: int = 1,
        prefix: str = "episode",
    ) -> None:
        super().__init__(env)
        if env.render_mode != "rgb_array":
            raise ValueError(
                f"render_mode={env.render_mode!r} is invalid for recording: use 'rgb_array'"
            )
        if f".{fmt}" not in VIDEO_FORMATS:
            raise ValueError(f"fmt={fmt!r} is invalid: use 'mp4' or 'gif'")
        if not isinstance(stride, int) or stride < 1:
            raise ValueError(f"stride={stride!r} is invalid: must be an integer >= 1")
        self.folder = Path(folder)
        self.episodes = {int(k) for k in episodes}
        self.suffix = f".{fmt}"
        self.stride = stride
        self.prefix = prefix
        self.episode_index = -1
        self.paths: list[Path] = []
        self._writer: VideoWriter | None = None
        self._steps = 0

    def _finish(self) -> None:
        if self._writer is not None:
            self.paths.append(self._writer.close())
            self._writer = None

    def reset(self, **kwargs: Any):
        self._finish()
        obs, info = self.env.reset(**kwargs)
        self.episode_index += 1
        self._steps = 0
        if self.episode_index in self.episodes:
            fps = self.env.metadata["render_fps"] / self.stride
            path = self.folder / f"{self.prefix}{self.episode_index}{self.suffix}"
            self._writer = VideoWriter(path, fps)
            self._writer.append(self.env.render())
        return obs, info

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._steps += 1
        if self._writer is not None:
            ended = terminated or truncated
            if ended or self._steps % self.stride == 0:
                self._writer.append(self.env.render())
            if ended:
                self._finish()
        return obs, reward, terminated, truncated, info

    def abort(self) -> None:
        """Drop the video being recorded, if any (after an interruption), and close the env."""
        try:
            if self._writer is not None:
                self._writer.abort()
                self._writer = None
        finally:
            super().close()

    def close(self) -> None:
        try:
            self._finish()
        finally:
            super().close()
