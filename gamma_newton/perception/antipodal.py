"""The ``antipodal`` grasp predictor (default): antipodal point pairs in the RoI, in Warp."""

from __future__ import annotations

import math

import warp as wp

from gamma_newton.perception.antipodal_kernels import antipodal_grasps
from gamma_newton.perception.grasps import GraspBatch

__all__ = ["AntipodalPredictor"]


class AntipodalPredictor:
    """Pairs of opposing RoI points whose normals lie inside a friction cone, several approach
    directions about each pair's closing axis, rejected when the finger or palm volume would hold
    observed points. See :func:`~gamma_newton.perception.antipodal_kernels.antipodal_grasps`.

    Args:
        geometry: Gripper geometry (``robot.gripper_geometry``: max_opening, finger and palm boxes).
        device: Warp device.
        friction: Friction coefficient mu; the cone half angle is atan(mu).
        num_angles: Approach directions per pair (A); the batch capacity must be a multiple of it.
        approach_spread_deg: The directions cover +- this angle about the camera's viewing direction.
        min_width: Narrowest pair [m].
        clearance: Extra opening on each side and margin of the collision boxes [m].
        contact_offsets: Positions of the contacts' midpoint on the approach axis, tried in order
            per approach direction until the gripper fits [m] (0 = centred on the pads).
        crease_angle_deg: Drop a pair whose contact lies next to a flat visible face with a normal
            more than this far from perpendicular to the closing axis (the pair joins a box's
            edges); None: no crease test.
        face_radius: How far from a contact the flat face's points are looked for [m].
        planar_angle_deg: Two neighbouring face normals within this angle make a flat face.
        silhouette_inset: k: a pair is taken only when its width plus k times the pixel spacing
            at each contour contact fits the opening (the surface reaches up to a pixel past a
            silhouette pixel); 0: the width alone.
    """

    def __init__(self, geometry, device: str, *, friction: float, num_angles: int, approach_spread_deg: float,
                 min_width: float, clearance: float, contact_offsets=(0.0,), crease_angle_deg: float | None,
                 face_radius: float, planar_angle_deg: float, silhouette_inset: float):
        if friction <= 0 or num_angles < 1:
            raise ValueError(f"antipodal predictor needs friction > 0 and num_angles >= 1 (got {friction}, {num_angles})")
        self.geometry = geometry
        self.device = device
        self.cone_half_angle = math.atan(friction)
        self.num_angles = int(num_angles)
        self.approach_spread = math.radians(approach_spread_deg)
        self.min_width = float(min_width)
        self.clearance = float(clearance)
        offsets = [float(d) for d in contact_offsets]
        if not offsets or any(d < 0 or d >= geometry.finger_depth for d in offsets):
            raise ValueError(f"contact_offsets must be a non-empty list in [0, finger_depth={geometry.finger_depth}) m, "
                             f"got {offsets}")
        self.contact_offsets = wp.array(offsets, dtype=wp.float32, device=device)
        if crease_angle_deg is not None and not 0.0 < crease_angle_deg < 90.0:
            raise ValueError(f"crease_angle_deg must lie in (0, 90) degrees, or be null for no crease test; got {crease_angle_deg}")
        if face_radius <= 0 or not 0.0 < planar_angle_deg < 90.0:
            raise ValueError(f"face_radius must be > 0 m and planar_angle_deg in (0, 90); got {face_radius}, {planar_angle_deg}")
        self.crease_sine = 0.0 if crease_angle_deg is None else math.sin(math.radians(crease_angle_deg))
        self.face_radius = float(face_radius)
        self.cos_planar = math.cos(math.radians(planar_angle_deg))
        if silhouette_inset < 0:
            raise ValueError(f"silhouette_inset must be >= 0 (0: no inset), got {silhouette_inset}")
        self.silhouette_inset = float(silhouette_inset)

    def predict(self, points: wp.array2d, normals: wp.array2d, counts: wp.array, camera_transforms: wp.array,
                out: GraspBatch) -> None:
        """Grasps from RoI ``points``/``normals`` (N, P) with ``counts`` (N,) seen from ``camera_transforms`` (N,)."""
        if out.capacity % self.num_angles:
            raise ValueError(f"grasp capacity {out.capacity} must be a multiple of num_angles={self.num_angles}")
        g = self.geometry
        wp.launch(
            antipodal_grasps, dim=(out.num_worlds, out.capacity // self.num_angles),
            inputs=[points, normals, counts, camera_transforms, self.num_angles, self.cone_half_angle, self.min_width,
                    float(g.max_opening), self.clearance, self.approach_spread, float(g.finger_depth),
                    float(g.finger_width), float(g.finger_thickness), float(g.palm_depth), float(g.palm_width),
                    float(g.palm_height), float(g.tip_to_grasp), self.contact_offsets, self.crease_sine,
                    self.face_radius, self.cos_planar, self.silhouette_inset],
            outputs=[out.position, out.quat, out.width, out.score], device=self.device,
        )

    def predict_env(self, env, roi, out: GraspBatch, camera: str = "gripper") -> None:
        """:meth:`predict` on ``roi`` (an updated ``RoiExtractor``) of ``env``'s ``camera``."""
        self.predict(roi._points, roi._normals, roi._counts, env.cameras.transforms_view(camera), out)
