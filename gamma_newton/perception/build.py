"""Build the perception pieces of an env from config: the RoI extractor and the grasp predictor."""

from __future__ import annotations

from omegaconf import OmegaConf

from gamma_newton.perception.antipodal import AntipodalPredictor
from gamma_newton.perception.grasps import GraspBatch
from gamma_newton.perception.oracle import OraclePredictor
from gamma_newton.perception.roi import RoiExtractor
from gamma_newton.sensors.depth import pinhole_intrinsics

__all__ = ["PREDICTORS", "antipodal_from_config", "make_predictor", "make_roi", "perception_camera", "roi_from_config", "roi_max_range"]


def roi_from_config(num_worlds: int, cam, perception, device: str) -> RoiExtractor:
    """RoI extractor for depth images of camera config ``cam`` with the ``perception`` settings."""
    return RoiExtractor(num_worlds, cam.height, cam.width, pinhole_intrinsics(cam), radius=perception.roi_radius,
                        max_points=perception.roi_max_points, max_range=roi_max_range(cam, perception),
                        normal_max_jump=perception.normal_max_jump, contour_normals=perception.contour_normals,
                        device=device)


def roi_max_range(cam, perception) -> float:
    """Depth [m] beyond which a pixel is not an RoI point: ``perception.roi_max_range`` where set
    (at most the camera's ``max_range``), else the camera's ``max_range``."""
    limit = perception.get("roi_max_range")  # absent from configs saved before it existed
    if limit is None:
        return float(cam.max_range)
    if not float(limit) > float(cam.min_range):
        raise ValueError(f"perception.roi_max_range={limit} m must exceed the camera's min_range ({cam.min_range} m); "
                         f"null keeps the camera's max_range ({cam.max_range} m)")
    return min(float(limit), float(cam.max_range))


def antipodal_from_config(geometry, grasp, device: str) -> AntipodalPredictor:
    """The antipodal predictor for gripper ``geometry`` with the ``grasp`` (``grasp=antipodal``) settings."""
    return AntipodalPredictor(
        geometry, device, friction=grasp.friction, num_angles=grasp.num_angles,
        approach_spread_deg=grasp.approach_spread_deg, min_width=grasp.min_width, clearance=grasp.clearance,
        contact_offsets=list(grasp.contact_offsets), crease_angle_deg=grasp.crease_angle_deg,
        face_radius=grasp.face_radius, planar_angle_deg=grasp.planar_angle_deg,
        silhouette_inset=grasp.silhouette_inset,
    )


def perception_camera(env, perception):
    """The camera config the RoI is taken from: ``perception.camera`` of the robot, at
    ``perception.render_size`` when set (same mount and fields of view)."""
    if env.cameras is None or perception.camera not in env.cameras.names:
        raise ValueError(f"perception.camera={perception.camera!r} needs that depth camera; env cameras: "
                         f"{env.cameras.names if env.cameras else 'off (env.cameras=false)'}")
    cam = env.cfg.robot.cameras[perception.camera]
    size = perception.get("render_size")
    if size is None:
        return cam
    if len(size) != 2 or min(int(v) for v in size) < 1:
        raise ValueError(f"perception.render_size={list(size)}; give [width, height] in pixels, or null to take "
                         f"the RoI from the camera's observation image")
    return OmegaConf.merge(cam, {"width": int(size[0]), "height": int(size[1])})


def make_roi(env, perception) -> RoiExtractor:
    """RoI extractor for ``env``'s ``perception.camera`` (shapes and intrinsics from
    :func:`perception_camera`)."""
    return roi_from_config(env.num_envs, perception_camera(env, perception), perception, env.device)


def _oracle(env, grasp, ground_truth=None):
    params = dict(facing_angle_deg=grasp.facing_angle_deg, position_noise=grasp.position_noise,
                  rotation_noise_deg=grasp.rotation_noise_deg, outlier_fraction=grasp.outlier_fraction,
                  outlier_radius=grasp.outlier_radius, max_tries=grasp.max_tries, seed=int(env.cfg.seed))
    if ground_truth is None:
        return OraclePredictor.for_env(env, **params)
    return OraclePredictor(ground_truth, **params)


def _antipodal(env, grasp, ground_truth=None):  # sees the RoI only
    return antipodal_from_config(env.cfg.robot.gripper_geometry, grasp, env.device)


PREDICTORS = {"antipodal": _antipodal, "oracle": _oracle}
"""Grasp predictors by ``grasp.name``; each builder takes (env, grasp config, ground truth or None)."""


def make_predictor(env, grasp, ground_truth=None) -> tuple[object, GraspBatch]:
    """The configured predictor and its output batch (N, grasp.capacity). ``ground_truth``: the env's
    packed :class:`GroundTruthGrasps`, shared with a predictor that reads it (the oracle) instead of
    loading it again."""
    if grasp is None or grasp.name not in PREDICTORS:
        name = None if grasp is None else grasp.name
        raise ValueError(f"unknown grasp predictor {name!r}; available: {', '.join(sorted(PREDICTORS))}")
    return PREDICTORS[grasp.name](env, grasp, ground_truth), GraspBatch.allocate(env.num_envs, grasp.capacity, env.device)
