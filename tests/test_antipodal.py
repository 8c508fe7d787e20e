"""The antipodal predictor: Warp kernel against a numpy reference, and on rendered analytic shapes."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
import warp as wp

import newton
from conftest import TEST_DEVICE as DEVICE  # noqa: E402
from helpers import quat_to_mat  # noqa: E402
from gamma_newton.config import CameraCfg
from gamma_newton.perception.antipodal import AntipodalPredictor
from gamma_newton.perception.grasps import GraspBatch
from gamma_newton.perception.roi import RoiExtractor
from gamma_newton.sensors.depth import DepthCameras, pinhole_intrinsics

GEOMETRY = SimpleNamespace(max_opening=0.079, finger_depth=0.079, finger_width=0.072, finger_thickness=0.027,
                           palm_depth=0.077, palm_width=0.069, palm_height=0.082, tip_to_grasp=0.030)
PARAMS = dict(friction=0.8, num_angles=3, approach_spread_deg=40.0, min_width=0.005, clearance=0.003,
              contact_offsets=(0.0, 0.01, 0.02), crease_angle_deg=None, face_radius=0.015, planar_angle_deg=2.0,
              silhouette_inset=0.0)


def silhouette_inset_reference(points, normals, count, c, eye):
    """The kernel's ``_silhouette_inset``: nearest-neighbour distance of a contour point, else 0."""
    n = normals[c]
    ray = (points[c] - eye) / np.linalg.norm(points[c] - eye)
    if np.linalg.norm(n) < 0.5 or abs(n @ ray) >= 0.05:
        return 0.0
    d = np.linalg.norm(points[:count] - points[c], axis=1)
    d = d[(np.arange(count) != c) & (d > 1e-9)]
    return float(d.min()) if len(d) else 0.0


def adjacent_face_normal_reference(points, normals, count, c, eye, radius, cos_planar):
    """The kernel's ``_adjacent_face_normal``: the flat visible face next to point ``c``, or None."""
    near = []
    for j in range(count):
        n = normals[j]
        if j == c or np.linalg.norm(n) < 0.5:
            continue
        ray = (points[j] - eye) / np.linalg.norm(points[j] - eye)
        if abs(n @ ray) < 0.05:  # a contour normal
            continue
        d = np.linalg.norm(points[j] - points[c])
        if d < radius:
            near.append((d, j))
    if not near:
        return None
    first = min(near)[1]  # the nearest (the lower index among equals)
    face, q0 = normals[first], points[first]
    members = [j for _, j in sorted(near, key=lambda t: t[1]) if normals[j] @ face >= cos_planar]
    if len(members) < 3:
        return None
    dist = [np.linalg.norm(points[j] - q0) for j in members]
    far = members[int(np.argmax(dist))] if max(dist) > 0 else first  # the first of the farthest
    axis = points[far] - q0
    length = np.linalg.norm(axis)
    spread = max((np.linalg.norm(np.cross(points[j] - q0, axis)) / length if length > 1e-9
                  else np.linalg.norm(points[j] - q0)) for j in members)
    return face if spread >= radius / 4 else None


def antipodal_reference(points, normals, counts, cam_pos, capacity, p=PARAMS, g=GEOMETRY):
    """Sequential float64 version of the kernel (same rules, same slot layout)."""
    a_n = p["num_angles"]
    anchors = capacity // a_n
    cone = math.atan(p["friction"])
    n_w = points.shape[0]
    out = np.zeros((n_w, capacity, 9))  # position 3, rotation columns x y (6)... plus width, score below
    width = np.zeros((n_w, capacity))
    score = np.zeros((n_w, capacity))
    frames = np.zeros((n_w, capacity, 3, 3))
    for w in range(n_w):
        c = counts[w]
        if c < 2:
            continue
        for s in range(anchors):
            i = (s * c) // anchors
            pi, ni = points[w, i], normals[w, i]
            if np.linalg.norm(ni) < 0.5:
                continue
            best, best_m = -1, -1.0
            k_inset = p.get("silhouette_inset", 0.0)
            inset_i = k_inset * silhouette_inset_reference(points[w], normals[w], c, i, cam_pos[w]) if k_inset > 0 else 0.0
            for j in range(c):
                nj = normals[w, j]
                if np.linalg.norm(nj) < 0.5:
                    continue
                d = points[w, j] - pi
                dist = np.linalg.norm(d)
                if dist < p["min_width"] or dist > g.max_opening - 2 * p["clearance"]:
                    continue
                line = d / dist
                ci, cj = -ni @ line, nj @ line
                if ci < math.cos(cone) or cj < math.cos(cone):
                    continue
                m = 1 - max(math.acos(min(ci, 1)), math.acos(min(cj, 1))) / cone
                if m > best_m:
                    if k_inset > 0 and dist + inset_i + k_inset * silhouette_inset_reference(
                            points[w], normals[w], c, j, cam_pos[w]) > g.max_opening - 2 * p["clearance"]:
                        continue
                    best, best_m = j, m
            if best < 0:
                continue
            pj = points[w, best]
            wd = np.linalg.norm(pj - pi)
            y = (pj - pi) / wd
            if p["crease_angle_deg"] is not None:
                sine = math.sin(math.radians(p["crease_angle_deg"]))
                faces = [adjacent_face_normal_reference(points[w], normals[w], c, k, cam_pos[w], p["face_radius"],
                                                        math.cos(math.radians(p["planar_angle_deg"]))) for k in (i, best)]
                if any(f is not None and abs(f @ y) > sine for f in faces):
                    continue
            center = (pi + pj) / 2
            view = center - cam_pos[w]
            view /= np.linalg.norm(view)
            base = view - (view @ y) * y
            base /= np.linalg.norm(base)
            side = np.cross(y, base)
            half = wd / 2 + p["clearance"]
            lo_x = g.tip_to_grasp - g.finger_depth
            boxes = [((lo_x, -half - g.finger_thickness, -g.finger_width / 2), (g.tip_to_grasp, -half, g.finger_width / 2)),
                     ((lo_x, half, -g.finger_width / 2), (g.tip_to_grasp, half + g.finger_thickness, g.finger_width / 2)),
                     ((lo_x - g.palm_depth, -g.palm_width / 2, -g.palm_height / 2), (lo_x, g.palm_width / 2, g.palm_height / 2))]
            closing = ((lo_x, -half, -g.finger_width / 2), (g.tip_to_grasp, half, g.finger_width / 2))
            for a in range(a_n):
                theta = 0.0 if a_n == 1 else -math.radians(p["approach_spread_deg"]) + 2 * math.radians(p["approach_spread_deg"]) * a / (a_n - 1)
                x = math.cos(theta) * base + math.sin(theta) * side
                z = np.cross(x, y)
                for offset in p.get("contact_offsets", (0.0,)):
                    local = (points[w, :c] - center) @ np.stack([x, y, z], axis=1) + np.array([offset, 0.0, 0.0])
                    inside = lambda lo, hi: np.all((local > lo) & (local < hi), axis=1)  # noqa: E731
                    if not any(inside(np.array(lo), np.array(hi)).any() for lo, hi in boxes):
                        break
                else:
                    continue
                outside = ~inside(np.array(closing[0]), np.array(closing[1]))
                gap = 1e9
                for lo, hi in boxes:
                    delta = np.maximum(np.maximum(np.array(lo) - local, local - np.array(hi)), 0)
                    if outside.any():
                        gap = min(gap, np.linalg.norm(delta[outside], axis=1).min())
                k = s * a_n + a
                out[w, k, :3] = center - offset * x
                frames[w, k] = np.stack([x, y, z], axis=1)
                width[w, k] = wd
                score[w, k] = (0.05 + 0.95 * best_m) * (0.5 + 0.5 * min(1.0, gap / 0.01))
    return out[..., :3], frames, width, score


def _predict(points, normals, counts, cam_pos, capacity, params=PARAMS):
    n = points.shape[0]
    tfs = np.zeros((n, 7), dtype=np.float32)
    tfs[:, :3] = cam_pos
    tfs[:, 6] = 1.0
    batch = GraspBatch.allocate(n, capacity, DEVICE)
    AntipodalPredictor(GEOMETRY, DEVICE, **params).predict(
        wp.array(points, dtype=wp.vec3, device=DEVICE), wp.array(normals, dtype=wp.vec3, device=DEVICE),
        wp.array(counts, dtype=wp.int32, device=DEVICE), wp.array(tfs, dtype=wp.transform, device=DEVICE), batch)
    return {k: v.cpu().numpy() for k, v in batch.views().items()}


def _box_views(rng, n, p_max):
    """Points of boxes seen from a camera: two visible side faces (exact normals, on a pixel-like grid)
    and their two silhouette edges with contour normals (perpendicular to the viewing ray), turned by
    a random yaw so that some views are face-on and some see the box at an angle."""
    points = np.zeros((n, p_max, 3))
    normals = np.zeros((n, p_max, 3))
    counts = np.zeros(n, dtype=np.int32)
    eye = np.zeros((n, 3))
    face_on = np.zeros(n, dtype=bool)
    for w in range(n):
        yaw = rng.choice([0.0, rng.uniform(0.45, 0.9)])  # at an angle: beyond the 20 deg crease angle
        face_on[w] = yaw == 0.0
        rot = np.array([[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]])
        half = np.array([0.02, 0.025, 0.05])
        pts, nrm = [], []
        faces = ((0, -1.0), (1, 1.0)) if yaw else ((0, -1.0),)  # the faces that face the camera at -x
        for axis, sign in faces:
            other = 1 - axis
            for u in np.linspace(-half[other] + 0.002, half[other] - 0.002, 8):  # about 5 mm apart, as pixels
                for v in np.linspace(-half[2] + 0.01, half[2] - 0.01, 6):
                    q = np.zeros(3)
                    q[axis], q[other], q[2] = sign * half[axis], u, v
                    n_local = np.zeros(3)
                    n_local[axis] = sign
                    pts.append(rot @ q)
                    nrm.append(rot @ n_local)
        cam = np.array([-0.4, 0.0, 0.0])
        for side in (-1.0, 1.0):  # the two silhouette edges: extreme points across the view
            corner_candidates = [rot @ (half * np.array([sx, sy, 1.0])) for sx in (-1, 1) for sy in (-1, 1)]
            corner = max(corner_candidates, key=lambda c: side * c[1])
            for v in np.linspace(-half[2] + 0.01, half[2] - 0.01, 4):
                q = np.array([corner[0], corner[1], v])
                ray = (q - cam) / np.linalg.norm(q - cam)
                out = np.array([0.0, side, 0.0])
                out -= (out @ ray) * ray
                pts.append(q)
                nrm.append(out / np.linalg.norm(out))
        k = len(pts)
        points[w, :k], normals[w, :k], counts[w] = pts, nrm, k
        eye[w] = cam
    return points, normals, counts, eye, face_on


@pytest.mark.parametrize("seed", range(2))
def test_crease_test_matches_numpy_reference_on_boxes(seed):
    rng = np.random.default_rng(seed)
    points, normals, counts, eye, face_on = _box_views(rng, 6, 128)
    assert face_on.any() and not face_on.all()
    params = dict(PARAMS, friction=0.5, crease_angle_deg=20.0)
    args = (points.astype(np.float32), normals.astype(np.float32), counts, eye.astype(np.float32), 48)
    got = _predict(*args, params)
    ref_p, ref_frames, ref_w, ref_s = antipodal_reference(points.astype(np.float32).astype(np.float64),
                                                          normals.astype(np.float32).astype(np.float64), counts, eye, 48, p=params)
    filled = ref_s > 0
    np.testing.assert_array_equal(got["score"] > 0, filled)
    np.testing.assert_allclose(got["position"][filled], ref_p[filled], atol=1e-5)
    np.testing.assert_allclose(got["score"][filled], ref_s[filled], atol=1e-4)
    # Face-on views keep their pairs (the visible face is perpendicular to the closing axis); a box
    # seen at an angle loses the pairs across its edges.
    without = _predict(*args, dict(params, crease_angle_deg=None))
    kept, before = filled.sum(1), (without["score"] > 0).sum(1)
    assert before.min() > 0
    assert (kept[face_on] == before[face_on]).all() and (kept[~face_on] < before[~face_on]).all()


@pytest.mark.parametrize("inset", [0.0, 1.0])
@pytest.mark.parametrize("seed", range(3))
def test_antipodal_matches_numpy_reference(seed, inset):
    rng = np.random.default_rng(seed)
    n, p_max = 3, 120
    # Points on spheres of 2-3.5 cm with exact outward normals (some zeroed), plus clutter points.
    centers = rng.normal(0, 0.2, (n, 3))
    radius = rng.uniform(0.02, 0.035, n)
    points = np.zeros((n, p_max, 3))
    normals = np.zeros((n, p_max, 3))
    counts = rng.integers(60, p_max, n).astype(np.int32)
    counts[2] = 1  # a single point gives no grasp
    for w in range(n):
        dirs = rng.normal(size=(p_max, 3))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        points[w] = centers[w] + radius[w] * dirs
        normals[w] = dirs
        normals[w, rng.random(p_max) < 0.1] = 0.0
        points[w, -10:] = centers[w] + rng.uniform(-0.08, 0.08, (10, 3))  # stray points may block a gripper
    cam = centers + np.array([0.3, 0.0, 0.2])
    for w in range(n):  # a third of the points get contour normals (perpendicular to their viewing ray)
        ray = points[w] - cam[w]
        ray /= np.linalg.norm(ray, axis=1, keepdims=True)
        contour = (rng.random(p_max) < 0.3) & (np.linalg.norm(normals[w], axis=1) > 0.5)
        flat = normals[w] - np.sum(normals[w] * ray, axis=1, keepdims=True) * ray
        normals[w, contour] = flat[contour] / np.linalg.norm(flat[contour], axis=1, keepdims=True)
    params = dict(PARAMS, silhouette_inset=inset)
    got = _predict(points.astype(np.float32), normals.astype(np.float32), counts, cam.astype(np.float32), 48, params)
    ref_p, ref_frames, ref_w, ref_s = antipodal_reference(points.astype(np.float32).astype(np.float64),
                                                          normals.astype(np.float32).astype(np.float64), counts, cam, 48,
                                                          p=params)
    filled = ref_s > 0
    np.testing.assert_array_equal(got["score"] > 0, filled)
    assert filled.sum() > 20
    np.testing.assert_allclose(got["position"][filled], ref_p[filled], atol=1e-5)
    np.testing.assert_allclose(got["width"][filled], ref_w[filled], atol=1e-5)
    np.testing.assert_allclose(got["score"][filled], ref_s[filled], atol=1e-4)
    for w, k in zip(*np.nonzero(filled)):
        np.testing.assert_allclose(quat_to_mat(got["quat_xyzw"][w, k]), ref_frames[w, k], atol=1e-4)


def _render_roi(shape: str, contour: bool):
    """Render one primitive 0.4 m in front of a camera and extract its RoI."""
    builder = newton.ModelBuilder()
    builder.begin_world()
    body = builder.add_body(xform=wp.transform((0.0, 0.0, 0.9), wp.quat_identity()), mass=1.0, label="cam")
    center = np.array([0.4, 0.0, 0.8])
    xf = wp.transform(tuple(center), wp.quat_identity())
    if shape == "sphere":
        builder.add_shape_sphere(-1, xform=xf, radius=0.03)
    elif shape == "cylinder":
        builder.add_shape_cylinder(-1, xform=xf, radius=0.03, half_height=0.06)
    elif shape == "box":
        builder.add_shape_box(-1, xform=xf, hx=0.02, hy=0.03, hz=0.05)
    else:  # "box_turned": seen at an angle, two side faces in view
        turned = wp.transform(tuple(center), wp.quat_from_axis_angle(wp.vec3(0.0, 0.0, 1.0), math.radians(40.0)))
        builder.add_shape_box(-1, xform=turned, hx=0.02, hy=0.025, hz=0.05)
    builder.end_world()
    model = builder.finalize(device=DEVICE)
    state = model.state()
    newton.eval_fk(model, model.joint_q, model.joint_qd, state)
    pitch = math.atan2(0.1, 0.4)
    cam = CameraCfg(body="cam", pos=[0.0, 0.0, 0.0], forward=[math.cos(pitch), 0.0, -math.sin(pitch)], up=[0.0, 0.0, 1.0],
                    width=96, height=96, hfov_deg=30.0, vfov_deg=30.0, min_range=0.05, max_range=2.0, model="test")
    cams = DepthCameras(model, {"g": cam}, {"g": np.array([body])})
    cams.render(state)
    roi = RoiExtractor(1, 96, 96, pinhole_intrinsics(cam), radius=0.1, max_points=8192, max_range=2.0,
                       normal_max_jump=0.005, contour_normals=contour, device=DEVICE)
    roi.update(cams.depth_view("g"), cams.transforms_view("g"), wp.array(center[None].astype(np.float32), dtype=wp.vec3, device=DEVICE))
    return roi, cams, center


@pytest.mark.parametrize("crease", [None, 20.0])
@pytest.mark.parametrize("contour", [False, True])
@pytest.mark.parametrize("shape", ["sphere", "cylinder", "box"])
def test_grasps_on_rendered_shapes_close_through_antipodal_contacts(shape, contour, crease):
    roi, cams, center = _render_roi(shape, contour)
    batch = GraspBatch.allocate(1, 384, DEVICE)
    # Contour normals are accurate enough for the ground truth's mu = 0.5 (the shipped default);
    # depth-difference normals need a wider cone to find any pair. The crease test keeps the
    # grasps of curved shapes and of a box seen face-on.
    params = dict(PARAMS, friction=0.5 if contour else 0.8, crease_angle_deg=crease)
    AntipodalPredictor(GEOMETRY, DEVICE, **params).predict(roi._points, roi._normals, roi._counts, cams.transforms_view("g"), batch)
    out = {k: v.cpu().numpy()[0] for k, v in batch.views().items()}
    filled = out["score"] > 0
    if shape == "box" and not contour:
        # From one view no two opposite faces of a box are visible: the normals estimated from depth
        # differences give no antipodal pair.
        assert filled.sum() == 0
        return
    assert filled.sum() >= 3, f"{shape}: only {filled.sum()} grasps"
    for k in np.flatnonzero(filled):
        rot = quat_to_mat(out["quat_xyzw"][k])
        y = rot[:, 1]
        # The contacts (two RoI points) sit at position + d x +- width/2 y for one contact offset d.
        cloud = roi.points[0, : int(roi.counts[0])].cpu().numpy()
        candidates = [out["position"][k] + d * rot[:, 0] + np.outer([-0.5, 0.5], out["width"][k] * y)
                      for d in params["contact_offsets"]]
        miss = [np.linalg.norm(c[:, None] - cloud[None], axis=-1).min(1).max() for c in candidates]
        assert min(miss) < 1e-5
        contacts = candidates[int(np.argmin(miss))]
        rel = contacts - center
        if shape == "sphere":
            np.testing.assert_allclose(np.linalg.norm(rel, axis=1), 0.03, atol=0.003)
            surface_normals = rel / np.linalg.norm(rel, axis=1, keepdims=True)
        elif shape == "box":
            # The silhouette edges seen by the camera (looking along +x) are the edges of the +-y
            # faces: contour normals pair them, and the grasp closes on those faces.
            np.testing.assert_allclose(np.abs(rel[:, 1]), 0.03, atol=0.003)
            assert np.all(np.abs(rel[:, 0]) <= 0.02 + 0.003) and np.all(np.abs(rel[:, 2]) <= 0.05 + 0.003)
            surface_normals = np.array([[0.0, np.sign(r[1]), 0.0] for r in rel])
        else:
            np.testing.assert_allclose(np.linalg.norm(rel[:, :2], axis=1), 0.03, atol=0.003)
            assert abs(y[2]) < 0.2  # closes across the axis, not along it
            radial = rel * np.array([1.0, 1.0, 0.0])
            surface_normals = radial / np.linalg.norm(radial, axis=1, keepdims=True)
        # Antipodal on the true surface: each analytic normal within the friction cone of the
        # closing line (first contact pushed along +y, second along -y), with 5 deg for the
        # normals' estimation from 96 x 96 depth.
        cone = math.degrees(math.atan(params["friction"])) + 5.0
        assert math.degrees(math.acos(np.clip(-surface_normals[0] @ y, -1, 1))) <= cone
        assert math.degrees(math.acos(np.clip(surface_normals[1] @ y, -1, 1))) <= cone
        assert 0.05 <= out["score"][k] <= 1.0
        np.testing.assert_allclose(rot.T @ rot, np.eye(3), atol=1e-5)


def _pixel_cylinder(radius, distance=0.5, pitch_h=0.0177, pitch_v=0.0109, rows=4):
    """A vertical cylinder seen by a camera at the origin looking along +x, sampled like a depth
    image: one point per pixel ray (``pitch_h`` x ``pitch_v`` rad) that hits it, with the radial
    normal, and in each row the two outermost hits with contour normals (perpendicular to the ray,
    pointing away from the cylinder's image)."""
    pts, nrm = [], []
    for m in range(-rows, rows + 1):
        phi = m * pitch_v
        row = []
        for k in range(-20, 21):
            theta = k * pitch_h
            d = np.array([math.cos(theta) * math.cos(phi), math.sin(theta) * math.cos(phi), math.sin(phi)])
            h = math.hypot(d[0], d[1])
            u = d[:2] / h  # horizontal direction; the circle (x - distance)^2 + y^2 = radius^2
            b = u[0] * distance
            disc = b * b - (distance * distance - radius * radius)
            if disc < 0:
                continue
            t = (b - math.sqrt(disc)) / h  # along the 3D ray
            q = t * d
            row.append((k, q, np.array([q[0] - distance, q[1], 0.0]) / radius))
        for idx, (k, q, n) in enumerate(row):
            if idx in (0, len(row) - 1):
                ray = q / np.linalg.norm(q)
                side = np.array([0.0, np.sign(k), 0.0])
                n = side - (side @ ray) * ray
                n /= np.linalg.norm(n)
            pts.append(q)
            nrm.append(n)
    return np.array(pts), np.array(nrm)


@pytest.mark.parametrize("radius, inset, grasped", [
    (0.041, 0.0, True),    # a mug's body: its silhouette pixels are 6.8 cm apart, inside the 7.3 cm opening
    (0.041, 1.0, False),   # ... but with a pixel's reach past each, the body does not fit
    (0.030, 1.0, True),    # a 6 cm can fits either way
    (0.030, 0.0, True),
])
def test_silhouette_inset_drops_pairs_across_a_body_wider_than_the_opening(radius, inset, grasped):
    pts, nrm = _pixel_cylinder(radius)
    widest = GEOMETRY.max_opening - 2 * 0.003
    got = _predict(pts[None].astype(np.float32), nrm[None].astype(np.float32), np.array([len(pts)], np.int32),
                   np.zeros((1, 3), np.float32), 48, dict(PARAMS, friction=0.5, silhouette_inset=inset))
    filled = got["score"][0] > 0
    assert filled.any() == grasped
    if grasped:
        assert np.all(got["width"][0][filled] <= widest)
    ref = antipodal_reference(pts[None], nrm[None], np.array([len(pts)]), np.zeros((1, 3)), 48,
                              p=dict(PARAMS, friction=0.5, silhouette_inset=inset))[3]
    np.testing.assert_array_equal(ref[0] > 0, filled)


def test_empty_roi_gives_no_grasps():
    got = _predict(np.zeros((2, 8, 3), np.float32), np.zeros((2, 8, 3), np.float32), np.zeros(2, np.int32),
                   np.ones((2, 3), np.float32), 12)
    assert np.all(got["score"] == 0)


def test_crease_test_keeps_only_face_normal_grasps_of_a_box_seen_at_an_angle():
    """A box turned 40 deg: without the crease test, silhouette pairs join its vertical edges
    across the diagonal; with it, the grasps that stay close along a face normal."""
    roi, cams, _ = _render_roi("box_turned", contour=True)
    box_axes = np.array([[math.cos(math.radians(40.0)), math.sin(math.radians(40.0)), 0.0],
                         [-math.sin(math.radians(40.0)), math.cos(math.radians(40.0)), 0.0], [0.0, 0.0, 1.0]])

    def axis_errors(crease):
        batch = GraspBatch.allocate(1, 384, DEVICE)
        AntipodalPredictor(GEOMETRY, DEVICE, **dict(PARAMS, friction=0.5, crease_angle_deg=crease)).predict(
            roi._points, roi._normals, roi._counts, cams.transforms_view("g"), batch)
        out = {k: v.cpu().numpy()[0] for k, v in batch.views().items()}
        ys = [quat_to_mat(q)[:, 1] for q in out["quat_xyzw"][out["score"] > 0]]
        return np.array([np.degrees(np.arccos(min(1.0, np.abs(box_axes @ y).max()))) for y in ys])

    plain, creased = axis_errors(None), axis_errors(20.0)
    assert len(plain) > 0 and plain.max() > 25.0, plain  # edge-to-edge pairs, far from any face normal
    assert len(creased) < len(plain)
    assert (creased <= 20.0).all(), creased
