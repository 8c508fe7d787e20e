"""Body-mounted ray-cast depth cameras for every world (Newton ``SensorCamera``).

All cameras share one resolution so the output is a single ``(camera, world, H, W)`` buffer
[m along the optical axis]; 0 marks an invalid pixel (a miss, or outside the sensor's range).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import torch
import warp as wp

import newton
from gamma_newton.config import CameraCfg, RayTraceCfg
from gamma_newton.sim.kernels import compose_mount_transforms, depth_valid_range

__all__ = ["DepthCameras", "RENDER_ORDERS", "check_render", "camera_mount_transform", "pinhole_intrinsics"]

RENDER_ORDERS = {
    "pixel_priority": newton.sensors.SensorCamera.RenderOrder.PIXEL_PRIORITY,
    "view_priority": newton.sensors.SensorCamera.RenderOrder.VIEW_PRIORITY,
    "tiled": newton.sensors.SensorCamera.RenderOrder.TILED,
}
"""``sim.render.order`` values and Newton's render orders."""


def check_render(render: RayTraceCfg) -> None:
    """Raise ValueError, naming the key and its allowed values, for a ``sim.render`` Newton cannot run."""
    if str(render.order) not in RENDER_ORDERS:
        raise ValueError(f"sim.render.order={str(render.order)!r} is not one of {sorted(RENDER_ORDERS)}")
    if len(render.tile) != 2 or min(int(v) for v in render.tile) < 1:
        raise ValueError(f"sim.render.tile={list(render.tile)} must be [width, height] with both >= 1 px")
    if not 1 <= int(render.block_dim) <= 1024:
        raise ValueError(f"sim.render.block_dim={render.block_dim} must be in 1..1024 (CUDA's block limit)")


def pinhole_intrinsics(cam: CameraCfg) -> tuple[float, float, float, float]:
    """(fx, fy, cx, cy) [px] from the configured fields of view and resolution."""
    fx = cam.width / 2.0 / math.tan(math.radians(cam.hfov_deg) / 2.0)
    fy = cam.height / 2.0 / math.tan(math.radians(cam.vfov_deg) / 2.0)
    return fx, fy, cam.width / 2.0, cam.height / 2.0


def camera_mount_transform(cam: CameraCfg) -> wp.transform:
    """Mount pose in the body frame, with Newton's camera convention (looks along local -Z, +Y up)."""
    f = np.asarray(cam.forward, dtype=np.float64)
    u = np.asarray(cam.up, dtype=np.float64)
    if np.linalg.norm(f) < 1e-9:
        raise ValueError("camera forward must be non-zero")
    f = f / np.linalg.norm(f)
    u = u - f * np.dot(u, f)
    if np.linalg.norm(u) < 1e-9:
        raise ValueError(f"camera up {list(cam.up)} is parallel to forward {list(cam.forward)}")
    u = u / np.linalg.norm(u)
    x = np.cross(u, -f)  # right = up x back
    rot = np.stack([x, u, -f], axis=1)  # columns: camera x, y, z axes in the body frame
    q = wp.quat_from_matrix(wp.mat33(*rot.ravel().tolist()))
    return wp.transform(wp.vec3(*[float(v) for v in cam.pos]), q)


class DepthCameras:
    """Renders each configured camera for every world.

    Args:
        model: The Newton model.
        cameras: Camera configs by name (rendering order = dict order).
        body_idx: Per camera name, the mount body index in every world, shape (N,).
        render: The ray tracer's launch (``sim.render``); None keeps Newton's defaults.
    """

    def __init__(self, model: newton.Model, cameras: dict[str, CameraCfg], body_idx: dict[str, np.ndarray],
                 render: RayTraceCfg | None = None):
        if not cameras:
            raise ValueError("robot.cameras is empty: configure at least one depth camera")
        sizes = {(c.width, c.height) for c in cameras.values()}
        if len(sizes) != 1:
            raise ValueError(
                f"all cameras must share one resolution for the (camera, world, H, W) buffer; got {sorted(sizes)}"
            )
        self.names = list(cameras)
        self.width, self.height = sizes.pop()
        self.num_worlds = model.world_count
        device = model.device
        self.model = model
        self.sensor = newton.sensors.SensorCamera(model, load_textures=False)
        n_cams = len(self.names)
        self._depth = wp.zeros((n_cams * self.num_worlds, self.height, self.width), dtype=wp.float32, device=device)
        self._rays = []
        self._mounts = []
        self._bodies = []
        self._transforms = []
        self._ranges = []
        self._configs = []
        for i, name in enumerate(self.names):
            cam = cameras[name]
            fx, fy, cx, cy = pinhole_intrinsics(cam)
            self._rays.append(
                newton.sensors.SensorCamera.compute_camera_rays_pinhole_opencv(
                    cam.width, cam.height, fx, fy, cx, cy, device=device
                )
            )
            self._mounts.append(camera_mount_transform(cam))
            self._bodies.append(wp.array(body_idx[name].astype(np.int32), dtype=wp.int32, device=device))
            self._transforms.append(wp.zeros(self.num_worlds, dtype=wp.transformf, device=device))
            self._ranges.append((float(cam.min_range), float(cam.max_range)))
            # Rays stop at the sensor's range (anything farther reads invalid anyway). max_distance
            # is along the ray, the range along the optical axis: the corner rays are the longest.
            corner = math.sqrt(1.0 + (cx / fx) ** 2 + (cy / fy) ** 2)
            self._configs.append(
                dataclasses.replace(
                    self.sensor.default_render_config, max_distance=float(cam.max_range) * corner * 1.01, enable_particles=False
                )
            )
        if render is not None:
            self.set_render(render)
        self._views = [self._depth[i * self.num_worlds : (i + 1) * self.num_worlds] for i in range(n_cams)]
        self.depth = wp.to_torch(self._depth).view(n_cams, self.num_worlds, self.height, self.width)
        """(camera, world, H, W) float32 depth [m] along the optical axis; 0 = invalid. Zero-copy."""

    def set_render(self, render: RayTraceCfg) -> None:
        """Use ``render``'s thread order, tile and block size for every camera from the next render on.

        A new order or tile compiles a render kernel of its own on first use; a captured render graph
        keeps the launch it was recorded with.
        """
        check_render(render)
        order, tile = str(render.order), [int(v) for v in render.tile]
        self._configs = [
            dataclasses.replace(c, render_order=RENDER_ORDERS[order], tile_width=tile[0], tile_height=tile[1],
                                block_dim=int(render.block_dim))
            for c in self._configs
        ]

    def depth_view(self, name: str) -> wp.array:
        """(N, H, W) Warp view of camera ``name``'s depth (shares memory with :attr:`depth`)."""
        return self._views[self.names.index(name)]

    def transforms_view(self, name: str) -> wp.array:
        """(N,) Warp array of camera ``name``'s world poses as of the last render."""
        return self._transforms[self.names.index(name)]

    def camera_transforms(self, name: str) -> torch.Tensor:
        """(N, 7) world pose of camera ``name`` (xyz + quat xyzw) as of the last render. Zero-copy."""
        return wp.to_torch(self._transforms[self.names.index(name)])

    def render(self, state: newton.State) -> None:
        """Refit the shape BVH to ``state`` and render every camera into :attr:`depth`."""
        self.model.bvh_refit_shapes(state)
        for i in range(len(self.names)):
            wp.launch(
                compose_mount_transforms,
                dim=self.num_worlds,
                inputs=[state.body_q, self._bodies[i], self._mounts[i]],
                outputs=[self._transforms[i]],
                device=self.model.device,
            )
            self.sensor.update(
                state, self._transforms[i], self._rays[i], forward_depth_image=self._views[i], render_config=self._configs[i]
            )
            lo, hi = self._ranges[i]
            wp.launch(
                depth_valid_range,
                dim=(self.num_worlds, self.height, self.width),
                inputs=[self._views[i], lo, hi],
                device=self.model.device,
            )
