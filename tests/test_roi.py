"""RoI extraction: Warp kernels against a float64 numpy reference, and against analytic geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest
import warp as wp

import newton
from gamma_newton.config import CameraCfg
from gamma_newton.perception.roi import RoiExtractor
from gamma_newton.sensors.depth import DepthCameras, pinhole_intrinsics

from conftest import TEST_DEVICE as DEVICE  # noqa: E402
from helpers import quat_to_mat  # noqa: E402


def _contour_reference(d, valid, cam, v, u, fx, fy, max_jump):
    """Occluding-contour normal (camera frame) of pixel (v, u), or None if it is not on a contour."""
    h, w = d.shape
    offset = np.zeros(2)
    found = False
    for dv in (-1, 0, 1):
        for du in (-1, 0, 1):
            vn, un = v + dv, u + du
            if (dv, du) == (0, 0) or not (0 <= vn < h and 0 <= un < w):
                continue
            if not valid[vn, un] or d[vn, un] > d[v, u] + max_jump:
                offset += np.array([du, dv]) / math.hypot(du, dv)
                found = True
    if not found or offset @ offset < 0.01:
        return None
    e = np.array([offset[0] * d[v, u] / fx, -offset[1] * d[v, u] / fy, 0.0])
    ray = cam[v, u] / np.linalg.norm(cam[v, u])
    n = e - (e @ ray) * ray
    return n / np.linalg.norm(n)


def roi_reference(depth, tfs, centers, intr, radius, max_range, max_jump, max_points, contour=False):
    """Sequential float64 reference: per world, RoI points and normals in pixel order."""
    fx, fy, cx, cy = intr
    n, h, w = depth.shape
    out = []
    for k in range(n):
        rot, pos = quat_to_mat(tfs[k, 3:]), tfs[k, :3]
        d = depth[k].astype(np.float64)
        valid = np.isfinite(d) & (d > 0) & (d <= max_range)
        uu, vv = np.meshgrid(np.arange(w), np.arange(h))
        with np.errstate(invalid="ignore"):  # NaN / inf pixels are masked by `valid`
            cam = np.stack([d * (uu + 0.5 - cx) / fx, -d * (vv + 0.5 - cy) / fy, -d], axis=-1)
            world = cam @ rot.T + pos
        points, normals = [], []
        for v in range(h):
            for u in range(w):
                if not valid[v, u] or np.linalg.norm(world[v, u] - centers[k]) >= radius:
                    continue
                def ok(vv_, uu_):
                    return 0 <= vv_ < h and 0 <= uu_ < w and valid[vv_, uu_] and abs(d[vv_, uu_] - d[v, u]) <= max_jump
                def diff(a, b, axis):
                    (pa, oka), (pb, okb) = a, b
                    if oka and okb:
                        return pb - pa
                    if okb:
                        return pb - cam[v, u]
                    if oka:
                        return cam[v, u] - pa
                    return None
                du = diff((cam[v, u - 1] if u > 0 else None, ok(v, u - 1)), (cam[v, u + 1] if u < w - 1 else None, ok(v, u + 1)), 1)
                dv = diff((cam[v - 1, u] if v > 0 else None, ok(v - 1, u)), (cam[v + 1, u] if v < h - 1 else None, ok(v + 1, u)), 0)
                normal = np.zeros(3)
                edge = _contour_reference(d, valid, cam, v, u, fx, fy, max_jump) if contour else None
                if edge is not None:
                    normal = rot @ edge
                elif du is not None and dv is not None:
                    c = np.cross(du, dv)
                    if np.linalg.norm(c) > 1e-12:
                        c /= np.linalg.norm(c)
                        if np.dot(c, -cam[v, u]) < 0:
                            c = -c
                        normal = rot @ c
                points.append(world[v, u])
                normals.append(normal)
        out.append((np.array(points).reshape(-1, 3)[:max_points], np.array(normals).reshape(-1, 3)[:max_points],
                    max(len(points) - max_points, 0)))
    return out


def _random_case(seed, n=3, h=12, w=16):
    rng = np.random.default_rng(seed)
    # A smooth surface plus noise, with invalid pixels of every kind.
    yy, xx = np.meshgrid(np.linspace(-1, 1, h), np.linspace(-1, 1, w), indexing="ij")
    depth = np.empty((n, h, w), dtype=np.float32)
    for k in range(n):
        depth[k] = 0.6 + 0.15 * xx * rng.uniform(-1, 1) + 0.1 * yy * rng.uniform(-1, 1) + rng.normal(0, 0.004, (h, w))
    mask = rng.random(depth.shape)
    depth[mask < 0.05] = 0.0
    depth[(mask >= 0.05) & (mask < 0.08)] = np.nan
    depth[(mask >= 0.08) & (mask < 0.10)] = np.inf
    depth[(mask >= 0.10) & (mask < 0.12)] = 9.0  # beyond max_range
    depth[0, 3:6, 4:9] += 0.2  # a depth edge
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    tfs = np.concatenate([rng.normal(0, 1, (n, 3)), q], axis=1).astype(np.float32)
    intr = (14.0, 13.0, w / 2, h / 2)
    # Centre each RoI on a valid pixel's world point so that it holds a good share of the image.
    centers = np.zeros((n, 3))
    for k in range(n):
        v, u = np.argwhere(np.isfinite(depth[k]) & (depth[k] > 0) & (depth[k] < 5))[rng.integers(10)]
        d = float(depth[k, v, u])
        cam = np.array([d * (u + 0.5 - intr[2]) / intr[0], -d * (v + 0.5 - intr[3]) / intr[1], -d])
        centers[k] = quat_to_mat(tfs[k, 3:]) @ cam + tfs[k, :3]
    return depth, tfs, centers.astype(np.float32), intr


def _run(depth, tfs, centers, intr, radius=0.12, max_points=500, max_range=5.0, max_jump=0.03, contour=False):
    n, h, w = depth.shape
    roi = RoiExtractor(n, h, w, intr, radius=radius, max_points=max_points, max_range=max_range,
                       normal_max_jump=max_jump, contour_normals=contour, device=DEVICE)
    roi.update(wp.array(depth, dtype=wp.float32, device=DEVICE), wp.array(tfs, dtype=wp.transform, device=DEVICE),
               wp.array(centers, dtype=wp.vec3, device=DEVICE))
    return roi


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("max_points", [500, 20])
@pytest.mark.parametrize("contour", [False, True])
def test_roi_matches_numpy_reference(seed, max_points, contour):
    depth, tfs, centers, intr = _random_case(seed)
    roi = _run(depth, tfs, centers, intr, max_points=max_points, contour=contour)
    ref = roi_reference(depth, tfs, centers, intr, 0.12, 5.0, 0.03, max_points, contour=contour)
    for k, (points, normals, dropped) in enumerate(ref):
        count = int(roi.counts[k])
        assert count == len(points), f"world {k}: {count} points, reference {len(points)}"
        assert int(roi.overflow[k]) == dropped
        np.testing.assert_allclose(roi.points[k, :count].cpu().numpy(), points, atol=2e-5)
        got = roi.normals[k, :count].cpu().numpy()
        has = np.linalg.norm(normals, axis=1) > 0
        np.testing.assert_array_equal(np.linalg.norm(got, axis=1) > 0, has)
        # Normals agree within 1e-3 rad (float32 cross products of float32 differences).
        cos = np.clip(np.sum(got[has] * normals[has], axis=1), -1, 1)
        assert np.all(np.arccos(cos) < 1e-3)
        assert np.all(roi.points[k, count:].cpu().numpy() == 0)
    assert sum(len(r[0]) for r in ref) > 10


def test_invalid_pixels_never_produce_points_and_empty_roi_is_fine():
    depth, tfs, centers, intr = _random_case(9)
    depth[:] = np.nan
    depth[0, :2] = 0.0
    depth[1, :3] = np.inf
    depth[2] = 7.0  # all beyond max_range
    roi = _run(depth, tfs, centers, intr)
    assert roi.counts.tolist() == [0, 0, 0]
    assert roi.overflow.tolist() == [0, 0, 0]
    # A RoI far from everything is empty too.
    depth, tfs, centers, intr = _random_case(10)
    roi = _run(depth, tfs, centers + 100.0, intr)
    assert roi.counts.tolist() == [0, 0, 0]


def test_rendered_sphere_points_lie_on_it_with_outward_normals():
    """End to end with Newton's ray caster: the RoI of a rendered sphere is on the sphere, its
    normals point outward, and every silhouette pixel gets a contour normal."""
    radius, distance = 0.05, 0.4
    builder = newton.ModelBuilder()
    builder.begin_world()
    yaw = 0.6
    q = wp.quat(0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
    body = builder.add_body(xform=wp.transform((0.1, -0.2, 0.8), q), mass=1.0, label="cam")
    center = np.array([0.1 + distance * math.cos(yaw), -0.2 + distance * math.sin(yaw), 0.8 + 0.02])
    builder.add_shape_sphere(-1, xform=wp.transform(tuple(center), wp.quat_identity()), radius=radius)
    builder.end_world()
    model = builder.finalize(device=DEVICE)
    state = model.state()
    newton.eval_fk(model, model.joint_q, model.joint_qd, state)
    cam = CameraCfg(body="cam", pos=[0.0, 0.0, 0.0], forward=[1.0, 0.0, 0.0], up=[0.0, 0.0, 1.0], width=64, height=48,
                    hfov_deg=40.0, vfov_deg=30.0, min_range=0.05, max_range=2.0, model="test")
    cams = DepthCameras(model, {"g": cam}, {"g": np.array([body])})
    cams.render(state)
    errors = {}
    for contour in (False, True):
        roi = RoiExtractor(1, 48, 64, pinhole_intrinsics(cam), radius=0.1, max_points=4096, max_range=2.0,
                           normal_max_jump=0.01, contour_normals=contour, device=DEVICE)
        roi.update(cams.depth_view("g"), cams.transforms_view("g"),
                   wp.array(center[None].astype(np.float32), dtype=wp.vec3, device=DEVICE))
        count = int(roi.counts[0])
        assert count > 100
        points = roi.points[0, :count].cpu().numpy()
        np.testing.assert_allclose(np.linalg.norm(points - center, axis=1), radius, atol=2e-4)
        normals = roi.normals[0, :count].cpu().numpy()
        has = np.linalg.norm(normals, axis=1) > 0
        outward = (points - center) / radius
        angle = np.degrees(np.arccos(np.clip(np.sum(outward * normals, axis=1), -1, 1)))
        errors[contour] = np.where(has, angle, np.inf)
        ray = points - cams.camera_transforms("g")[0, :3].cpu().numpy()
        ray /= np.linalg.norm(ray, axis=1, keepdims=True)
        perpendicular = has & (np.abs(np.sum(ray * normals, axis=1)) < 1e-4)
        if contour:
            assert has.all()  # every silhouette pixel gets a normal
            silhouette = perpendicular
            assert silhouette.sum() > 20
        else:
            assert has.mean() > 0.8
            assert perpendicular.sum() < 3
    inner = ~silhouette
    # Inside the silhouette both are the same depth-difference normals.
    np.testing.assert_array_equal(errors[False][inner], errors[True][inner])
    interior = errors[False][inner]
    assert np.median(interior) < 3.0 and np.percentile(interior[np.isfinite(interior)], 90) < 10.0
    # At the silhouette, depth differences leave some pixels without a normal; contour normals
    # cover all of them. They are perpendicular to the ray by construction, so their error is the
    # slope of the sphere at the pixel centre, which lies up to a pixel (4.5 mm here) inside the
    # contour: about 10-30 deg on this 5 cm sphere.
    assert np.isinf(errors[False][silhouette]).mean() > 0.05
    assert np.median(errors[True][silhouette]) < 30.0 and np.percentile(errors[True][silhouette], 90) < 40.0


def test_roi_max_range_caps_the_cameras_range_and_drops_deeper_points():
    """perception.roi_max_range: null keeps the camera's max_range, a value caps it (never above the
    camera's), one at or below min_range is refused; the RoI then has no point deeper than it."""
    from omegaconf import OmegaConf

    from gamma_newton.perception.build import roi_from_config, roi_max_range

    cam = OmegaConf.create({"max_range": 10.0, "min_range": 0.05, "width": 8, "height": 8, "hfov_deg": 60.0,
                            "vfov_deg": 60.0})
    perception = OmegaConf.create({"roi_radius": 10.0, "roi_max_points": 64, "normal_max_jump": 0.02,
                                   "contour_normals": False, "camera": "gripper", "roi_max_range": None})
    assert roi_max_range(cam, perception) == 10.0
    assert roi_max_range(cam, OmegaConf.create({"roi_radius": 0.1})) == 10.0  # a config saved before the key
    perception.roi_max_range = 1.0
    assert roi_max_range(cam, perception) == 1.0
    assert roi_max_range(cam, OmegaConf.merge(perception, {"roi_max_range": 25.0})) == 10.0
    with pytest.raises(ValueError, match="roi_max_range=0.05 m must exceed the camera's min_range"):
        roi_max_range(cam, OmegaConf.merge(perception, {"roi_max_range": 0.05}))

    depth = np.full((1, 8, 8), 0.8, np.float32)
    depth[0, :, 4:] = 1.5  # the right half lies beyond 1.0 m
    identity = wp.array([wp.transform_identity()], dtype=wp.transform, device=DEVICE)
    centers = wp.array([[0.0, 0.0, 0.0]], dtype=wp.vec3, device=DEVICE)
    roi = roi_from_config(1, cam, perception, DEVICE)
    roi.update(wp.array(depth, dtype=wp.float32, device=DEVICE), identity, centers)
    assert int(roi.counts[0]) == 32
    perception.roi_max_range = None
    roi = roi_from_config(1, cam, perception, DEVICE)
    roi.update(wp.array(depth, dtype=wp.float32, device=DEVICE), identity, centers)
    assert int(roi.counts[0]) == 64
