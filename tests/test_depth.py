"""Depth cameras against analytic answers: a box wall at a known distance in front of a camera."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import warp as wp

import newton
from gamma_newton.config import CameraCfg
from gamma_newton.sensors.depth import DepthCameras, camera_mount_transform, pinhole_intrinsics

W, H = 48, 32
DIST = 1.5  # distance from the camera to the wall's front face [m]
HALF = 0.4  # the wall's half size in y and z [m]


def _camera(**kw) -> CameraCfg:
    base = dict(body="cam", pos=[0.0, 0.0, 0.0], forward=[1.0, 0.0, 0.0], up=[0.0, 0.0, 1.0], width=W, height=H,
                hfov_deg=70.0, vfov_deg=50.0, min_range=0.1, max_range=5.0, model="test")
    base.update(kw)
    return CameraCfg(**base)


def _scene(cam: CameraCfg, body_yaw: float = 0.0, half: float = HALF):
    """One world: a camera body at the origin (yawed) and a wall DIST ahead along its +x, plus a
    small marker box above the wall centre."""
    builder = newton.ModelBuilder()
    builder.begin_world()
    q = wp.quat(0.0, 0.0, math.sin(body_yaw / 2), math.cos(body_yaw / 2))
    body = builder.add_body(xform=wp.transform((0.0, 0.0, 1.0), q), mass=1.0, label="cam")
    c, s = math.cos(body_yaw), math.sin(body_yaw)
    center = (c * (DIST + 0.05), s * (DIST + 0.05), 1.0)
    builder.add_shape_box(-1, xform=wp.transform(center, q), hx=0.05, hy=half, hz=half, label="wall")
    builder.end_world()
    model = builder.finalize(device="cpu")
    state = model.state()
    newton.eval_fk(model, model.joint_q, model.joint_qd, state)
    cams = DepthCameras(model, {"c": cam}, {"c": np.array([body])})
    cams.render(state)
    return cams.depth[0, 0].numpy()


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.1])
def test_box_wall_depth_matches_pinhole_geometry(yaw):
    cam = _camera()
    depth = _scene(cam, body_yaw=yaw)
    fx, fy, cx, cy = pinhole_intrinsics(cam)
    # Pixel centres (u + 0.5, v + 0.5) whose ray meets the wall's front face.
    u = (np.arange(W) + 0.5 - cx) / fx  # tan of the horizontal angle, +u = image right
    v = (np.arange(H) + 0.5 - cy) / fy  # +v = image down
    hits = (np.abs(v)[:, None] * DIST < HALF) & (np.abs(u)[None, :] * DIST < HALF)
    margin = (np.abs(np.abs(v)[:, None] * DIST - HALF) < 0.02) | (np.abs(np.abs(u)[None, :] * DIST - HALF) < 0.02)
    sure = ~margin
    # Forward depth is the distance along the optical axis: DIST for every pixel on the wall.
    np.testing.assert_allclose(depth[hits & sure], DIST, atol=1e-4)
    assert np.all(depth[~hits & sure] == 0.0), "rays past the wall see nothing (invalid = 0)"
    assert hits.sum() > 100


def test_image_up_is_world_up_and_range_limits():
    """A camera pitched up sees the wall in the lower image half; out-of-range reads 0."""
    pitch = math.radians(12.0)
    depth = _scene(_camera(forward=[math.cos(pitch), 0.0, math.sin(pitch)]))
    rows = np.flatnonzero((depth > 0).any(axis=1))
    assert rows.min() > 0 and rows.max() == H - 1, "wall should fill the bottom rows when looking up"
    far = _scene(_camera(max_range=1.4))
    assert np.all(far == 0.0)
    near = _scene(_camera(min_range=1.6))
    assert np.all(near == 0.0)


def test_mount_transform_looks_along_forward():
    cam = _camera(forward=[0.0, 1.0, 0.0], up=[0.0, 0.0, 1.0], pos=[0.1, 0.2, 0.3])
    tf = camera_mount_transform(cam)
    # Newton cameras look along their local -Z.
    look = wp.quat_rotate(tf.q, wp.vec3(0.0, 0.0, -1.0))
    up = wp.quat_rotate(tf.q, wp.vec3(0.0, 1.0, 0.0))
    np.testing.assert_allclose(np.array(look), [0.0, 1.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(np.array(up), [0.0, 0.0, 1.0], atol=1e-6)
    with pytest.raises(ValueError, match="parallel"):
        camera_mount_transform(_camera(forward=[0.0, 0.0, 1.0], up=[0.0, 0.0, 2.0]))


def test_range_is_along_the_optical_axis_even_at_the_image_corners():
    """A wall filling the view just inside max_range reads valid everywhere, corners included
    (their rays are ~30% longer than the axis distance)."""
    depth = _scene(_camera(max_range=DIST + 0.01), half=5.0)
    np.testing.assert_allclose(depth, DIST, atol=1e-4)


def _cluttered_worlds(num_worlds: int, seed: int = 0):
    """Worlds of random boxes, spheres, capsules and a mesh in front of a camera body, each world its
    own draw; returns (model, state, camera body index per world)."""
    rng = np.random.default_rng(seed)
    builder = newton.ModelBuilder()
    vertices = np.array([[0, 0, 0], [0.2, 0, 0], [0, 0.2, 0], [0, 0, 0.2]], dtype=np.float32) - 0.05
    faces = np.array([0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3], dtype=np.int32)
    mesh = newton.Mesh(vertices, faces)
    bodies = []
    for _ in range(num_worlds):
        builder.begin_world()
        bodies.append(builder.add_body(xform=wp.transform((0.0, 0.0, 1.0), wp.quat_identity()), mass=1.0, label="cam"))
        for k in range(6):
            pos = (float(rng.uniform(0.5, 2.5)), float(rng.uniform(-0.8, 0.8)), float(rng.uniform(0.5, 1.5)))
            axis = rng.normal(size=3)
            q = wp.quat_from_axis_angle(wp.vec3(*(axis / np.linalg.norm(axis)).tolist()), float(rng.uniform(0, np.pi)))
            xf = wp.transform(pos, q)
            size = float(rng.uniform(0.05, 0.3))
            kind = k % 4
            if kind == 0:
                builder.add_shape_box(-1, xform=xf, hx=size, hy=size / 2, hz=size / 3)
            elif kind == 1:
                builder.add_shape_sphere(-1, xform=xf, radius=size)
            elif kind == 2:
                builder.add_shape_capsule(-1, xform=xf, radius=size / 3, half_height=size)
            else:
                builder.add_shape_mesh(-1, xform=xf, mesh=mesh)
        builder.end_world()
    model = builder.finalize(device="cpu")
    state = model.state()
    newton.eval_fk(model, model.joint_q, model.joint_qd, state)
    return model, state, np.array(bodies)


def test_every_render_order_writes_the_same_depths():
    """sim.render only maps threads to pixels: each order and tile gives the default's depths exactly,
    in scenes of boxes, spheres, capsules and a mesh that differ per world."""
    from gamma_newton.config import RayTraceCfg

    model, state, bodies = _cluttered_worlds(5)
    cams = DepthCameras(model, {"c": _camera()}, {"c": bodies})
    cams.render(state)
    reference = cams.depth.clone()
    assert (reference > 0).float().mean() > 0.1, "the scenes should fill a good part of the images"
    assert not torch.equal(reference[0, 0], reference[0, 1]), "worlds should differ"
    for order, tile in [("view_priority", [8, 8]), ("tiled", [8, 8]), ("tiled", [16, 4]), ("tiled", [5, 3]),
                        ("pixel_priority", [8, 8])]:
        cams.set_render(RayTraceCfg(order=order, tile=tile, block_dim=32))
        assert cams._configs[0].render_order.name == order.upper() and cams._configs[0].tile_width == tile[0]
        cams.depth.zero_()
        cams.render(state)
        assert torch.equal(cams.depth, reference), f"{order} {tile} changed the depths"
    with pytest.raises(ValueError, match="sim.render.order"):
        cams.set_render(RayTraceCfg(order="rows", tile=[8, 8], block_dim=64))
    with pytest.raises(ValueError, match="sim.render.tile"):
        cams.set_render(RayTraceCfg(order="tiled", tile=[0, 8], block_dim=64))
