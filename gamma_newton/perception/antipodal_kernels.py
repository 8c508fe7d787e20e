"""Warp kernel of the antipodal grasp predictor on RoI point clouds (no torch here)."""

from __future__ import annotations

import warp as wp

__all__ = ["antipodal_grasps"]


@wp.func
def _inside(p: wp.vec3, lo: wp.vec3, hi: wp.vec3) -> bool:
    return p[0] > lo[0] and p[0] < hi[0] and p[1] > lo[1] and p[1] < hi[1] and p[2] > lo[2] and p[2] < hi[2]


@wp.func
def _box_distance(p: wp.vec3, lo: wp.vec3, hi: wp.vec3) -> float:
    dx = wp.max(wp.max(lo[0] - p[0], p[0] - hi[0]), 0.0)
    dy = wp.max(wp.max(lo[1] - p[1], p[1] - hi[1]), 0.0)
    dz = wp.max(wp.max(lo[2] - p[2], p[2] - hi[2]), 0.0)
    return wp.sqrt(dx * dx + dy * dy + dz * dz)


@wp.kernel(enable_backward=False)
def antipodal_grasps(
    points: wp.array2d[wp.vec3],
    normals: wp.array2d[wp.vec3],
    counts: wp.array[wp.int32],
    camera_transforms: wp.array[wp.transform],
    num_angles: int,
    cone_half_angle: float,
    min_width: float,
    max_opening: float,
    clearance: float,
    approach_spread: float,
    finger_depth: float,
    finger_width: float,
    finger_thickness: float,
    palm_depth: float,
    palm_width: float,
    palm_height: float,
    tip_to_grasp: float,
    contact_offsets: wp.array[wp.float32],
    out_position: wp.array2d[wp.vec3],
    out_quat: wp.array2d[wp.quat],
    out_width: wp.array2d[wp.float32],
    out_score: wp.array2d[wp.float32],
):
    """Antipodal grasps from each world's RoI. Launch dim (N, S) anchors; slots s * A .. s * A + A - 1.

    A = ``num_angles`` and S = capacity / A. Anchor s is RoI point ``floor(s * count / S)``; its
    partner is the RoI point j with the largest friction margin among pairs whose width lies in
    [min_width, max_opening - 2 clearance] and whose two normals lie inside the friction cone
    (half angle ``cone_half_angle``) of the line l = unit(p_j - p_i): normals face outward, so
    -n_i and n_j must be within the cone of l. The margin of a pair is
    ``1 - max(angle(-n_i, l), angle(n_j, l)) / cone_half_angle``. The grasp point is the pair's
    midpoint and the closing axis y = l. The A approach directions x are perpendicular to y, spread
    evenly over [-approach_spread, approach_spread] [rad] about the camera's viewing direction
    (the observed side, where free space is known); z = x cross y. For each direction the
    ``contact_offsets`` d [m] are tried in order and the first collision-free one is kept: the grasp
    point is then ``midpoint - d x``, so the contacts sit d closer to the fingertips (how a low
    object is picked up without the fingertips reaching into the table; the ground truth uses the
    same offsets). A placement collides when an RoI point lies inside a finger pad (the gripper
    opened to width + 2 clearance) or the palm. Score
    ``(0.05 + 0.95 margin) (0.5 + 0.5 min(1, gap / 0.01 m))`` with gap the distance from the finger
    and palm boxes to the nearest RoI point outside the closing region. Empty slots have score 0.
    """
    w, s = wp.tid()
    capacity = out_score.shape[1]
    num_anchors = capacity // num_angles
    for a in range(num_angles):
        k = s * num_angles + a
        out_position[w, k] = wp.vec3(0.0)
        out_quat[w, k] = wp.quat_identity()
        out_width[w, k] = 0.0
        out_score[w, k] = 0.0
    count = counts[w]
    if count < 2:
        return
    i = (s * count) // num_anchors
    pi = points[w, i]
    ni = normals[w, i]
    if wp.length(ni) < 0.5:
        return
    cos_cone = wp.cos(cone_half_angle)
    widest = max_opening - 2.0 * clearance
    best = int(-1)
    best_margin = float(-1.0)
    for j in range(count):
        nj = normals[w, j]
        if wp.length(nj) < 0.5:
            continue
        d = points[w, j] - pi
        dist = wp.length(d)
        if dist < min_width or dist > widest:
            continue
        line = d / dist
        ci = -wp.dot(ni, line)
        cj = wp.dot(nj, line)
        if ci < cos_cone or cj < cos_cone:
            continue
        margin = 1.0 - wp.max(wp.acos(wp.min(ci, 1.0)), wp.acos(wp.min(cj, 1.0))) / cone_half_angle
        if margin > best_margin:
            best_margin = margin
            best = j
    if best < 0:
        return
    pj = points[w, best]
    width = wp.length(pj - pi)
    y = (pj - pi) / width
    center = 0.5 * (pi + pj)
    view = wp.normalize(center - wp.transform_get_translation(camera_transforms[w]))
    base = view - wp.dot(view, y) * y
    if wp.length(base) < 1.0e-6:
        base = wp.cross(y, wp.vec3(0.0, 0.0, 1.0))
        if wp.length(base) < 1.0e-6:
            base = wp.cross(y, wp.vec3(1.0, 0.0, 0.0))
    base = wp.normalize(base)
    side = wp.cross(y, base)
    half_open = 0.5 * width + clearance
    finger_lo_x = tip_to_grasp - finger_depth
    pad_lo_left = wp.vec3(finger_lo_x, -half_open - finger_thickness, -0.5 * finger_width)
    pad_hi_left = wp.vec3(tip_to_grasp, -half_open, 0.5 * finger_width)
    pad_lo_right = wp.vec3(finger_lo_x, half_open, -0.5 * finger_width)
    pad_hi_right = wp.vec3(tip_to_grasp, half_open + finger_thickness, 0.5 * finger_width)
    palm_lo = wp.vec3(finger_lo_x - palm_depth, -0.5 * palm_width, -0.5 * palm_height)
    palm_hi = wp.vec3(finger_lo_x, 0.5 * palm_width, 0.5 * palm_height)
    closing_lo = wp.vec3(finger_lo_x, -half_open, -0.5 * finger_width)
    closing_hi = wp.vec3(tip_to_grasp, half_open, 0.5 * finger_width)
    for a in range(num_angles):
        theta = float(0.0)
        if num_angles > 1:
            theta = -approach_spread + 2.0 * approach_spread * float(a) / float(num_angles - 1)
        x = wp.cos(theta) * base + wp.sin(theta) * side
        z = wp.cross(x, y)
        found = bool(False)
        offset = float(0.0)
        gap = float(1.0e9)
        for o in range(contact_offsets.shape[0]):
            offset = contact_offsets[o]
            hit = bool(False)
            gap = float(1.0e9)
            for j in range(count):
                q = points[w, j] - center
                local = wp.vec3(wp.dot(q, x) + offset, wp.dot(q, y), wp.dot(q, z))
                if _inside(local, pad_lo_left, pad_hi_left) or _inside(local, pad_lo_right, pad_hi_right) or _inside(
                    local, palm_lo, palm_hi
                ):
                    hit = True
                    break
                if not _inside(local, closing_lo, closing_hi):
                    gap = wp.min(gap, _box_distance(local, pad_lo_left, pad_hi_left))
                    gap = wp.min(gap, _box_distance(local, pad_lo_right, pad_hi_right))
                    gap = wp.min(gap, _box_distance(local, palm_lo, palm_hi))
            if not hit:
                found = True
                break
        if not found:
            continue
        k = s * num_angles + a
        out_position[w, k] = center - offset * x
        out_quat[w, k] = wp.normalize(wp.quat_from_matrix(wp.matrix_from_cols(x, y, z)))
        out_width[w, k] = width
        out_score[w, k] = (0.05 + 0.95 * best_margin) * (0.5 + 0.5 * wp.min(1.0, gap / 0.01))
