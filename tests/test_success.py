"""The pose-set error kernels behind GraspSR, the fused-grasp success and the grasp-call diagnosis:
hand-made poses at the tolerance boundaries and a float64 numpy reference on random inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest
import warp as wp

from gamma_newton.perception.match_kernels import fused_grasp_errors, ground_truth_errors, init_errors

from conftest import TEST_DEVICE as DEVICE  # noqa: E402
from fusion_reference import quat_mul, rotation_angle  # noqa: E402


def _axis_angle(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.concatenate([axis * math.sin(angle / 2), [math.cos(angle / 2)]])


def _rotate(q, v):
    u, w = q[:3], q[3]
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


def _errors(n):
    errors = [wp.zeros(n, dtype=wp.float32, device=DEVICE) for _ in range(4)]
    wp.launch(init_errors, dim=n, inputs=errors, device=DEVICE)
    return errors


def _gt_errors(gt_p, gt_q, type_start, slot_type, target, obj_pose, grip, mask, dist=0.10, angle_deg=10.0, chunks=3):
    """(4, N) min_distance, angle_within, min_angle, distance_within of the ground-truth kernel, with
    ``chunks`` threads per world (3: fewer than most worlds' grasps, so each thread takes several)."""
    n = len(grip)
    k = slot_type.shape[1]
    object_body = np.arange(n * k, dtype=np.int32).reshape(n, k)
    body_q = np.tile(np.array([0, 0, 0, 0, 0, 0, 1], np.float32), (n * k, 1))
    for w in range(n):
        body_q[object_body[w, target[w]]] = obj_pose[w]
    errors = _errors(n)
    i32 = lambda a: wp.array(np.asarray(a, np.int32), dtype=wp.int32, device=DEVICE)  # noqa: E731
    wp.launch(ground_truth_errors, dim=(n, chunks),
              inputs=[wp.array(np.asarray(gt_p, np.float32), dtype=wp.vec3, device=DEVICE),
                      wp.array(np.asarray(gt_q, np.float32), dtype=wp.quat, device=DEVICE), i32(type_start),
                      i32(slot_type), i32(target), i32(object_body), wp.array(body_q, dtype=wp.transform, device=DEVICE),
                      wp.array(np.asarray(grip, np.float32), dtype=wp.transform, device=DEVICE), i32(mask), dist,
                      math.radians(angle_deg), 1, chunks],
              outputs=errors, device=DEVICE)
    return np.stack([e.numpy() for e in errors])


def _run(*args, dist=0.10, angle_deg=10.0):
    """GraspSR per world: a ground-truth grasp within ``dist`` and ``angle_deg`` of the gripper."""
    return (_gt_errors(*args, dist=dist, angle_deg=angle_deg)[1] <= math.radians(angle_deg)).astype(float)


def _reference_errors(grip, poses, dist, angle):
    """float64 reference of the four errors of one gripper pose against poses [(p, q), ...]."""
    inf = math.inf
    out = [inf, inf, inf, inf]
    for p, q in poses:
        d = float(np.linalg.norm(grip[:3] - p))
        a = rotation_angle(grip[3:], q, True)
        out[0], out[2] = min(out[0], d), min(out[2], a)
        if d <= dist:
            out[1] = min(out[1], a)
        if a <= angle:
            out[3] = min(out[3], d)
    return out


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
    # an empty mask means every world
    np.testing.assert_array_equal(_run(gt_p, gt_q, [0, 1], np.zeros((n, 1), int), np.zeros(n, int),
                                       np.tile(obj_pose, (n, 1)), poses, np.zeros(0)), got)
    np.testing.assert_array_equal(got, [1, 0, 1, 0, 1, 1, 0])


@pytest.mark.parametrize("chunks", [1, 3, 64])  # one thread per world, several grasps per thread, more threads than grasps
def test_matches_numpy_reference_and_respects_mask(chunks):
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
    got = _gt_errors(gt_p, gt_q, type_start, slot_type, target, obj_pose, grip, mask, chunks=chunks)
    expected = np.full((4, n), np.inf)
    for w in range(n):
        if not mask[w]:
            continue
        t = slot_type[w, target[w]]
        poses = [(obj_pose[w, :3] + _rotate(obj_q[w], gt_p[g]), quat_mul(obj_q[w], gt_q[g]))
                 for g in range(type_start[t], type_start[t + 1])]
        expected[:, w] = _reference_errors(grip[w], poses, 0.10, math.radians(10))
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-3)  # float32 acos near 1: ~5e-4 rad
    hit = expected[1] <= math.radians(10)
    assert 0 < hit.sum() < mask.sum()  # both outcomes occur
    assert np.isfinite(expected[3]).any() and np.isinf(expected[1]).any()  # the conditional errors both ways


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


def test_fused_grasp_errors_match_numpy_reference_on_random_sets():
    """Random fused sets (valid flags mixed) and grippers near one of their grasps; masked worlds read +inf."""
    rng = np.random.default_rng(1)
    n, slots = 24, 40
    pos = rng.uniform(-0.1, 0.1, (n, slots, 3))
    quat = rng.normal(size=(n, slots, 4))
    quat /= np.linalg.norm(quat, axis=-1, keepdims=True)
    valid = (rng.random((n, slots)) < 0.5).astype(np.int32)
    valid[0] = 0  # a world without valid grasps
    grip = []
    for w in range(n):
        s = rng.integers(slots)
        q = quat_mul(quat[w, s], _axis_angle(rng.normal(size=3), abs(rng.normal(0, math.radians(12)))))
        grip.append(np.concatenate([pos[w, s] + rng.normal(0, 0.05, 3), q]))
    grip = np.array(grip)
    mask = (rng.random(n) < 0.8).astype(np.int32)
    errors = _errors(n)
    wp.launch(fused_grasp_errors, dim=(n, slots),
              inputs=[wp.array(grip.astype(np.float32), dtype=wp.transform, device=DEVICE),
                      wp.array(pos.astype(np.float32), dtype=wp.vec3, device=DEVICE),
                      wp.array(quat.astype(np.float32), dtype=wp.quat, device=DEVICE),
                      wp.array(valid, dtype=wp.int32, device=DEVICE), wp.array(mask, dtype=wp.int32, device=DEVICE),
                      0.10, math.radians(10.0), 1],
              outputs=errors, device=DEVICE)
    got = np.stack([e.numpy() for e in errors])
    expected = np.full((4, n), np.inf)
    for w in range(n):
        if mask[w]:
            poses = [(pos[w, s], quat[w, s]) for s in range(slots) if valid[w, s]]
            expected[:, w] = _reference_errors(grip[w], poses, 0.10, math.radians(10.0))
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-3)  # float32 acos near 1: ~5e-4 rad
    assert np.isinf(got[:, 0]).all()
    hit = got[1] <= math.radians(10.0)
    assert 0 < hit.sum() < mask.sum()


def test_fused_grasp_precision_counts_the_fused_grasps_on_the_ground_truth():
    """Random fused sets near a moved, turned target: the count of valid fused grasps within
    10 cm / 10 deg of a ground-truth grasp equals a float64 reference; masked worlds count 0."""
    from gamma_newton.perception.match_kernels import fused_grasp_precision

    rng = np.random.default_rng(2)
    n, slots, counts = 12, 30, [40, 25]
    type_start = np.concatenate([[0], np.cumsum(counts)])
    gt_p = rng.uniform(-0.06, 0.06, (type_start[-1], 3))
    gt_q = rng.normal(size=(type_start[-1], 4))
    gt_q /= np.linalg.norm(gt_q, axis=1, keepdims=True)
    slot_type = rng.integers(0, 2, (n, 2))
    target = rng.integers(0, 2, n)
    obj_q = rng.normal(size=(n, 4))
    obj_q /= np.linalg.norm(obj_q, axis=1, keepdims=True)
    obj_pose = np.concatenate([rng.uniform(-1, 1, (n, 3)), obj_q], 1)
    pos, quat = np.zeros((n, slots, 3)), np.zeros((n, slots, 4))
    for w in range(n):
        t = slot_type[w, target[w]]
        for s in range(slots):
            g = rng.integers(type_start[t], type_start[t + 1])
            pos[w, s] = obj_pose[w, :3] + _rotate(obj_q[w], gt_p[g]) + rng.normal(0, 0.05, 3)
            quat[w, s] = quat_mul(quat_mul(obj_q[w], gt_q[g]), _axis_angle(rng.normal(size=3), abs(rng.normal(0, math.radians(10)))))
    valid = (rng.random((n, slots)) < 0.6).astype(np.int32)
    mask = (rng.random(n) < 0.8).astype(np.int32)
    k = 2
    object_body = np.arange(n * k, dtype=np.int32).reshape(n, k)
    body_q = np.tile(np.array([0, 0, 0, 0, 0, 0, 1], np.float32), (n * k, 1))
    for w in range(n):
        body_q[object_body[w, target[w]]] = obj_pose[w]
    i32 = lambda a: wp.array(np.asarray(a, np.int32), dtype=wp.int32, device=DEVICE)  # noqa: E731
    matched = wp.zeros(n, dtype=wp.int32, device=DEVICE)
    wp.launch(fused_grasp_precision, dim=(n, slots),
              inputs=[wp.array(gt_p.astype(np.float32), dtype=wp.vec3, device=DEVICE),
                      wp.array(gt_q.astype(np.float32), dtype=wp.quat, device=DEVICE), i32(type_start), i32(slot_type),
                      i32(target), i32(object_body), wp.array(body_q, dtype=wp.transform, device=DEVICE),
                      wp.array(pos.astype(np.float32), dtype=wp.vec3, device=DEVICE),
                      wp.array(quat.astype(np.float32), dtype=wp.quat, device=DEVICE), i32(valid), i32(mask),
                      0.10, math.radians(10.0), 1],
              outputs=[matched], device=DEVICE)
    expected = np.zeros(n, int)
    for w in range(n):
        if not mask[w]:
            continue
        t = slot_type[w, target[w]]
        truth = [(obj_pose[w, :3] + _rotate(obj_q[w], gt_p[g]), quat_mul(obj_q[w], gt_q[g]))
                 for g in range(type_start[t], type_start[t + 1])]
        for s in range(slots):
            if valid[w, s] and any(np.linalg.norm(pos[w, s] - p) <= 0.10 and rotation_angle(quat[w, s], q, True) <= math.radians(10.0)
                                   for p, q in truth):
                expected[w] += 1
    np.testing.assert_array_equal(matched.numpy(), expected)
    assert 0 < expected[mask > 0].sum() < valid[mask > 0].sum()  # some match, some do not
