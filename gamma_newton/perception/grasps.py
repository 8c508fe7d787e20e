"""Grasp batches and the grasp predictor interface.

Grasp frame (the same frame as the robot's gripper pose, see ``conf/robot/*.yaml``): origin at
the grasp point between the finger pads, +x the approach direction (fingers point along +x), +y the
closing axis, z = x cross y. A grasp is a position [m] and a unit quaternion (x, y, z, w) of that
frame in the world, an opening width [m] and a score in (0, 1]. A score of 0 marks an empty slot.

A predictor turns each world's RoI (``RoiExtractor``: points, normals, counts) and camera pose into
up to M grasps per world, written into a preallocated :class:`GraspBatch`:

    class MyPredictor:
        def predict(self, roi: RoiExtractor, camera_transforms: wp.array, out: GraspBatch) -> None: ...

Tensor shapes a learned predictor (GSNet-style) must honour: RoI points and normals (N, P, 3)
float32 world frame with ``counts`` (N,) valid rows; camera poses (N, 7) xyz + quat xyzw; outputs
position (N, M, 3), quat_xyzw (N, M, 4) unit, width (N, M), score (N, M) in [0, 1], all on the
simulation device. ``GraspBatch.views()`` gives zero-copy torch views to write into.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import warp as wp

__all__ = ["GraspBatch"]


@dataclass
class GraspBatch:
    """Up to ``capacity`` grasps per world, on the device (Warp arrays, torch views via :meth:`views`)."""

    position: wp.array2d  # (N, M) vec3 [m]
    quat: wp.array2d  # (N, M) quat xyzw
    width: wp.array2d  # (N, M) float32 [m]
    score: wp.array2d  # (N, M) float32, 0 = empty slot

    @classmethod
    def allocate(cls, num_worlds: int, capacity: int, device: str) -> GraspBatch:
        if capacity < 1:
            raise ValueError(f"grasp capacity must be >= 1, got {capacity}")
        shape = (num_worlds, capacity)
        return cls(
            position=wp.zeros(shape, dtype=wp.vec3, device=device),
            quat=wp.zeros(shape, dtype=wp.quat, device=device),
            width=wp.zeros(shape, dtype=wp.float32, device=device),
            score=wp.zeros(shape, dtype=wp.float32, device=device),
        )

    @property
    def num_worlds(self) -> int:
        return self.score.shape[0]

    @property
    def capacity(self) -> int:
        return self.score.shape[1]

    def views(self) -> dict[str, torch.Tensor]:
        """Zero-copy views: position (N, M, 3), quat_xyzw (N, M, 4), width (N, M), score (N, M)."""
        return {
            "position": wp.to_torch(self.position),
            "quat_xyzw": wp.to_torch(self.quat),
            "width": wp.to_torch(self.width),
            "score": wp.to_torch(self.score),
        }

    def counts(self) -> torch.Tensor:
        """(N,) number of non-empty slots per world."""
        return (wp.to_torch(self.score) > 0).sum(dim=1)
