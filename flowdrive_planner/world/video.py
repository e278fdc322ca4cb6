"""Animations from frames: GIF through Pillow (matplotlib's own dependency, always installed) and MP4 through
imageio with its ffmpeg plugin (the optional ``viz`` extra: ``pip install "flowdrive-planner[viz]"``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable, List, Union

import numpy as np

from flowdrive_planner.validation import check_number

__all__ = ["VIDEO_SUFFIXES", "write_animation"]

VIDEO_SUFFIXES = (".gif", ".mp4")
"""The animation formats :func:`write_animation` writes, by file suffix."""


def _mp4_writer(path: Path, fps: float) -> Any:
    try:
        import imageio.v2 as imageio
    except ImportError as error:
        raise ImportError(
            'an MP4 needs imageio and imageio-ffmpeg: pip install "flowdrive-planner[viz]" (or write a .gif)'
        ) from error
    try:
        return imageio.get_writer(str(path), fps=fps, macro_block_size=1)
    except (ImportError, ValueError, RuntimeError) as error:  # no ffmpeg backend
        raise ImportError(
            f'an MP4 needs an ffmpeg writer for imageio ({error}): pip install "flowdrive-planner[viz]"'
        ) from error


def write_animation(path: Union[str, Path], frames: Iterable[np.ndarray], fps: float = 10.0) -> int:
    """Write ``frames`` (``[H, W, 3]`` uint8, all of one size) as an animation at ``fps`` frames per second, looping;
    the format follows the suffix (:data:`VIDEO_SUFFIXES`); parent folders are created. Returns the frame count.

    Raises:
        ValueError: another suffix, no frames or frames of different sizes.
        ImportError: an MP4 without imageio and its ffmpeg plugin.
    """
    check_number("fps", fps, at_least=0.1, at_most=100.0)
    target = Path(path)
    suffix = target.suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise ValueError(f"--output: expected a file ending in one of {list(VIDEO_SUFFIXES)}, got {target.name!r}")
    target.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".mp4":
        writer = _mp4_writer(target, fps)
        count = 0
        shape = None
        try:
            for frame in frames:
                shape = _check_frame(frame, shape, count)
                writer.append_data(frame)
                count += 1
        finally:
            writer.close()
        if count == 0:
            raise ValueError("write_animation: no frames")
        return count
    from PIL import Image

    images: List[Any] = []
    shape = None
    for frame in frames:
        shape = _check_frame(frame, shape, len(images))
        images.append(Image.fromarray(frame).quantize(colors=255, method=Image.Quantize.MEDIANCUT))
    if not images:
        raise ValueError("write_animation: no frames")
    duration = round(1000.0 / fps)
    images[0].save(target, save_all=True, append_images=images[1:], duration=duration, loop=0, optimize=False)
    return len(images)


def _check_frame(frame: np.ndarray, shape: Any, index: int) -> Any:
    if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
        raise ValueError(f"write_animation: frame {index}: expected [H, W, 3] uint8, got {frame.shape} {frame.dtype}")
    if shape is not None and frame.shape != shape:
        raise ValueError(f"write_animation: frame {index} is {frame.shape}, the first was {shape}")
    return frame.shape
