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
    """
    w, v, u = wp.tid()
    height = depth.shape[1]
    width = depth.shape[2]
    i = v * width + u
    d = depth[w, v, u]
    pixel_in_roi[w, i] = 0
    pixel_points[w, i] = wp.vec3(0.0)
    pixel_normals[w, i] = wp.vec3(0.0)
    if not _valid_depth(d, max_range):
        return
    tf = camera_transforms[w]
    p = wp.transform_point(tf, _camera_point(d, u, v, fx, fy, cx, cy))
    pixel_points[w, i] = p
    if wp.length(p - centers[w]) < radius:
        pixel_in_roi[w, i] = 1

    # Neighbours along u (columns) and v (rows), in the camera frame.
    pc = _camera_point(d, u, v, fx, fy, cx, cy)
    du_ok = int(0)
    du = wp.vec3(0.0)
    left_ok = False
    right_ok = False
    pl = wp.vec3(0.0)
    pr = wp.vec3(0.0)
    if u > 0:
        dl = depth[w, v, u - 1]
        if _valid_depth(dl, max_range) and wp.abs(dl - d) <= max_jump:
            left_ok = True
            pl = _camera_point(dl, u - 1, v, fx, fy, cx, cy)
    if u < width - 1:
        dr = depth[w, v, u + 1]
        if _valid_depth(dr, max_range) and wp.abs(dr - d) <= max_jump:
            right_ok = True
            pr = _camera_point(dr, u + 1, v, fx, fy, cx, cy)
    if left_ok and right_ok:
        du = pr - pl
        du_ok = 1
    elif right_ok:
        du = pr - pc
        du_ok = 1
    elif left_ok:
        du = pc - pl
        du_ok = 1

    dv_ok = int(0)
    dv = wp.vec3(0.0)
    up_ok = False
    down_ok = False
    pu = wp.vec3(0.0)
    pd = wp.vec3(0.0)
    if v > 0:
        dup = depth[w, v - 1, u]
        if _valid_depth(dup, max_range) and wp.abs(dup - d) <= max_jump:
            up_ok = True
            pu = _camera_point(dup, u, v - 1, fx, fy, cx, cy)
    if v < height - 1:
        ddn = depth[w, v + 1, u]
        if _valid_depth(ddn, max_range) and wp.abs(ddn - d) <= max_jump:
            down_ok = True
            pd = _camera_point(ddn, u, v + 1, fx, fy, cx, cy)
    if up_ok and down_ok:
        dv = pd - pu
        dv_ok = 1
    elif down_ok:
        dv = pd - pc
        dv_ok = 1
    elif up_ok:
        dv = pc - pu
        dv_ok = 1

    if du_ok == 1 and dv_ok == 1:
        n = wp.cross(du, dv)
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
