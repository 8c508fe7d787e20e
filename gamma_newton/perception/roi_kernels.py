"""Warp kernels of the region-of-interest extraction (no torch here).

Camera convention (Newton's ``SensorCamera``): the camera looks along its local -Z, +Y is image up,
+X image right; depth is forward depth along the optical axis [m]. Pixel (row v, column u) has its
centre at (u + 0.5, v + 0.5); with pinhole intrinsics (fx, fy, cx, cy) its point in the camera frame
is ``(d (u + 0.5 - cx) / fx, -d (v + 0.5 - cy) / fy, -d)``.
"""

from __future__ import annotations

import warp as wp

__all__ = ["compact_roi", "roi_pixels"]


@wp.func
def _valid_depth(d: float, max_range: float) -> bool:
    return wp.isfinite(d) and d > 0.0 and d <= max_range


@wp.func
def _camera_point(d: float, u: int, v: int, fx: float, fy: float, cx: float, cy: float) -> wp.vec3:
    return wp.vec3(d * (float(u) + 0.5 - cx) / fx, -d * (float(v) + 0.5 - cy) / fy, -d)


@wp.func
def _axis_difference(
    depth: wp.array3d[wp.float32],
    w: int,
    v: int,
    u: int,
    step_v: int,
    step_u: int,
    d: float,
    pc: wp.vec3,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    max_range: float,
    max_jump: float,
) -> wp.vec4:
    """Central (else one-sided) difference of camera points along (step_v, step_u); w = 1 if found.

    A neighbour counts only with valid depth within ``max_jump`` of ``d``.
    """
    prev_ok = False
    next_ok = False
    p_prev = wp.vec3(0.0)
    p_next = wp.vec3(0.0)
    vp = v - step_v
    up = u - step_u
    vn = v + step_v
    un = u + step_u
    if vp >= 0 and up >= 0:
        dp = depth[w, vp, up]
        if _valid_depth(dp, max_range) and wp.abs(dp - d) <= max_jump:
            prev_ok = True
            p_prev = _camera_point(dp, up, vp, fx, fy, cx, cy)
    if vn < depth.shape[1] and un < depth.shape[2]:
        dn = depth[w, vn, un]
        if _valid_depth(dn, max_range) and wp.abs(dn - d) <= max_jump:
            next_ok = True
            p_next = _camera_point(dn, un, vn, fx, fy, cx, cy)
    diff = wp.vec3(0.0)
    ok = float(1.0)
    if prev_ok and next_ok:
        diff = p_next - p_prev
    elif next_ok:
        diff = p_next - pc
    elif prev_ok:
        diff = pc - p_prev
    else:
        ok = 0.0
    return wp.vec4(diff[0], diff[1], diff[2], ok)


@wp.func
def _contour_normal(
    depth: wp.array3d[wp.float32],
    w: int,
    v: int,
    u: int,
    d: float,
    pc: wp.vec3,
    fx: float,
    fy: float,
    max_range: float,
    max_jump: float,
) -> wp.vec3:
    """Normal of an occluding contour in the camera frame, or zero if the pixel is not on one.

    A pixel is on the contour when one of its 8 neighbours is background: invalid depth or deeper
    than ``d + max_jump``. There the surface normal is perpendicular to the viewing ray and points,
    in the image, toward the background (for a smooth surface, exactly at the contour). Its image
    direction is the sum of the unit offsets to the background neighbours, lifted to 3D at depth d
    and made perpendicular to the ray.
    """
    sum_u = float(0.0)
    sum_v = float(0.0)
    found = bool(False)
    for dv in range(-1, 2):
        for du in range(-1, 2):
            vn = v + dv
            un = u + du
            if (dv == 0 and du == 0) or vn < 0 or un < 0 or vn >= depth.shape[1] or un >= depth.shape[2]:
                continue
            dn = depth[w, vn, un]
            if not _valid_depth(dn, max_range) or dn > d + max_jump:
                inv = 1.0 / wp.sqrt(float(du * du + dv * dv))
                sum_u += float(du) * inv
                sum_v += float(dv) * inv
                found = True
    if not found or sum_u * sum_u + sum_v * sum_v < 0.01:
        return wp.vec3(0.0)
    e = wp.vec3(sum_u * d / fx, -sum_v * d / fy, 0.0)
    ray = wp.normalize(pc)
    n = e - wp.dot(e, ray) * ray
    length = wp.length(n)
    if length < 1.0e-12:
        return wp.vec3(0.0)
    return n / length


@wp.kernel(enable_backward=False)
def roi_pixels(
    depth: wp.array3d[wp.float32],
    camera_transforms: wp.array[wp.transform],
    centers: wp.array[wp.vec3],
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    max_range: float,
    radius: float,
    max_jump: float,
    contour_normals: int,
    pixel_points: wp.array2d[wp.vec3],
    pixel_normals: wp.array2d[wp.vec3],
    pixel_in_roi: wp.array2d[wp.int32],
):
    """Back-project every pixel, move it to the world frame and test it against the RoI sphere.

    Launch dim: (worlds, H, W). Inputs: ``depth`` (N, H, W) [m], ``camera_transforms`` (N,) world
    pose of each camera, ``centers`` (N,) RoI centre (p_goal) [m]. Outputs per pixel (index
    v * W + u): world point [m], world unit normal (zero where it cannot be estimated) and the RoI
    flag (1 inside the sphere of ``radius`` [m], else 0; invalid depth is never inside).

    The normal is the cross product of the central (else one-sided) differences of neighbouring
    points along the row and the column, oriented toward the camera; a neighbour is usable only if
    its depth is valid and within ``max_jump`` [m] of this pixel's (no normal across a depth edge).
    With ``contour_normals`` != 0, a pixel on an occluding contour (a neighbour is background, see
    :func:`_contour_normal`) takes the contour normal instead: perpendicular to the viewing ray,
    pointing away from the object in the image. Differences there only see the visible side and
    tilt the normal toward the camera, while antipodal contacts seen in one view sit exactly there.
    """
    w, v, u = wp.tid()
    i = v * depth.shape[2] + u
    d = depth[w, v, u]
    pixel_in_roi[w, i] = 0
    pixel_points[w, i] = wp.vec3(0.0)
    pixel_normals[w, i] = wp.vec3(0.0)
    if not _valid_depth(d, max_range):
        return
    tf = camera_transforms[w]
    pc = _camera_point(d, u, v, fx, fy, cx, cy)
    p = wp.transform_point(tf, pc)
    pixel_points[w, i] = p
    if wp.length(p - centers[w]) < radius:
        pixel_in_roi[w, i] = 1

    # Differences along the row (u) and the column (v), in the camera frame.
    du = _axis_difference(depth, w, v, u, 0, 1, d, pc, fx, fy, cx, cy, max_range, max_jump)
    dv = _axis_difference(depth, w, v, u, 1, 0, d, pc, fx, fy, cx, cy, max_range, max_jump)

    if contour_normals != 0:
        nc = _contour_normal(depth, w, v, u, d, pc, fx, fy, max_range, max_jump)
        if wp.length(nc) > 0.5:
            pixel_normals[w, i] = wp.quat_rotate(wp.transform_get_rotation(tf), nc)
            return
    if du[3] > 0.0 and dv[3] > 0.0:
        n = wp.cross(wp.vec3(du[0], du[1], du[2]), wp.vec3(dv[0], dv[1], dv[2]))
        length = wp.length(n)
        if length > 1.0e-12:
            n = n / length
            if wp.dot(n, -pc) < 0.0:  # face the camera (origin of the camera frame)
                n = -n
            pixel_normals[w, i] = wp.quat_rotate(wp.transform_get_rotation(tf), n)


@wp.kernel(enable_backward=False)
def compact_roi(
    pixel_points: wp.array2d[wp.vec3],
    pixel_normals: wp.array2d[wp.vec3],
    pixel_in_roi: wp.array2d[wp.int32],
    points: wp.array2d[wp.vec3],
    normals: wp.array2d[wp.vec3],
    counts: wp.array[wp.int32],
    overflow: wp.array[wp.int32],
):
    """Gather each world's RoI pixels, in pixel order, into a fixed buffer. Launch dim: worlds.

    ``points``/``normals`` (N, max_points); entries past ``counts[w]`` are zero. Pixels beyond
    ``max_points`` are dropped; ``overflow[w]`` says how many (deterministic: lowest pixel index first).
    """
    w = wp.tid()
    capacity = points.shape[1]
    n = int(0)
    dropped = int(0)
    for i in range(pixel_in_roi.shape[1]):
        if pixel_in_roi[w, i] != 0:
            if n < capacity:
                points[w, n] = pixel_points[w, i]
                normals[w, n] = pixel_normals[w, i]
                n += 1
            else:
                dropped += 1
    counts[w] = n
    overflow[w] = dropped
    for j in range(n, capacity):
        points[w, j] = wp.vec3(0.0)
        normals[w, j] = wp.vec3(0.0)
