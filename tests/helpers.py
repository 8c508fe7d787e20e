"""Small float64 references shared by the tests."""

from __future__ import annotations

import numpy as np


def quat_to_mat(q) -> np.ndarray:
    """Rotation matrix (3, 3) of a unit quaternion (x, y, z, w)."""
    x, y, z, w = (float(v) for v in q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def make_fusion(num_worlds: int, device: str, **overrides):
    """A GraspFusion with conf/fusion/gamma.yaml's settings, seed 0 and the paper's fused score
    ("sum"), each overridable."""
    from gamma_newton.perception.fusion import GraspFusion, fusion_defaults

    return GraspFusion(num_worlds, device, **{**fusion_defaults(), "seed": 0, "reward_score": "sum", **overrides})
