"""Depth images as PNG for people to look at."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

__all__ = ["depth_to_rgb", "save_depth_png"]


def depth_to_rgb(depth: np.ndarray, max_range: float) -> np.ndarray:
    """(H, W) depth [m] -> (H, W, 3) uint8: near bright, far dark, invalid (0) drawn dark red."""
    depth = np.asarray(depth, dtype=np.float32)
    valid = depth > 0
    level = np.zeros_like(depth)
    level[valid] = 1.0 - np.clip(depth[valid] / max_range, 0.0, 1.0) ** 0.5
    rgb = np.repeat((40 + 215 * level)[..., None], 3, axis=-1).astype(np.uint8)
    rgb[~valid] = (60, 0, 0)
    return rgb


def save_depth_png(depth: np.ndarray, path: str | Path, *, max_range: float, scale: int = 4) -> None:
    """Write a depth image, upscaled ``scale`` x with nearest neighbours so pixels stay visible."""
    img = Image.fromarray(depth_to_rgb(depth, max_range))
    img = img.resize((img.width * scale, img.height * scale), Image.NEAREST)
    img.save(path)
