"""Grasp-pose matching: the tolerance test behind GraspSR, precision and coverage.

Two grasps match when their positions are within ``max_distance`` [m] and the rotation between
their frames is within ``max_angle`` [rad]. q and -q are the same rotation. With ``symmetric``
(default) a grasp also equals itself turned half a turn about its approach axis (x): a two-finger
gripper closes the same way with its fingers swapped, and the ground truth stores one of the two
(docs/PERCEPTION.md). The paper's GraspSR tolerance is 0.10 m and 10 deg; the perception issue's
strict one is 0.02 m and 20 deg.
"""

from __future__ import annotations

import math

import torch

__all__ = ["coverage", "grasps_in_world", "match_matrix", "nearest_ground_truth", "precision", "rotation_angle"]


def rotation_angle(q_a: torch.Tensor, q_b: torch.Tensor) -> torch.Tensor:
    """Angle [rad] of the rotation between unit quaternions (..., 4) xyzw and (..., 4), broadcast.

    From the relative rotation r = conj(q_b) q_a as ``2 atan2(|r_xyz|, |r_w|)`` in float64: exact
    for q vs -q and accurate for tiny angles, where ``2 acos |<q_a, q_b>|`` loses all precision.
    """
    a, b = q_a.double(), q_b.double()
    a, b = torch.broadcast_tensors(a, b)
    bx, by, bz, bw = -b[..., 0], -b[..., 1], -b[..., 2], b[..., 3]  # conjugate of b
    ax, ay, az, aw = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    rx = bw * ax + bx * aw + by * az - bz * ay
    ry = bw * ay - bx * az + by * aw + bz * ax
    rz = bw * az + bx * ay - by * ax + bz * aw
    rw = bw * aw - bx * ax - by * ay - bz * az
    return 2.0 * torch.atan2(torch.sqrt(rx * rx + ry * ry + rz * rz), rw.abs())


def _half_turn_about_x(q: torch.Tensor) -> torch.Tensor:
    """q * (180 deg about x): (..., 4) xyzw."""
    x, y, z, w = q.unbind(-1)
    # (x, y, z, w) * (1, 0, 0, 0)
    return torch.stack([w, z, -y, -x], dim=-1)


def _pair_errors(pred_position, pred_quat, gt_position, gt_quat, symmetric: bool) -> tuple[torch.Tensor, torch.Tensor]:
    """(P, G) position distance [m] and rotation angle [rad] of every prediction-ground truth pair;
    with ``symmetric`` the angle is the smaller one to the ground truth and to its half turn about x."""
    dist = torch.cdist(pred_position.double(), gt_position.double())
    angle = rotation_angle(pred_quat[:, None, :], gt_quat[None, :, :])
    if symmetric:
        angle = torch.minimum(angle, rotation_angle(pred_quat[:, None, :], _half_turn_about_x(gt_quat)[None, :, :]))
    return dist, angle


def match_matrix(
    pred_position: torch.Tensor,
    pred_quat: torch.Tensor,
    gt_position: torch.Tensor,
    gt_quat: torch.Tensor,
    *,
    max_distance: float,
    max_angle_deg: float,
    symmetric: bool = True,
) -> torch.Tensor:
    """(P, G) bool: prediction i matches ground truth j. Inputs (P, 3), (P, 4), (G, 3), (G, 4)."""
    dist, angle = _pair_errors(pred_position, pred_quat, gt_position, gt_quat, symmetric)
    return (dist <= max_distance) & (angle <= math.radians(max_angle_deg))


def nearest_ground_truth(
    pred_position: torch.Tensor,
    pred_quat: torch.Tensor,
    gt_position: torch.Tensor,
    gt_quat: torch.Tensor,
    *,
    max_distance: float,
    symmetric: bool = True,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Per prediction (P,): distance [m] to the nearest ground-truth position, the smallest rotation
    angle [deg] to a ground truth within ``max_distance`` (NaN where none is) and that ground truth's
    index (-1 where none is). Inputs as :func:`match_matrix`."""
    dist, angle = _pair_errors(pred_position, pred_quat, gt_position, gt_quat, symmetric)
    angle = torch.where(dist <= max_distance, torch.rad2deg(angle), torch.full_like(angle, math.inf))
    nearest = dist.min(dim=1).values if dist.shape[1] else torch.full((dist.shape[0],), math.inf, dtype=dist.dtype)
    if angle.shape[1] == 0:
        return nearest, torch.full_like(nearest, math.nan), torch.full((len(nearest),), -1, dtype=torch.long)
    best, index = angle.min(dim=1)
    none = torch.isinf(best)
    return nearest, torch.where(none, torch.full_like(best, math.nan), best), torch.where(none, -1, index)


def precision(matches: torch.Tensor) -> float:
    """Share of predictions (rows) that match some ground truth; NaN without predictions."""
    if matches.shape[0] == 0:
        return float("nan")
    return float(matches.any(dim=1).double().mean())


def coverage(matches: torch.Tensor) -> float:
    """Share of ground-truth grasps (columns) matched by some prediction; NaN without ground truth."""
    if matches.shape[1] == 0:
        return float("nan")
    return float(matches.any(dim=0).double().mean())


def grasps_in_world(position: torch.Tensor, quat: torch.Tensor, pose: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Object-frame grasps (G, 3) [m] and (G, 4) xyzw moved by the object's ``pose`` (7,) xyz + quat xyzw."""
    from gamma_newton.utils.quaternions import quat_multiply, quat_rotate

    q = pose[3:].expand(len(position), 4)
    return quat_rotate(q, position) + pose[:3], quat_multiply(q, quat)
