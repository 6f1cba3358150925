"""Writing episodes as animated GIFs from ``rgb_array`` frames."""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from sb3_cv_rl.atomic_write import write_bytes_atomic


def save_gif(frames: Sequence[np.ndarray], path: str | Path, fps: float = 10.0) -> Path:
    """Write ``frames`` (H×W×3 uint8 arrays) as a looping GIF, atomically.

    :raises ValueError: no frames, or frames that are not RGB images.
    """
    from PIL import Image

    if not frames:
        raise ValueError("no frames to write")
    first = np.asarray(frames[0])
    if first.ndim != 3 or first.shape[2] != 3:
        raise ValueError(f"frames must be H×W×3 RGB arrays, got shape {first.shape}")
    images = [Image.fromarray(np.asarray(frame, dtype=np.uint8)) for frame in frames]
    buffer = io.BytesIO()
    images[0].save(buffer, format="GIF", save_all=True, append_images=images[1:],
                   duration=int(1000 / fps), loop=0)
    return write_bytes_atomic(path, buffer.getvalue())
