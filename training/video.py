"""Episodes you can watch: frames to a GIF or an MP4 file with imageio."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

__all__ = ["VIDEO_SUFFIXES", "check_video_path", "write_video"]

VIDEO_SUFFIXES = (".gif", ".mp4")


def check_video_path(path: str | os.PathLike) -> Path:
    """``path`` as a video file this module can write; a ``ValueError`` otherwise."""
    path = Path(path)
    if path.suffix.lower() not in VIDEO_SUFFIXES:
        raise ValueError(f"video file {str(path)!r}: the suffix must be one of "
                         f"{', '.join(VIDEO_SUFFIXES)}")
    if path.is_dir():
        raise ValueError(f"video file {str(path)!r} is a folder")
    return path


def write_video(frames: Sequence[np.ndarray], path: str | os.PathLike, fps: float = 4.0,
                scale: int = 1) -> Path:
    """Write RGB ``frames`` (each ``(H, W, 3)`` uint8) to ``path``, a ``.gif`` (Pillow,
    looping) or an ``.mp4`` (H.264 through imageio-ffmpeg, the ``[video]`` extra), at
    ``fps`` frames per second of the episode's own time (the envs' ``render_fps`` is 4:
    two frames a second of simulated time play as one, Ts = 0.5 s). ``scale``: keep every
    ``scale``-th pixel in each direction (smaller files). Written atomically."""
    path = check_video_path(path)
    if not len(frames):
        raise ValueError("no frames to write")
    if not (isinstance(scale, int) and scale >= 1):
        raise ValueError(f"scale must be an integer >= 1, got {scale!r}")
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    import imageio.v3 as iio

    stack = np.stack([np.asarray(f, dtype=np.uint8)[::scale, ::scale, :3] for f in frames])
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{path.suffix}")
    try:
        if path.suffix.lower() == ".gif":
            iio.imwrite(tmp, stack, extension=".gif", duration=1000.0 / fps, loop=0)
        else:
            try:
                import imageio_ffmpeg  # noqa: F401
            except ImportError:
                raise ValueError("writing an .mp4 needs imageio-ffmpeg: pip install "
                                 "'intermittent-mas[video]' (or write a .gif)") from None
            # H.264 wants even sizes; the ffmpeg plugin pads to a multiple of 16 otherwise
            even = stack[:, : stack.shape[1] // 2 * 2, : stack.shape[2] // 2 * 2]
            iio.imwrite(tmp, even, plugin="FFMPEG", extension=".mp4", fps=fps,
                        codec="libx264", macro_block_size=2)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path
