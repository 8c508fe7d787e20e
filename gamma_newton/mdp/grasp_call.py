"""What the GAMMA task measures at a grasp call: the gripper against the target's ground-truth grasps
(GraspSR, and the ``ground_truth_grasp`` reward term) and the grasp-call diagnosis (the gripper's
errors to the ground truth and to the valid fused grasps, and the fused set's precision).

Kernels: ``gamma_newton/perception/match_kernels.py`` (float64 references in ``tests/test_success.py``)."""

from __future__ import annotations

import math

import torch
import warp as wp

from gamma_newton.perception.fusion import ERROR_NAMES
from gamma_newton.perception.match_kernels import fused_grasp_precision, ground_truth_errors, init_errors

__all__ = ["DIAGNOSIS", "GraspCallTests"]

DIAGNOSIS = (*(f"{pre}_{name}" for pre in ("gt", "fused") for name in ERROR_NAMES), "fused_precision")
"""The grasp-call diagnosis in ``extras["episode_end"]``: the gripper's errors at the call against the
target's ground-truth grasps (``gt_``) and the valid fused grasps (``fused_``), each
``min_distance`` [m], ``angle_within`` (the smallest angle among grasps within GraspSR's distance)
[rad], ``min_angle`` [rad] and ``distance_within`` (among grasps within GraspSR's angle) [m]; +inf
where no grasp qualifies and at time-outs. ``fused_precision``: the share of the valid fused grasps
within GraspSR's tolerances of a ground-truth grasp, with ``task.call_diagnosis`` (NaN without it,
without valid fused grasps and at time-outs)."""


class GraspCallTests:
    """GraspSR's test and the diagnosis for ``num_envs`` worlds; buffers allocated once.

    ``tolerance``: GraspSR's [distance m, angle deg] (``task.grasp_sr_tolerance``); ``precision``: also
    measure the fused set's precision at each call (``task.call_diagnosis``; a loop over the target's
    ground-truth grasps per valid fused grasp)."""

    def __init__(self, sim, ground_truth, fusion, tolerance, precision: bool):
        n, d = sim.num_envs, sim.device
        self.sim, self.ground_truth, self.fusion = sim, ground_truth, fusion
        self.distance, self.angle = float(tolerance[0]), math.radians(float(tolerance[1]))
        self.precision = bool(precision)
        self._errors_wp = tuple(wp.zeros(n, dtype=wp.float32, device=d) for _ in ERROR_NAMES)
        self.errors = dict(zip(ERROR_NAMES, (wp.to_torch(a) for a in self._errors_wp)))
        """The gripper's errors to the ground truth of this step's calls (+inf elsewhere)."""
        self._matched = wp.zeros(n, dtype=wp.int32, device=d)
        self.diagnosis = {k: torch.full((n,), math.inf, device=d) for k in DIAGNOSIS}
        """Each world's diagnosis of its last episode end (read at ``episode_end``)."""
        self.diagnosis["fused_precision"].fill_(math.nan)

    def on_ground_truth(self, gripper_wp, call_mask_wp) -> torch.Tensor:
        """(N,) bool: the gripper (``gripper_wp`` (N,) wp.transform, the grasp frame) within GraspSR's
        tolerances of a ground-truth grasp of the target, in the worlds where ``call_mask_wp`` is set."""
        gt, sim = self.ground_truth, self.sim
        wp.launch(init_errors, dim=sim.num_envs, inputs=list(self._errors_wp), device=sim.device)
        wp.launch(ground_truth_errors, dim=sim.num_envs,
                  inputs=[gt.position, gt.quat, gt.type_start, gt.slot_type, sim._target_slot, sim._obj_body_idx,
                          sim.state_0.body_q, gripper_wp, call_mask_wp, self.distance, self.angle,
                          int(self.fusion.symmetric)],
                  outputs=list(self._errors_wp), device=sim.device)
        return self.errors["angle_within"] <= self.angle

    def record(self, calls: torch.Tensor, at_call: torch.Tensor, call_mask_wp) -> None:
        """Keep the diagnosis of the worlds whose episode is measured this step (``at_call`` (N,) bool:
        a call or a time-out) after :meth:`on_ground_truth`; ``calls`` (N,) bool: the worlds that call
        (and did not blow up). The fused errors are the fusion's of this step's tolerances."""
        if self.precision:
            gt, sim, fusion = self.ground_truth, self.sim, self.fusion
            self._matched.zero_()
            wp.launch(fused_grasp_precision, dim=(sim.num_envs, fusion.capacity),
                      inputs=[gt.position, gt.quat, gt.type_start, gt.slot_type, sim._target_slot, sim._obj_body_idx,
                              sim.state_0.body_q, fusion._position, fusion._quat, fusion._valid, call_mask_wp,
                              self.distance, self.angle, int(fusion.symmetric)],
                      outputs=[self._matched], device=sim.device)
            precision = wp.to_torch(self._matched).float() / fusion.num_valid.float()  # NaN: none valid
            self.diagnosis["fused_precision"] = torch.where(
                calls, precision, torch.where(at_call, math.nan, self.diagnosis["fused_precision"]))
        for key in ERROR_NAMES:
            self.diagnosis[f"gt_{key}"] = torch.where(at_call, self.errors[key], self.diagnosis[f"gt_{key}"])
            self.diagnosis[f"fused_{key}"] = torch.where(at_call, self.fusion.errors[key], self.diagnosis[f"fused_{key}"])

    def at_episode_end(self, no_call: torch.Tensor) -> dict[str, torch.Tensor]:
        """The diagnosis for ``extras["episode_end"]``: +inf (NaN for the precision) where a world's
        episode ended without a measurement (``no_call`` (N,) bool: a blow-up before the call)."""
        return {k: torch.where(no_call, torch.full_like(v, math.nan if k == "fused_precision" else math.inf), v)
                for k, v in self.diagnosis.items()}
