"""Observation features: the grasp set S_grasp / S_reach, the state vector's named terms and the gaze
test (quaternion math: ``gamma_newton.utils.quaternions``).

The state vector is the concatenation of the terms that ``task.state`` lists, in its order; each term
is ``term(ctx) -> (N, k)`` on a :class:`StateContext` of the step, registered in :data:`STATE_TERMS`.
The policy metadata's ``state_layout`` (``name[k]`` each) is written from the same list."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import torch

from gamma_newton.utils.quaternions import matrix_from_quat, quat_rotate, rotation_6d

__all__ = ["STATE_TERMS", "StateContext", "check_state_terms", "gaze_success", "grasp_features", "reach_features",
           "state_layout", "state_observation"]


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


@dataclass
class StateContext:
    """What the state terms of one step may read; tensors (N, ...) on the env's device."""

    sim: Any
    """The simulation (:class:`~gamma_newton.envs.mm_env.MobileManipEnv`)."""
    gripper_position: torch.Tensor
    """(N, 3) grasp point in the observation frame (``task.grasp_frame``) [m]."""
    gripper_quat: torch.Tensor
    """(N, 4) grasp frame's orientation in the observation frame (xyzw)."""
    goal_position: torch.Tensor
    """(N, 3) p_goal in the observation frame [m]."""
    previous_actions: torch.Tensor
    """(N, A) the actions of the step before (0 after a reset)."""
    max_episode_length: int
    """t_max [policy steps]."""


def _base_velocity_body(ctx: StateContext) -> torch.Tensor:
    vel = ctx.sim.base_velocity()
    yaw = ctx.sim.base_pose()[:, 2]
    c, s = torch.cos(yaw), torch.sin(yaw)
    return torch.stack([c * vel[:, 0] + s * vel[:, 1], -s * vel[:, 0] + c * vel[:, 1], vel[:, 2]], -1)


STATE_TERMS: dict[str, Callable[[StateContext], torch.Tensor]] = {
    "arm_q": lambda ctx: ctx.sim.arm_q(),
    "gripper_q": lambda ctx: ctx.sim.gripper_q()[:, None],
    "base_velocity_body": _base_velocity_body,  # vx, vy [m/s] in the trunk's heading frame, yaw rate [rad/s]
    "goal_in_frame": lambda ctx: ctx.goal_position,
    "gripper_position_in_frame": lambda ctx: ctx.gripper_position,
    # x and y axes of the grasp frame (the first two columns of its rotation matrix)
    "gripper_rotation_6d": lambda ctx: matrix_from_quat(ctx.gripper_quat)[..., :2].transpose(-1, -2).reshape(-1, 6),
    "previous_actions": lambda ctx: ctx.previous_actions,
    "episode_progress": lambda ctx: (ctx.sim.episode_length_buf.float() / float(ctx.max_episode_length))[:, None],
}
"""State terms by name; each is ``term(ctx) -> (N, k)``. A new term is one function here and its name
in ``task.state``."""


def check_state_terms(names) -> list[str]:
    """``task.state`` as a list, or ValueError naming an unknown or repeated term and the known ones."""
    names = list(names)
    if not names:
        raise ValueError(f"task.state is empty; known state terms: {', '.join(STATE_TERMS)}")
    for name in names:
        if name not in STATE_TERMS:
            raise ValueError(f"unknown state term {name!r} in task.state; known: {', '.join(STATE_TERMS)}")
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ValueError(f"task.state lists {repeated[0]!r} twice")
    return names


def state_observation(names: list[str], ctx: StateContext) -> tuple[torch.Tensor, list[int]]:
    """The state vector (N, D) of the terms ``names`` in order, and each term's width."""
    parts = [STATE_TERMS[name](ctx) for name in names]
    return torch.cat(parts, dim=-1), [int(part.shape[-1]) for part in parts]


def state_layout(names: list[str], widths: list[int]) -> list[str]:
    """``name[k]`` per term: the policy metadata's ``state_layout``."""
    return [f"{name}[{width}]" for name, width in zip(names, widths)]
