"""Warp kernels that compare one gripper pose per world with a set of grasp poses: the valid fused
grasps of a world, or the ground-truth grasps of its target. No torch here.

Both kernels fill, per world, four errors of the gripper against the set (m and rad; +inf where the
set has no member that qualifies):

- ``min_distance``: the distance to the nearest grasp by position;
- ``angle_within``: the smallest rotation angle among the grasps within ``max_distance``;
- ``min_angle``: the smallest rotation angle to any grasp;
- ``distance_within``: the smallest distance among the grasps within ``max_angle``.

A pose "matches" the set (GraspSR's test) when ``angle_within <= max_angle``. The other three tell
a miss by position (an aligned grasp exists, too far), by angle (a near grasp exists, misaligned) or
by both. The outputs must hold +inf before a launch (:func:`init_errors`).

:func:`fused_grasp_precision` counts the valid fused grasps of a world that match a ground-truth
grasp of its target: the fused set's precision at a grasp call.
"""

from __future__ import annotations

import warp as wp

from gamma_newton.perception.fusion_kernels import rotation_angle

__all__ = ["GROUND_TRUTH_CHUNKS", "fused_grasp_errors", "fused_grasp_precision", "ground_truth_errors", "init_errors"]


@wp.kernel(enable_backward=False)
def init_errors(min_distance: wp.array[wp.float32], angle_within: wp.array[wp.float32],
                min_angle: wp.array[wp.float32], distance_within: wp.array[wp.float32]):
    """Set the four error arrays (N,) to +inf. Launch dim: worlds."""
    w = wp.tid()
    min_distance[w] = wp.inf
    angle_within[w] = wp.inf
    min_angle[w] = wp.inf
    distance_within[w] = wp.inf


@wp.func
def _record_minima(w: int, min_d: float, angle_near: float, min_a: float, distance_aligned: float,
                   min_distance: wp.array[wp.float32], angle_within: wp.array[wp.float32],
                   min_angle: wp.array[wp.float32], distance_within: wp.array[wp.float32]):
    """Lower world w's four errors to the given candidates (+inf: none for that error)."""
    wp.atomic_min(min_distance, w, min_d)
    wp.atomic_min(min_angle, w, min_a)
    if angle_near < wp.inf:
        wp.atomic_min(angle_within, w, angle_near)
    if distance_aligned < wp.inf:
        wp.atomic_min(distance_within, w, distance_aligned)


@wp.func
def _record(w: int, d: float, a: float, max_distance: float, max_angle: float,
            min_distance: wp.array[wp.float32], angle_within: wp.array[wp.float32],
            min_angle: wp.array[wp.float32], distance_within: wp.array[wp.float32]):
    """One grasp at distance d and angle a: the four errors' candidates, as :func:`_record_minima`."""
    angle_near = float(wp.inf)
    if d <= max_distance:
        angle_near = a
    distance_aligned = float(wp.inf)
    if a <= max_angle:
        distance_aligned = d
    _record_minima(w, d, angle_near, a, distance_aligned, min_distance, angle_within, min_angle, distance_within)


@wp.func
def _in_target_frame(w: int, pose: wp.transform, target_slot: wp.array[wp.int32], object_body: wp.array2d[wp.int32],
                     body_q: wp.array[wp.transform]) -> wp.transform:
    """``pose`` (world) in the frame of world w's target object, where its ground truth lives."""
    return wp.transform_multiply(wp.transform_inverse(body_q[object_body[w, target_slot[w]]]), pose)


@wp.kernel(enable_backward=False)
def fused_grasp_errors(
    gripper: wp.array[wp.transform],
    position: wp.array2d[wp.vec3],
    quat: wp.array2d[wp.quat],
    valid: wp.array2d[wp.int32],
    world_mask: wp.array[wp.int32],
    max_distance: float,
    max_angle: float,
    symmetric: int,
    min_distance: wp.array[wp.float32],
    angle_within: wp.array[wp.float32],
    min_angle: wp.array[wp.float32],
    distance_within: wp.array[wp.float32],
):
    """Errors of gripper w (grasp frame, world) against the valid fused grasps of world w (slots
    (N, S), world frame). Only worlds with ``world_mask[w] != 0`` (an empty mask: all). Launch dim (N, S)."""
    w, s = wp.tid()
    if world_mask.shape[0] > 0:
        if world_mask[w] == 0:
            return
    if valid[w, s] == 0:
        return
    tf = gripper[w]
    d = wp.length(wp.transform_get_translation(tf) - position[w, s])
    a = rotation_angle(wp.transform_get_rotation(tf), quat[w, s], symmetric)
    _record(w, d, a, max_distance, max_angle, min_distance, angle_within, min_angle, distance_within)


GROUND_TRUTH_CHUNKS = 64
"""Threads per world of :func:`ground_truth_errors`: a target holds up to 12,000 ground-truth grasps,
which one thread per world would walk alone while the card idles (4096 worlds fill 1.5 % of an
H100's thread slots)."""


@wp.kernel(enable_backward=False)
def ground_truth_errors(
    gt_position: wp.array[wp.vec3],
    gt_quat: wp.array[wp.quat],
    type_start: wp.array[wp.int32],
    slot_type: wp.array2d[wp.int32],
    target_slot: wp.array[wp.int32],
    object_body: wp.array2d[wp.int32],
    body_q: wp.array[wp.transform],
    gripper: wp.array[wp.transform],
    world_mask: wp.array[wp.int32],
    max_distance: float,
    max_angle: float,
    symmetric: int,
    chunks: int,
    min_distance: wp.array[wp.float32],
    angle_within: wp.array[wp.float32],
    min_angle: wp.array[wp.float32],
    distance_within: wp.array[wp.float32],
):
    """Errors of gripper w (grasp frame, world) against the ground-truth grasps of its target: the
    object in slot ``target_slot[w]``, of type ``slot_type[w, slot]`` (grasps ``type_start[t] ..
    type_start[t + 1]``, object frame), at ``body_q[object_body[w, slot]]``. Only worlds with
    ``world_mask[w] != 0`` (an empty mask: all). Launch dim (worlds, ``chunks``), e.g.
    (N, :data:`GROUND_TRUTH_CHUNKS`): thread c of a world takes every chunks-th grasp from the c-th
    on, keeps its own minima and writes each with one atomic min."""
    w, c = wp.tid()
    if world_mask.shape[0] > 0:
        if world_mask[w] == 0:
            return
    # Compare in the object frame: one transform of the gripper instead of one per grasp.
    local = _in_target_frame(w, gripper[w], target_slot, object_body, body_q)
    p_local = wp.transform_get_translation(local)
    q_local = wp.transform_get_rotation(local)
    t = slot_type[w, target_slot[w]]
    best_distance = float(wp.inf)
    best_angle = float(wp.inf)
    best_angle_near = float(wp.inf)
    best_distance_aligned = float(wp.inf)
    for g in range(type_start[t] + c, type_start[t + 1], chunks):
        d = wp.length(gt_position[g] - p_local)
        a = rotation_angle(gt_quat[g], q_local, symmetric)
        best_distance = wp.min(best_distance, d)
        best_angle = wp.min(best_angle, a)
        if d <= max_distance:
            best_angle_near = wp.min(best_angle_near, a)
        if a <= max_angle:
            best_distance_aligned = wp.min(best_distance_aligned, d)
    if best_distance < wp.inf:  # this thread saw a grasp
        _record_minima(w, best_distance, best_angle_near, best_angle, best_distance_aligned,
                       min_distance, angle_within, min_angle, distance_within)


@wp.kernel(enable_backward=False)
def fused_grasp_precision(
    gt_position: wp.array[wp.vec3],
    gt_quat: wp.array[wp.quat],
    type_start: wp.array[wp.int32],
    slot_type: wp.array2d[wp.int32],
    target_slot: wp.array[wp.int32],
    object_body: wp.array2d[wp.int32],
    body_q: wp.array[wp.transform],
    position: wp.array2d[wp.vec3],
    quat: wp.array2d[wp.quat],
    valid: wp.array2d[wp.int32],
    world_mask: wp.array[wp.int32],
    max_distance: float,
    max_angle: float,
    symmetric: int,
    matched: wp.array[wp.int32],
):
    """Counts, per world, the valid fused grasps (slots (N, S), world frame) that lie within
    ``max_distance`` and ``max_angle`` of some ground-truth grasp of the target (the fused set's
    precision is ``matched / num_valid``). Only worlds with ``world_mask[w] != 0``; ``matched`` must
    hold 0 before. Launch dim (N, S)."""
    w, s = wp.tid()
    if world_mask[w] == 0 or valid[w, s] == 0:
        return
    local = _in_target_frame(w, wp.transformation(position[w, s], quat[w, s]), target_slot, object_body, body_q)
    p_local = wp.transform_get_translation(local)
    q_local = wp.transform_get_rotation(local)
    t = slot_type[w, target_slot[w]]
    for g in range(type_start[t], type_start[t + 1]):
        if wp.length(gt_position[g] - p_local) <= max_distance:
            if rotation_angle(gt_quat[g], q_local, symmetric) <= max_angle:
                wp.atomic_add(matched, w, 1)
                return
