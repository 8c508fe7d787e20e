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


CONTOUR_COSINE = 0.05
"""A normal within this cosine of perpendicular to its viewing ray is an occluding-contour normal
(``roi_kernels``: exactly perpendicular by construction); the rest come from depth differences."""


@wp.func
def _is_face_point(points: wp.array2d[wp.vec3], normals: wp.array2d[wp.vec3], w: int, j: int, eye: wp.vec3) -> bool:
    """RoI point j has a depth-difference normal (not a contour normal, not none)."""
    n = normals[w, j]
    if wp.length(n) < 0.5:
        return False
    return wp.abs(wp.dot(n, wp.normalize(points[w, j] - eye))) >= CONTOUR_COSINE


@wp.func
def _silhouette_inset(points: wp.array2d[wp.vec3], normals: wp.array2d[wp.vec3], w: int, count: int, c: int,
                      eye: wp.vec3) -> float:
    """How far the surface may reach past RoI point c across its contour normal [m]: the distance to
    its nearest RoI neighbour (the pixel spacing there) when c is a contour point, else 0."""
    n = normals[w, c]
    pc = points[w, c]
    if wp.length(n) < 0.5 or wp.abs(wp.dot(n, wp.normalize(pc - eye))) >= CONTOUR_COSINE:
        return 0.0
    spacing = float(1.0e9)
    for j in range(count):
        d = wp.length(points[w, j] - pc)
        if j != c and d > 1.0e-9:
            spacing = wp.min(spacing, d)
    if spacing > 1.0e8:
        return 0.0
    return spacing


@wp.func
def _line_distance(p: wp.vec3, a: wp.vec3, b: wp.vec3) -> float:
    """Distance of p from the line through a and b (from a when they coincide)."""
    ab = b - a
    length = wp.length(ab)
    if length < 1.0e-9:
        return wp.length(p - a)
    return wp.length(wp.cross(p - a, ab)) / length


@wp.func
def _adjacent_face_normal(
    points: wp.array2d[wp.vec3],
    normals: wp.array2d[wp.vec3],
    w: int,
    count: int,
    c: int,
    eye: wp.vec3,
    radius: float,
    cos_planar: float,
) -> wp.vec3:
    """Normal of the flat visible face next to RoI point ``c``, or zero.

    Face points are the RoI points within ``radius`` of ``c`` whose normals come from depth
    differences (not contour normals) and lie within the planar angle (``cos_planar``) of the
    nearest such point's normal. They form a flat face when there are at least 3 of them and they
    spread over an area, not along a line: one lies at least radius / 4 from the line through the
    nearest point and the face point farthest from it. A cylinder's points agree along its axis
    only, a box's across its face; points of another face (a box's top) are not face points."""
    pc = points[w, c]
    nearest = int(-1)
    d_nearest = float(radius)
    for j in range(count):
        if j != c and _is_face_point(points, normals, w, j, eye):
            d = wp.length(points[w, j] - pc)
            if d < d_nearest:
                nearest = j
                d_nearest = d
    if nearest < 0:
        return wp.vec3(0.0)
    face = normals[w, nearest]
    q0 = points[w, nearest]
    far = nearest
    d_far = float(0.0)
    members = int(0)
    for j in range(count):
        if j != c and _is_face_point(points, normals, w, j, eye) and wp.length(points[w, j] - pc) < radius:
            if wp.dot(normals[w, j], face) >= cos_planar:
                members += 1
                d = wp.length(points[w, j] - q0)
                if d > d_far:
                    far = j
                    d_far = d
    if members < 3:
        return wp.vec3(0.0)
    q1 = points[w, far]
    spread = float(0.0)
    for j in range(count):
        if j != c and _is_face_point(points, normals, w, j, eye) and wp.length(points[w, j] - pc) < radius:
            if wp.dot(normals[w, j], face) >= cos_planar:
                spread = wp.max(spread, _line_distance(points[w, j], q0, q1))
    if spread < 0.25 * radius:
        return wp.vec3(0.0)
    return face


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
    crease_sine: float,
    face_radius: float,
    cos_planar: float,
    silhouette_inset: float,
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

    Crease test (``crease_sine`` > 0): a contour contact can sit on the edge of a flat face (a box
    seen at an angle), where the contour normal, perpendicular to the viewing ray, is not the
    surface's: the pair then joins two edges of the box. When the flat visible face next to a
    contact (:func:`_adjacent_face_normal`, within ``face_radius`` [m], planar within
    ``acos(cos_planar)``) has a normal more than ``asin(crease_sine)`` from perpendicular to the
    closing axis, the pair is dropped. Seen face-on, the visible face is perpendicular to the
    closing axis and the pair stays.

    Silhouette inset (``silhouette_inset`` k > 0): a contour contact is the centre of the last pixel
    on the object, so the surface reaches up to one pixel past it: a pair across a silhouette is
    narrower than the object there. A contour contact's inset is its distance to the nearest RoI
    point (:func:`_silhouette_inset`, the pixel spacing at its depth; 0 for other contacts), and a
    partner is taken only when ``width + k (inset_i + inset_j) <= max_opening - 2 clearance``
    (a mug's 8.2 cm body, seen as 6-7 cm between its silhouette pixels, does not fit a 7.3 cm
    opening).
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
    eye = wp.transform_get_translation(camera_transforms[w])
    inset_i = float(0.0)
    if silhouette_inset > 0.0:
        inset_i = silhouette_inset * _silhouette_inset(points, normals, w, count, i, eye)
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
            if silhouette_inset > 0.0:
                if dist + inset_i + silhouette_inset * _silhouette_inset(points, normals, w, count, j, eye) > widest:
                    continue
            best_margin = margin
            best = j
    if best < 0:
        return
    pj = points[w, best]
    width = wp.length(pj - pi)
    y = (pj - pi) / width
    if crease_sine > 0.0:
        for contact in range(2):
            c = i
            if contact == 1:
                c = best
            face = _adjacent_face_normal(points, normals, w, count, c, eye, face_radius, cos_planar)
            if wp.length(face) > 0.5 and wp.abs(wp.dot(face, y)) > crease_sine:
                return
    center = 0.5 * (pi + pj)
    view = wp.normalize(center - eye)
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
