"""Observation features: the grasp set S_grasp / S_reach and the gaze test (quaternion math:
``gamma_newton.utils.quaternions``)."""

from __future__ import annotations

import math

import torch

from gamma_newton.utils.quaternions import quat_rotate, rotation_6d

__all__ = ["gaze_success", "grasp_features", "reach_features"]


def grasp_features(position: torch.Tensor, quat: torch.Tensor, score: torch.Tensor, to_frame) -> torch.Tensor:
    """S_grasp (N, K, 10): position (3, in the observation frame), 6D rotation (6), score (1).

    ``to_frame(p, q)`` maps world poses (N, K, 3) / (N, K, 4) into the observation frame."""
    p, q = to_frame(position, quat)
    return torch.cat([p, rotation_6d(q), score[..., None]], -1)


def reach_features(p_goal: torch.Tensor, quats: torch.Tensor, score: float, to_frame) -> torch.Tensor:
    """S_reach (N, K, 10): p_goal with the K fixed uniform orientations and score ``score`` (0.1)."""
    n, k = p_goal.shape[0], quats.shape[0]
    position = p_goal[:, None].expand(n, k, 3)
    quat = quats[None].expand(n, k, 4)
    return grasp_features(position, quat, torch.full((n, k), score, device=p_goal.device), to_frame)


def gaze_success(camera_pose: torch.Tensor, target: torch.Tensor, max_distance: float, max_angle_deg: float) -> torch.Tensor:
    """GazeSR (N,) float: 1 where the camera (pose (N, 7) xyz + quat xyzw, looking along its local
    -Z as Newton's cameras do) is within ``max_distance`` [m] of ``target`` (N, 3) and its optical
    axis within ``max_angle_deg`` of the camera-to-target ray, else 0."""
    to_target = target - camera_pose[:, :3]
    dist = torch.linalg.norm(to_target, dim=-1)
    minus_z = torch.tensor([0.0, 0.0, -1.0], dtype=camera_pose.dtype, device=camera_pose.device).expand(camera_pose.shape[0], 3)
    axis = quat_rotate(camera_pose[:, 3:], minus_z)
    cos = (axis * to_target).sum(-1) / dist.clamp_min(1e-9)
    return ((dist <= max_distance) & (cos >= math.cos(math.radians(max_angle_deg)))).float()
