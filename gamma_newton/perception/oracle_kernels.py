"""Warp kernel of the oracle grasp predictor (no torch here)."""

from __future__ import annotations

import warp as wp

__all__ = ["advance_seed", "oracle_grasps"]


@wp.func
def _random_unit(rng: wp.uint32) -> wp.vec3:
    return wp.normalize(wp.vec3(wp.randn(rng), wp.randn(rng), wp.randn(rng)) + wp.vec3(1.0e-9, 0.0, 0.0))


@wp.kernel(enable_backward=False)
def oracle_grasps(
    gt_position: wp.array[wp.vec3],
    gt_quat: wp.array[wp.quat],
    gt_width: wp.array[wp.float32],
    gt_score: wp.array[wp.float32],
    type_start: wp.array[wp.int32],
    slot_type: wp.array2d[wp.int32],
    target_slot: wp.array[wp.int32],
    object_body: wp.array2d[wp.int32],
    body_q: wp.array[wp.transform],
    camera_transforms: wp.array[wp.transform],
    centers: wp.array[wp.vec3],
    seed: wp.array[wp.int32],
    facing_cos: float,
    position_noise: float,
    rotation_noise: float,
    outlier_fraction: float,
    outlier_radius: float,
    max_tries: int,
    out_position: wp.array2d[wp.vec3],
    out_quat: wp.array2d[wp.quat],
    out_width: wp.array2d[wp.float32],
    out_score: wp.array2d[wp.float32],
):
    """Sample ground-truth grasps of each world's target that face its camera. Launch dim (N, M).

    Ground truth is packed per object type: grasps ``type_start[t] .. type_start[t+1]`` in the object
    frame. A grasp faces the camera when its approach axis (+x) points away from the camera:
    ``dot(approach, unit(p - camera)) >= facing_cos``. Each slot draws up to ``max_tries`` grasps
    uniformly and keeps the first facing one (else the slot stays empty, score 0); then adds
    Gaussian position noise [m] and a rotation about a random axis by a Gaussian angle [rad]. With
    probability ``outlier_fraction`` the slot is an outlier instead: uniform in the ball of
    ``outlier_radius`` around ``centers[w]``, uniform orientation, random width and score.
    """
    w, m = wp.tid()
    rng = wp.rand_init(seed[0], w * out_score.shape[1] + m)
    out_position[w, m] = wp.vec3(0.0)
    out_quat[w, m] = wp.quat_identity()
    out_width[w, m] = 0.0
    out_score[w, m] = 0.0
    if wp.randf(rng) < outlier_fraction:
        r = outlier_radius * wp.pow(wp.randf(rng), 1.0 / 3.0)
        out_position[w, m] = centers[w] + r * _random_unit(rng)
        q = wp.quat(wp.randn(rng), wp.randn(rng), wp.randn(rng), wp.randn(rng))
        out_quat[w, m] = wp.normalize(q)
        out_width[w, m] = wp.randf(rng, 0.01, 0.08)
        out_score[w, m] = wp.randf(rng, 0.05, 1.0)
        return
    t = slot_type[w, target_slot[w]]
    start = type_start[t]
    count = type_start[t + 1] - start
    if count <= 0:
        return
    obj = body_q[object_body[w, target_slot[w]]]
    camera = wp.transform_get_translation(camera_transforms[w])
    for _ in range(max_tries):
        g = start + wp.min(int(wp.randf(rng) * float(count)), count - 1)
        p = wp.transform_point(obj, gt_position[g])
        q = wp.mul(wp.transform_get_rotation(obj), gt_quat[g])
        approach = wp.quat_rotate(q, wp.vec3(1.0, 0.0, 0.0))
        if wp.dot(approach, wp.normalize(p - camera)) >= facing_cos:
            if position_noise > 0.0:
                p = p + position_noise * wp.vec3(wp.randn(rng), wp.randn(rng), wp.randn(rng))
            if rotation_noise > 0.0:
                q = wp.mul(wp.quat_from_axis_angle(_random_unit(rng), rotation_noise * wp.randn(rng)), q)
            out_position[w, m] = p
            out_quat[w, m] = wp.normalize(q)
            out_width[w, m] = gt_width[g]
            out_score[w, m] = gt_score[g]
            return


@wp.kernel(enable_backward=False)
def advance_seed(seed: wp.array[wp.int32]):
    """Next RNG seed on the device, so repeated (graph-replayed) calls draw fresh samples."""
    seed[0] = seed[0] + 1  # rand_init hashes (seed, offset): consecutive seeds give independent streams
