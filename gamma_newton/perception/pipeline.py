"""The per-frame perception chain of the paper (Sec. IV-A, IV-B) as one object: the RoI of one depth
camera, a grasp predictor on it, and optionally the fusion module the predictions go into.

The env, the fusion evaluation (``tools/eval_fusion.py``) and the predictor evaluation
(``tools/eval_predictor.py``) all run this object, so the three see the same chain.

    perception = PerceptionPipeline.from_config(env, cfg.perception, cfg.grasp, fusion=fusion)
    grasps = perception.perceive(env)   # RoI -> predict -> fusion insert; grasps: GraspBatch (N, M)

With ``perception.render_size`` the pipeline renders its camera itself, at that resolution, each
time it predicts: the RoI's points are then finer than the observation image's (the contacts of
a silhouette pair, and so the closing axis, are only as precise as the pixel grid).
"""

from __future__ import annotations

from gamma_newton.perception.antipodal import AntipodalPredictor
from gamma_newton.perception.build import make_predictor, perception_camera, roi_from_config
from gamma_newton.perception.grasps import GraspBatch

__all__ = ["PerceptionPipeline"]


class PerceptionPipeline:
    """RoI extractor + grasp predictor (+ fusion) of ``perception.camera``, allocated once.

    Attributes:
        camera: the camera's name in ``robot.cameras`` (``perception.camera``).
        roi: :class:`~gamma_newton.perception.roi.RoiExtractor` for that camera's resolution and
            intrinsics.
        predictor: the ``grasp.name`` predictor (``perception.build.PREDICTORS``).
        grasps: the predictor's output, a :class:`GraspBatch` of (N, grasp.capacity) slots,
            rewritten by every :meth:`predict`.
        fusion: the :class:`~gamma_newton.perception.fusion.GraspFusion` that :meth:`perceive`
            inserts into, or None (predictions only).
        cameras: the pipeline's own :class:`~gamma_newton.sensors.depth.DepthCameras` of that one
            camera at ``perception.render_size``, or None (the RoI reads the env's image).
    """

    def __init__(self, camera: str, roi, predictor, grasps: GraspBatch, fusion=None, cameras=None):
        self.camera = camera
        self.roi = roi
        self.predictor = predictor
        self.grasps = grasps
        self.fusion = fusion
        self.cameras = cameras

    @classmethod
    def from_config(cls, env, perception, grasp, fusion=None, ground_truth=None) -> PerceptionPipeline:
        """Build for ``env`` (a MobileManipEnv with cameras) from the ``perception`` and ``grasp``
        config sections; ``fusion`` (optional) receives the predictions in :meth:`perceive`;
        ``ground_truth`` (optional) is the env's packed ground truth, for a predictor that reads it."""
        cam = perception_camera(env, perception)
        roi = roi_from_config(env.num_envs, cam, perception, env.device)
        cameras = None
        if perception.get("render_size") is not None:
            from gamma_newton.sensors.depth import DepthCameras

            cameras = DepthCameras(env.model, {perception.camera: cam},
                                   {perception.camera: env.world.layout.camera_body_idx[perception.camera]},
                                   render=env.cfg.sim.render)
        predictor, grasps = make_predictor(env, grasp, ground_truth)
        return cls(perception.camera, roi, predictor, grasps, fusion, cameras)

    def predict(self, env) -> GraspBatch:
        """RoI of the camera's current depth image around each world's p_goal, then the predictor on
        it; returns :attr:`grasps` (rewritten in place; score 0 = empty slot). Reads the depth that
        ``env`` rendered last, or renders :attr:`cameras` at ``env``'s current state first;
        allocates nothing."""
        cameras = env.cameras
        if self.cameras is not None:
            self.cameras.render(env.state_0)
            cameras = self.cameras
        self.roi.update(cameras.depth_view(self.camera), cameras.transforms_view(self.camera), env.p_goal_wp)
        self.predictor.predict_env(env, self.roi, self.grasps, self.camera)
        return self.grasps

    def predict_views(self, depth, camera_transforms, centers) -> GraspBatch:
        """RoI and predictor on explicit inputs, without an env (the deployment runtime): ``depth``
        (N, H, W) [m] wp.array3d (0 = invalid), ``camera_transforms`` (N,) wp.transform, the camera's
        world poses (Newton convention: looks along local -Z, +Y up), ``centers`` (N,) wp.vec3 p_goal
        [m]. Only for a predictor that sees the RoI alone (``antipodal``); returns :attr:`grasps`."""
        if not isinstance(self.predictor, AntipodalPredictor):
            raise ValueError(f"grasp predictor {type(self.predictor).__name__} reads the simulation; outside it "
                             f"use one that sees only the RoI (grasp=antipodal)")
        self.roi.update(depth, camera_transforms, centers)
        self.predictor.predict(self.roi._points, self.roi._normals, self.roi._counts, camera_transforms, self.grasps)
        return self.grasps

    def perceive(self, env) -> GraspBatch:
        """:meth:`predict`, then insert the predictions into :attr:`fusion` (when set). With the env's
        phase timer on (benches), the two halves are timed as "perception" and "fusion"."""
        timer = env.timer
        with timer.phase("perception"):
            grasps = self.predict(env)
        if self.fusion is not None:
            with timer.phase("fusion"):
                self.fusion.insert(grasps)
        return grasps
