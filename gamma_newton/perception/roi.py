"""Region of interest around the target from the gripper depth camera (GAMMA, Sec. IV-A).

``P_roi = { p in P_grip : |p - p_goal| < tau }`` with ``P_grip`` the back-projected gripper depth
in the world frame, batched over worlds on the device, plus per-point normals from the depth
image (for the antipodal grasp predictor).
"""

from __future__ import annotations

import torch
import warp as wp

from gamma_newton.perception.roi_kernels import compact_roi, roi_pixels

__all__ = ["RoiExtractor"]


class RoiExtractor:
    """Extracts the RoI point cloud of every world into fixed buffers.

    Args:
        num_worlds: N.
        height, width: Depth image size [px].
        intrinsics: (fx, fy, cx, cy) [px] of the camera.
        radius: RoI sphere radius tau [m] (paper: 0.10).
        max_points: Capacity per world; extra points are dropped (lowest pixel index kept) and counted.
        max_range: Depth beyond this is invalid [m].
        normal_max_jump: Neighbouring depths further apart than this do not form a normal [m].
        contour_normals: Pixels on an occluding contour take the contour normal (perpendicular to
            the viewing ray, pointing away from the object) instead of the depth-difference normal.
        device: Warp device.
    """

    def __init__(
        self,
        num_worlds: int,
        height: int,
        width: int,
        intrinsics: tuple[float, float, float, float],
        *,
        radius: float,
        max_points: int,
        max_range: float,
        normal_max_jump: float,
        contour_normals: bool = False,
        device: str,
    ):
        if radius <= 0 or max_points < 1:
            raise ValueError(f"RoI needs radius > 0 and max_points >= 1 (got {radius}, {max_points})")
        self.num_worlds, self.height, self.width = num_worlds, height, width
        self.fx, self.fy, self.cx, self.cy = (float(v) for v in intrinsics)
        self.radius, self.max_range, self.normal_max_jump = float(radius), float(max_range), float(normal_max_jump)
        self.contour_normals = bool(contour_normals)
        self.device = device
        pixels = height * width
        self._pixel_points = wp.zeros((num_worlds, pixels), dtype=wp.vec3, device=device)
        self._pixel_normals = wp.zeros((num_worlds, pixels), dtype=wp.vec3, device=device)
        self._pixel_in_roi = wp.zeros((num_worlds, pixels), dtype=wp.int32, device=device)
        self._points = wp.zeros((num_worlds, max_points), dtype=wp.vec3, device=device)
        self._normals = wp.zeros((num_worlds, max_points), dtype=wp.vec3, device=device)
        self._counts = wp.zeros(num_worlds, dtype=wp.int32, device=device)
        self._overflow = wp.zeros(num_worlds, dtype=wp.int32, device=device)
        self.points: torch.Tensor = wp.to_torch(self._points)
        """(N, max_points, 3) RoI points in the world frame [m]; rows past ``counts`` are zero."""
        self.normals: torch.Tensor = wp.to_torch(self._normals)
        """(N, max_points, 3) unit normals facing the camera; zero where none could be estimated."""
        self.counts: torch.Tensor = wp.to_torch(self._counts)
        """(N,) int32 number of RoI points per world."""
        self.overflow: torch.Tensor = wp.to_torch(self._overflow)
        """(N,) int32 RoI pixels dropped for lack of capacity in the last update."""

    def update(self, depth: wp.array3d, camera_transforms: wp.array, centers: wp.array) -> None:
        """Extract the RoI from ``depth`` (N, H, W) [m] seen from ``camera_transforms`` (N,) around
        ``centers`` (N,) vec3 [m]. Allocation-free; safe to capture in a CUDA graph."""
        wp.launch(
            roi_pixels, dim=(self.num_worlds, self.height, self.width),
            inputs=[depth, camera_transforms, centers, self.fx, self.fy, self.cx, self.cy, self.max_range,
                    self.radius, self.normal_max_jump, int(self.contour_normals)],
            outputs=[self._pixel_points, self._pixel_normals, self._pixel_in_roi], device=self.device,
        )
        wp.launch(
            compact_roi, dim=self.num_worlds,
            inputs=[self._pixel_points, self._pixel_normals, self._pixel_in_roi],
            outputs=[self._points, self._normals, self._counts, self._overflow], device=self.device,
        )
