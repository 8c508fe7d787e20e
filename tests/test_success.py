"""The GraspSR kernel: hand-made poses at the tolerance boundaries and a numpy reference."""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from gamma_newton.mdp.success_kernels import grasp_matches_ground_truth

from conftest import TEST_DEVICE as DEVICE  # noqa: E402
from fusion_reference import quat_mul, rotation_angle  # noqa: E402


def _axis_angle(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.concatenate([axis * math.sin(angle / 2), [math.cos(angle / 2)]])


def _rotate(q, v):
    u, w = q[:3], q[3]
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


def _run(gt_p, gt_q, type_start, slot_type, target, obj_pose, grip, mask, dist=0.10, angle_deg=10.0):
    n = len(grip)
    k = slot_type.shape[1]
    object_body = np.arange(n * k, dtype=np.int32).reshape(n, k)
    body_q = np.tile(np.array([0, 0, 0, 0, 0, 0, 1], np.float32), (n * k, 1))
    for w in range(n):
        body_q[object_body[w, target[w]]] = obj_pose[w]
    out = wp.zeros(n, dtype=wp.float32, device=DEVICE)
    f = lambda a, t: wp.array(np.asarray(a, dtype=np.float32 if t not in (wp.int32, wp.bool) else None), dtype=t, device=DEVICE)  # noqa: E731
    wp.launch(grasp_matches_ground_truth, dim=n,
              inputs=[f(gt_p, wp.vec3), f(gt_q, wp.quat), wp.array(np.asarray(type_start, np.int32), dtype=wp.int32, device=DEVICE),
                      wp.array(slot_type.astype(np.int32), dtype=wp.int32, device=DEVICE),
                      wp.array(np.asarray(target, np.int32), dtype=wp.int32, device=DEVICE),
                      wp.array(object_body, dtype=wp.int32, device=DEVICE), wp.array(body_q, dtype=wp.transform, device=DEVICE),
                      wp.array(np.asarray(grip, np.float32), dtype=wp.transform, device=DEVICE),
                      wp.array(np.asarray(mask, bool), dtype=wp.bool, device=DEVICE), dist, math.radians(angle_deg), 1],
              outputs=[out], device=DEVICE)
    return out.numpy()


def test_boundaries_and_sign():
    """One ground-truth grasp at the object origin; the object moved and turned; gripper poses
    9.9 vs 10.1 cm away, 9.9 vs 10.1 deg turned, -q, and the half turn about the approach axis."""
    obj_q = _axis_angle([0.3, 1.0, 0.2], 0.7)
    obj_pose = np.concatenate([[0.5, -0.2, 0.8], obj_q])
    gt_p, gt_q = np.zeros((1, 3)), np.array([[0.0, 0.0, 0.0, 1.0]])
    world_q = quat_mul(obj_q, gt_q[0])
    offset = _rotate(obj_q, np.array([0.0, 0.0, 1.0]))
    poses = []
    for d, ang, sign, flip in [(0.099, 0, 1, False), (0.101, 0, 1, False), (0.0, 9.9, 1, False), (0.0, 10.1, 1, False),
                               (0.05, 5.0, -1, False), (0.0, 0.0, 1, True), (0.0, 10.1, 1, True)]:
        q = quat_mul(world_q, _axis_angle([0.0, 1.0, 0.0], math.radians(ang)))
        if flip:
            q = quat_mul(q, np.array([1.0, 0.0, 0.0, 0.0]))
        poses.append(np.concatenate([obj_pose[:3] + d * offset, sign * q]))
    n = len(poses)
    got = _run(gt_p, gt_q, [0, 1], np.zeros((n, 1), int), np.zeros(n, int), np.tile(obj_pose, (n, 1)), poses, np.ones(n))
    np.testing.assert_array_equal(got, [1, 0, 1, 0, 1, 1, 0])


def test_matches_numpy_reference_and_respects_mask():
    rng = np.random.default_rng(0)
    n, types = 40, 3
    counts = [50, 80, 30]
    type_start = np.concatenate([[0], np.cumsum(counts)])
    gt_p = rng.uniform(-0.08, 0.08, (type_start[-1], 3))
    gt_q = rng.normal(size=(type_start[-1], 4))
    gt_q /= np.linalg.norm(gt_q, axis=1, keepdims=True)
    slot_type = rng.integers(0, types, (n, 2))
    target = rng.integers(0, 2, n)
    obj_q = rng.normal(size=(n, 4))
    obj_q /= np.linalg.norm(obj_q, axis=1, keepdims=True)
    obj_pose = np.concatenate([rng.uniform(-1, 1, (n, 3)), obj_q], 1)
    grip = []
    for w in range(n):
        t = slot_type[w, target[w]]
        g = rng.integers(type_start[t], type_start[t + 1])
        p = obj_pose[w, :3] + _rotate(obj_q[w], gt_p[g]) + rng.normal(0, 0.06, 3)
        q = quat_mul(quat_mul(obj_q[w], gt_q[g]), _axis_angle(rng.normal(size=3), abs(rng.normal(0, math.radians(10)))))
        grip.append(np.concatenate([p, q]))
    grip = np.array(grip)
    mask = rng.random(n) < 0.8
    got = _run(gt_p, gt_q, type_start, slot_type, target, obj_pose, grip, mask)
    expected = np.zeros(n)
    for w in range(n):
        if not mask[w]:
            continue
        t = slot_type[w, target[w]]
        for g in range(type_start[t], type_start[t + 1]):
            p = obj_pose[w, :3] + _rotate(obj_q[w], gt_p[g])
            q = quat_mul(obj_q[w], gt_q[g])
            if np.linalg.norm(grip[w, :3] - p) <= 0.10 and rotation_angle(grip[w, 3:], q, True) <= math.radians(10):
                expected[w] = 1
                break
    np.testing.assert_array_equal(got, expected)
    assert 0 < expected.sum() < mask.sum()  # both outcomes occur


def test_gaze_success_boundaries():
    """Camera 14.9 / 15.1 cm from the target; optical axis 9.9 / 10.1 deg off the ray; q and -q."""
    import torch

    from gamma_newton.mdp.observations import gaze_success

    cam_q = _axis_angle([0.2, -0.5, 1.0], 1.1)  # some camera orientation
    axis = _rotate(cam_q, np.array([0.0, 0.0, -1.0]))
    side = np.cross(axis, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    cases, expected = [], []
    for dist, ang, sign, ok in [(0.149, 0.0, 1, 1), (0.151, 0.0, 1, 0), (0.1, 9.9, 1, 1), (0.1, 10.1, 1, 0), (0.1, 5.0, -1, 1)]:
        ray = math.cos(math.radians(ang)) * axis + math.sin(math.radians(ang)) * side
        cases.append((np.concatenate([[0.3, 0.1, 0.9], sign * cam_q]), np.array([0.3, 0.1, 0.9]) + dist * ray))
        expected.append(ok)
    pose = torch.tensor(np.array([c[0] for c in cases]), dtype=torch.float64)
    target = torch.tensor(np.array([c[1] for c in cases]), dtype=torch.float64)
    np.testing.assert_array_equal(gaze_success(pose, target, 0.15, 10.0).numpy(), expected)
