"""What the GAMMA task measures at a grasp call: the gripper against the target's ground-truth grasps
(GraspSR, and the ``ground_truth_grasp`` reward term), the grasp-call diagnosis (the gripper's
errors to the ground truth and to the valid fused grasps, and the fused set's precision), and the
episode metrics (success, GazeSR, GraspSR, LiftSR) with their running statistics.

Kernels: ``gamma_newton/perception/match_kernels.py`` (float64 references in ``tests/test_success.py``)."""

from __future__ import annotations

import math

import torch
import warp as wp

from gamma_newton.mdp.observations import gaze_success
from gamma_newton.mdp.stats import EpisodeStats
from gamma_newton.perception.fusion import ERROR_NAMES
from gamma_newton.perception.match_kernels import (GROUND_TRUTH_CHUNKS, fused_grasp_precision, ground_truth_errors,
                                                   init_errors)

__all__ = ["AT_CALL", "CallMetrics", "DIAGNOSIS", "GraspCallTests"]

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
        self.call_mask = torch.zeros(n, dtype=torch.int32, device=d)
        """(N,) int32: the worlds that call the grasp this step (:meth:`begin`)."""
        self.call_mask_wp = wp.from_torch(self.call_mask)
        self._fused_errors_at: tuple[float, float] | None = None
        """The tolerances the fusion's gripper errors of this step were computed with (None: not yet)."""
        self.diagnosis = {k: torch.full((n,), math.inf, device=d) for k in DIAGNOSIS}
        """Each world's diagnosis of its last episode end (read at ``episode_end``)."""
        self.diagnosis["fused_precision"].fill_(math.nan)
        self._everywhere = torch.zeros((len(ERROR_NAMES), n), device=d)
        self._everywhere_wp = tuple(wp.from_torch(row) for row in self._everywhere)
        self._no_mask = wp.empty(0, dtype=wp.int32, device=d)

    def begin(self, calls: torch.Tensor) -> None:
        """Start a step's tests: ``calls`` (N,) bool, the worlds that call the grasp (and did not blow up)."""
        self.call_mask.copy_(calls)
        self._fused_errors_at = None

    def fused_match(self, gripper_wp, distance: float, angle: float) -> torch.Tensor:
        """(N,) bool: the gripper within ``distance`` [m] and ``angle`` [rad] of a valid fused grasp, in
        the worlds that call the grasp this step (the reward's ``fused_match``)."""
        errors = self.fusion.gripper_errors(gripper_wp, distance, angle, self.call_mask_wp)
        self._fused_errors_at = (float(distance), float(angle))
        return errors["angle_within"] <= angle

    def on_ground_truth(self, gripper_wp) -> torch.Tensor:
        """(N,) bool: the gripper (``gripper_wp`` (N,) wp.transform, the grasp frame) within GraspSR's
        tolerances of a ground-truth grasp of the target, in the worlds that call this step."""
        self._ground_truth_errors(gripper_wp, self.call_mask_wp, self._errors_wp)
        return self.errors["angle_within"] <= self.angle

    def errors_everywhere(self, gripper_wp) -> torch.Tensor:
        """(4, N) the gripper's errors to the target's ground truth in every world, whether it calls or
        not (``ERROR_NAMES`` order: min_distance [m], angle_within [rad], min_angle [rad],
        distance_within [m]; +inf where no grasp qualifies). A view of a buffer the next call
        overwrites; the call-step errors (:attr:`errors`) are left alone."""
        self._ground_truth_errors(gripper_wp, self._no_mask, self._everywhere_wp)
        return self._everywhere

    def _ground_truth_errors(self, gripper_wp, world_mask, outputs) -> None:
        """The four errors of ``gripper_wp`` against the targets' ground truth into ``outputs`` (four (N,)
        arrays), in the worlds of ``world_mask`` (empty: all), at GraspSR's tolerances."""
        gt, sim = self.ground_truth, self.sim
        wp.launch(init_errors, dim=sim.num_envs, inputs=list(outputs), device=sim.device)
        wp.launch(ground_truth_errors, dim=(sim.num_envs, GROUND_TRUTH_CHUNKS),
                  inputs=[gt.position, gt.quat, gt.type_start, gt.slot_type, sim._target_slot, sim._obj_body_idx,
                          sim.state_0.body_q, gripper_wp, world_mask, self.distance, self.angle,
                          int(self.fusion.symmetric), GROUND_TRUTH_CHUNKS],
                  outputs=list(outputs), device=sim.device)

    def record(self, gripper_wp, calls: torch.Tensor, at_call: torch.Tensor) -> None:
        """Keep the diagnosis of the worlds whose episode is measured this step (``at_call`` (N,) bool:
        a call or the end without one) after :meth:`on_ground_truth`; ``calls`` (N,) bool: the worlds
        that call (and did not blow up). The fused errors are taken at GraspSR's tolerances."""
        call_mask_wp = self.call_mask_wp
        if self._fused_errors_at != (self.distance, self.angle):
            self.fusion.gripper_errors(gripper_wp, self.distance, self.angle, call_mask_wp)
        if self.precision:
            gt, sim, fusion = self.ground_truth, self.sim, self.fusion
            self._matched.zero_()
            wp.launch(fused_grasp_precision, dim=(sim.num_envs, fusion.capacity),
                      inputs=[gt.position, gt.quat, gt.type_start, gt.slot_type, sim._target_slot, sim._obj_body_idx,
                              sim.state_0.body_q, fusion._position, fusion._quat, fusion._valid, call_mask_wp,
                              self.distance, self.angle, int(fusion.symmetric)],
                      outputs=[self._matched], device=sim.device)
            precision = wp.to_torch(self._matched).float() / fusion.num_valid.float()  # NaN: none valid
            kept = self.diagnosis["fused_precision"]
            kept.copy_(torch.where(calls, precision, torch.where(at_call, math.nan, kept)))
        # In place: a world's diagnosis is kept from its call to its episode's end, steps later.
        for key in ERROR_NAMES:
            for kept, now in ((self.diagnosis[f"gt_{key}"], self.errors[key]),
                              (self.diagnosis[f"fused_{key}"], self.fusion.errors[key])):
                kept.copy_(torch.where(at_call, now, kept))

    def at_episode_end(self, no_call: torch.Tensor) -> dict[str, torch.Tensor]:
        """The diagnosis for ``extras["episode_end"]``: +inf (NaN for the precision) where a world's
        episode ended without a measurement (``no_call`` (N,) bool: a blow-up before the call)."""
        return {k: torch.where(no_call, torch.full_like(v, math.nan if k == "fused_precision" else math.inf), v)
                for k, v in self.diagnosis.items()}


AT_CALL = ("success", "gaze_sr", "grasp_sr", "episode_steps", "top_level", "success_top_level")
"""The metrics measured at each episode's grasp call (or its end without one); ``top_level`` and
``success_top_level`` feed the curriculum's log."""


class CallMetrics:
    """Each world's episode metrics, measured on the state at its grasp call or at the end without
    one (a time-out: no success, no GraspSR), and their means over the last ``task.stats_window``
    episodes (:class:`EpisodeStats`, no host sync).

    Success: the end-effector within ``task.success_radius`` of the target's current centre at the
    call; GazeSR: ``camera`` within ``task.gaze_distance`` of the target's centre and within
    ``task.gaze_angle_deg`` of pointing at it; GraspSR: :meth:`GraspCallTests.on_ground_truth`;
    LiftSR (with ``task.lift.enabled``): the lift test's."""

    def __init__(self, sim, task, camera: str, tests: GraspCallTests, curriculum):
        n, d = sim.num_envs, sim.device
        self.sim, self.tests, self.curriculum, self.camera = sim, tests, curriculum, camera
        self.success_radius = float(task.success_radius)
        self.gaze_distance, self.gaze_angle_deg = float(task.gaze_distance), float(task.gaze_angle_deg)
        self.values = {k: torch.zeros(n, device=d) for k in AT_CALL}
        """(N,) each: every world's metrics of its last measured episode."""
        self.stats = EpisodeStats(AT_CALL + (("lift_sr",) if task.lift.enabled else ()), int(task.stats_window), d)
        self._blowup_count = wp.to_torch(sim._blowup_count)

    def measure(self, at_call: torch.Tensor, calls: torch.Tensor, ee_distance: torch.Tensor,
                on_ground_truth: torch.Tensor) -> None:
        """Measure the worlds in ``at_call`` (N,) bool; ``calls`` (N,) bool the worlds that call,
        ``ee_distance`` (N,) the grasp point to the target's centre [m], ``on_ground_truth`` (N,) bool."""
        sim = self.sim
        success = (calls & (ee_distance < self.success_radius)).float()
        gaze = gaze_success(sim.cameras.camera_transforms(self.camera), sim.target_centre(), self.gaze_distance,
                            self.gaze_angle_deg)
        top = self.curriculum.at_top()
        for key, value in (("success", success), ("gaze_sr", gaze), ("grasp_sr", on_ground_truth.float()),
                           ("episode_steps", sim.episode_length_buf.float()), ("top_level", top),
                           ("success_top_level", success * top)):
            kept = self.values[key]  # in place: kept from the call to the episode's end (the lift test)
            kept.copy_(torch.where(at_call, value, kept))

    def record(self, done: torch.Tensor, lift_sr: torch.Tensor | None) -> dict[str, torch.Tensor]:
        """Add the episodes that end now (``done`` (N,) bool) to the statistics; returns every world's
        metrics (N,) each (with ``lift_sr`` where the lift test runs)."""
        metrics = {k: v.clone() for k, v in self.values.items()}  # the next steps update the values in place
        if lift_sr is not None:
            metrics["lift_sr"] = lift_sr.clone()
        self.stats.record(done, metrics)
        return metrics

    def log(self, reward_parts: dict, reward_sub_parts: dict) -> dict[str, torch.Tensor]:
        """rsl-rl's log of the step (device scalars): ``Episode/*`` means, the curriculum's, each
        weighted reward term's (and, with o2g, its two parts: which half pays, the graspability gain or
        the approach), the mean count of valid fused grasps, the worlds reset after a numeric
        blow-up since the start (a device counter; a blow-up never ends a run), and this step's
        worlds whose MuJoCo solve stopped at an iteration limit or dropped contacts or rows."""
        means = self.stats.means()
        log = {f"Episode/{k}": v for k, v in means.items() if k not in ("top_level", "success_top_level")}
        log.update(self.curriculum.log(means["top_level"], means["success_top_level"]))
        log.update({f"Reward/{k}": v.mean() for k, v in {**reward_parts, **reward_sub_parts}.items()})
        log["Perception/valid_fused_grasps"] = self.tests.fusion.num_valid.float().mean()
        log["Sim/blow_up_resets"] = self._blowup_count.float()
        overflow = self.sim.solver_overflow_counts
        log["Sim/iteration_limit_worlds"] = overflow[0].float()
        log["Sim/capacity_overflow_worlds"] = overflow[1].float()
        return log

    def episode_end(self, metrics: dict[str, torch.Tensor], no_call: torch.Tensor) -> dict[str, torch.Tensor]:
        """The metrics and the diagnosis for ``extras["episode_end"]``. A world that blew up before its
        grasp call (``no_call`` (N,) bool) has no measurement: its metrics read 0; one that blew up
        during the lift test keeps those of its call and fails the lift."""
        end = {k: torch.where(no_call, torch.zeros_like(v), v) for k, v in metrics.items()}
        end.update(self.tests.at_episode_end(no_call))
        return end
