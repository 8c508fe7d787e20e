"""Scripted policies for sanity checks (no learning): drive the base to face the target."""

from __future__ import annotations


import torch

__all__ = ["approach_actions"]


def approach_actions(env, *, standoff: float = 0.85, gain: float = 1.5, aligned: float = 0.3) -> torch.Tensor:
    """(N, A) actions that turn the base toward ``p_goal`` and drive to ``standoff`` [m] from it.

    The base drives only while the heading error is below ``aligned`` [rad], so it turns first.

    The arm holds its pose (zero residual) and the gripper stays open, so the gripper camera
    ends up looking ahead and down at the target: the view a policy sees just before a grasp.
    """
    pose = env.base_pose()
    delta = env.p_goal[:, :2] - pose[:, :2]
    c, s = torch.cos(pose[:, 2]), torch.sin(pose[:, 2])
    dx = c * delta[:, 0] + s * delta[:, 1]  # target in the base frame
    dy = -s * delta[:, 0] + c * delta[:, 1]
    heading_error = torch.atan2(dy, dx)
    distance = torch.sqrt(dx * dx + dy * dy)
    actions = torch.zeros((env.num_envs, env.num_actions), device=env.device)
    facing = (heading_error.abs() < aligned).float()
    actions[:, 0] = (gain * (distance - standoff) * facing).clamp(-1.0, 1.0)
    actions[:, 2] = (2.0 * gain * heading_error).clamp(-1.0, 1.0)
    actions[:, -1] = -1.0
    return actions
