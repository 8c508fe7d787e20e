"""Depth images as PNG for people to look at."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

__all__ = ["depth_to_rgb", "save_depth_png"]

# A perceptually ordered ramp (dark blue -> teal -> yellow), near = yellow.
_RAMP = np.array([[13, 8, 135], [84, 2, 163], [139, 10, 165], [185, 50, 137], [219, 92, 104],
                  [244, 136, 73], [254, 188, 43], [240, 249, 33]], dtype=np.float32)
_INVALID = np.array([0, 0, 0], dtype=np.uint8)


def depth_to_rgb(depth: np.ndarray, max_range: float) -> np.ndarray:
    """(H, W) depth [m] -> (H, W, 3) uint8: near bright yellow, far dark blue, invalid (0) black."""
    depth = np.asarray(depth, dtype=np.float32)
    valid = depth > 0
    level = np.zeros_like(depth)
    level[valid] = 1.0 - np.clip(depth[valid] / max_range, 0.0, 1.0)
    x = level * (len(_RAMP) - 1)
    lo = np.clip(np.floor(x).astype(int), 0, len(_RAMP) - 2)
    t = (x - lo)[..., None]
    rgb = ((1 - t) * _RAMP[lo] + t * _RAMP[lo + 1]).astype(np.uint8)
    rgb[~valid] = _INVALID
    return rgb


def save_depth_png(depth: np.ndarray, path: str | Path, *, max_range: float, scale: int = 4) -> None:
    """Write a depth image, upscaled ``scale`` x with nearest neighbours so pixels stay visible."""
    img = Image.fromarray(depth_to_rgb(depth, max_range))
    img = img.resize((img.width * scale, img.height * scale), Image.NEAREST)
    img.save(path)
