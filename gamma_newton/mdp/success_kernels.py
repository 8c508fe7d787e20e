"""Warp kernel of the GraspSR check at the end of an episode (no torch here)."""

from __future__ import annotations

import warp as wp

from gamma_newton.perception.fusion_kernels import rotation_angle

__all__ = ["grasp_matches_ground_truth"]


@wp.kernel(enable_backward=False)
def grasp_matches_ground_truth(
    gt_position: wp.array[wp.vec3],
    gt_quat: wp.array[wp.quat],
    type_start: wp.array[wp.int32],
    slot_type: wp.array2d[wp.int32],
    target_slot: wp.array[wp.int32],
    object_body: wp.array2d[wp.int32],
    body_q: wp.array[wp.transform],
    gripper: wp.array[wp.transform],
    world_mask: wp.array[wp.bool],
    max_distance: float,
    max_angle: float,
    symmetric: int,
    matched: wp.array[wp.float32],
):
    """GraspSR of world w: 1 when the gripper pose lies within ``max_distance`` [m] and ``max_angle``
    [rad] of some ground-truth grasp of the target (moved by the target's pose), else 0; only for
    worlds whose ``world_mask`` is set (others keep their value). Launch dim: worlds.

    Ground truth is packed per object type as in the oracle predictor: grasps
    ``type_start[t] .. type_start[t + 1]`` in the object frame."""
    w = wp.tid()
    if not world_mask[w]:
        return
    slot = target_slot[w]
    t = slot_type[w, slot]
    pose = body_q[object_body[w, slot]]
    grip = gripper[w]
    p_grip = wp.transform_get_translation(grip)
    q_grip = wp.transform_get_rotation(grip)
    # Compare in the object frame: one transform of the gripper instead of one per grasp.
    inv = wp.transform_inverse(pose)
    p_local = wp.transform_point(inv, p_grip)
    q_local = wp.transform_get_rotation(inv) * q_grip
    hit = float(0.0)
    for g in range(type_start[t], type_start[t + 1]):
        if wp.length(gt_position[g] - p_local) <= max_distance:
            if rotation_angle(gt_quat[g], q_local, symmetric) <= max_angle:
                hit = 1.0
                break
    matched[w] = hit
