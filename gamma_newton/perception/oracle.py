"""The ``oracle`` grasp predictor: ground-truth grasps of the target that face the camera, with
configurable pose noise and outliers (for ablations and fast training). It reads privileged
simulator state (the target's pose) instead of the RoI."""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from gamma_newton.perception.grasps import GraspBatch
from gamma_newton.perception.ground_truth import GroundTruthGrasps
from gamma_newton.perception.oracle_kernels import advance_seed, oracle_grasps

__all__ = ["OraclePredictor"]


class OraclePredictor:
    """Samples ground-truth grasps of each world's target object.

    Args:
        ground_truth: The worlds' ground-truth grasps (:class:`GroundTruthGrasps`); the oracle runs
            on their device.
        facing_angle_deg: A grasp faces the camera when its approach axis is within this angle of the
            camera-to-grasp direction.
        position_noise: Standard deviation of the position noise per axis [m].
        rotation_noise_deg: Standard deviation of the rotation-noise angle [deg].
        outlier_fraction: Share of slots replaced by random grasps around the RoI centre.
        outlier_radius: Radius of the ball outliers are drawn from [m].
        max_tries: Draws per slot to find a camera-facing grasp before leaving the slot empty.
        seed: RNG seed; advanced on the device after every call.
    """

    def __init__(
        self,
        ground_truth: GroundTruthGrasps,
        *,
        facing_angle_deg: float,
        position_noise: float,
        rotation_noise_deg: float,
        outlier_fraction: float,
        outlier_radius: float,
        max_tries: int = 16,
        seed: int = 0,
    ):
        if not 0.0 <= outlier_fraction <= 1.0:
            raise ValueError(f"outlier_fraction must be in [0, 1], got {outlier_fraction}")
        self.ground_truth = ground_truth
        self.device = device = ground_truth.device
        self._seed = wp.array(np.array([seed], dtype=np.int32), dtype=wp.int32, device=device)
        self.facing_cos = math.cos(math.radians(facing_angle_deg))
        self.position_noise = float(position_noise)
        self.rotation_noise = math.radians(rotation_noise_deg)
        self.outlier_fraction = float(outlier_fraction)
        self.outlier_radius = float(outlier_radius)
        self.max_tries = int(max_tries)

    @classmethod
    def for_env(cls, env, **params) -> OraclePredictor:
        """An oracle over ``env``'s object slots with the shipped ground truth of its robot's gripper."""
        return cls(GroundTruthGrasps.for_env(env, env.cfg.robot.gripper_name), **params)

    def predict_env(self, env, roi, out: GraspBatch, camera: str = "gripper") -> None:
        """:meth:`predict` for ``env``'s current state, seen from its ``camera`` (the oracle reads
        privileged state, not ``roi``; the argument keeps one signature for all predictors)."""
        self.predict(env.state_0.body_q, env._obj_body_idx, env._target_slot, env.cameras.transforms_view(camera),
                     env.p_goal_wp, out)

    def predict(
        self,
        body_q: wp.array,
        object_body: wp.array2d,
        target_slot: wp.array,
        camera_transforms: wp.array,
        centers: wp.array,
        out: GraspBatch,
    ) -> None:
        """Fill ``out`` (N, M) from the targets' poses (``body_q`` rows ``object_body[w, target_slot[w]]``)
        as seen from ``camera_transforms`` (N,); outliers gather around ``centers`` (N,) [m]."""
        gt = self.ground_truth
        wp.launch(
            oracle_grasps, dim=(out.num_worlds, out.capacity),
            inputs=[gt.position, gt.quat, gt.width, gt.score, gt.type_start, gt.slot_type, target_slot,
                    object_body, body_q, camera_transforms, centers, self._seed, self.facing_cos, self.position_noise,
                    self.rotation_noise, self.outlier_fraction, self.outlier_radius, self.max_tries],
            outputs=[out.position, out.quat, out.width, out.score], device=self.device,
        )
        wp.launch(advance_seed, dim=1, inputs=[self._seed], device=self.device)
