"""Quaternion and rotation math on torch tensors (xyzw, the order of Warp and Newton), the bottom
layer every package takes its frame math from."""

from __future__ import annotations

import math

import torch

__all__ = ["matrix_from_quat", "quat_conjugate", "quat_multiply", "quat_rotate", "rotation_6d", "uniform_quaternions"]


def quat_multiply(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Hamilton product of xyzw quaternions (..., 4)."""
    ax, ay, az, aw = a.unbind(-1)
    bx, by, bz, bw = b.unbind(-1)
    return torch.stack([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                        aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz], -1)


def quat_conjugate(q: torch.Tensor) -> torch.Tensor:
    return torch.cat([-q[..., :3], q[..., 3:]], -1)


def quat_rotate(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rotate vectors v (..., 3) by unit xyzw quaternions q (..., 4)."""
    u, w = q[..., :3], q[..., 3:]
    return v + 2.0 * torch.cross(u, torch.cross(u, v, dim=-1) + w * v, dim=-1)


def matrix_from_quat(q: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) rotation matrices of unit xyzw quaternions (..., 4); columns are the frame's axes."""
    x, y, z, w = q.unbind(-1)
    return torch.stack([
        torch.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        torch.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        torch.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def rotation_6d(q: torch.Tensor) -> torch.Tensor:
    """(..., 6): the first two columns of the rotation matrix (Zhou et al. 2019), x axis then y axis."""
    m = matrix_from_quat(q)
    return torch.cat([m[..., :, 0], m[..., :, 1]], -1)


def uniform_quaternions(count: int, *, seed: int, device: str) -> torch.Tensor:
    """(count, 4) xyzw rotations uniform on SO(3) (Shoemake's method), fixed by ``seed``."""
    g = torch.Generator().manual_seed(seed)
    u1, u2, u3 = torch.rand((3, count), generator=g, dtype=torch.float64)
    a, b = torch.sqrt(1 - u1), torch.sqrt(u1)
    q = torch.stack([a * torch.sin(2 * math.pi * u2), a * torch.cos(2 * math.pi * u2),
                     b * torch.sin(2 * math.pi * u3), b * torch.cos(2 * math.pi * u3)], -1)
    return q.float().to(device)
