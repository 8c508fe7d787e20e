"""The GAMMA task as an rsl-rl vectorized env: simulation, perception, fusion, observations,
rewards and terminations, all worlds at once on one device.

One ``step(actions)``:

1. physics and both depth cameras (:class:`MobileManipEnv`); worlds that blew up are reset there;
2. every ``task.grasp_every`` steps (``fusion.predict_every`` where set; 1 without fusion): RoI of
   the gripper depth, grasp predictor, fusion insert;
3. D_gg of the gripper pose, reward terms (``conf/reward/*.yaml``);
4. episodes end at the grasp call (gripper action > ``task.grasp_action_threshold``) or at t_max;
   success, GazeSR and GraspSR are measured on the state at that moment, then the worlds reset;
5. observations of the next step (TensorDict: ``grasp`` (N, 128, 10), ``depth`` (N, 2, H, W),
   ``state`` (N, D)).

Nothing here allocates per step or waits for the host, except the logging statistics that rsl-rl
reads.
"""

from __future__ import annotations

import math

import torch
import warp as wp
from tensordict import TensorDict

from gamma_newton.config import GraspFrame, GraspObservation
from gamma_newton.envs.mm_env import MobileManipEnv
from gamma_newton.mdp.observations import (StateContext, check_state_terms, gaze_success, grasp_features,
                                           reach_features, state_layout, state_observation)
from gamma_newton.mdp.rewards import RewardContext, make_reward
from gamma_newton.mdp.curriculum import SpawnCurriculum
from gamma_newton.mdp.grasp_call import DIAGNOSIS, GraspCallTests
from gamma_newton.mdp.stats import EpisodeStats
from gamma_newton.envs.lift_test import LiftTest
from gamma_newton.perception.ground_truth import GroundTruthGrasps
from gamma_newton.perception.pipeline import PerceptionPipeline
from gamma_newton.perception.fusion import REWARD_SCORES, GraspFusion
from gamma_newton.utils.quaternions import quat_conjugate, quat_multiply, quat_rotate, uniform_quaternions

__all__ = ["DIAGNOSIS", "GammaEnv"]  # DIAGNOSIS: gamma_newton.mdp.grasp_call's, re-exported

GRASP_OBSERVATIONS = tuple(GraspObservation)


class GammaEnv:
    """rsl-rl 5.5.1 VecEnv of the GAMMA task. ``cfg`` is the composed Hydra config (``conf/config.yaml``
    with ``reward``, ``task``, ``fusion`` and ``grasp`` groups); ``episodes`` = (scenes, episodes[w][k])
    plays a stored evaluation set (``gamma_newton/eval/episodes.py``) instead of generated episodes.

    With ``task.lift.enabled`` (evaluation) a grasp call does not end the episode at once: the env
    takes over that world's actions, closes the gripper, lifts the grasp frame by ``task.lift.height``
    and holds it, then ends the episode; LiftSR is 1 when the target rose at least
    ``task.lift.min_rise``. Success, GazeSR and GraspSR are always measured at the grasp call.
    ``extras["episode_end"]`` holds, after every step, the worlds whose episode ended (``done``) and
    their metrics (N,) each; the tensors are reused, so read them before the next step."""

    def __init__(self, cfg, *, device: str | None = None, episodes=None):
        if cfg.get("reward") is None or cfg.get("task") is None or cfg.get("grasp") is None:
            raise ValueError("GammaEnv needs the reward, task and grasp config groups (e.g. reward=o2g grasp=antipodal)")
        if cfg.reward.grasp_observation not in GRASP_OBSERVATIONS:
            raise ValueError(f"reward.grasp_observation={cfg.reward.grasp_observation!r}; "
                             f"available: {', '.join(GRASP_OBSERVATIONS)}")
        if cfg.reward.fused_score not in REWARD_SCORES:
            raise ValueError(f"reward.fused_score={cfg.reward.fused_score!r}; available: sum (the paper's fused "
                             f"score) or mean (the fused score per merged prediction)")
        self.reward = make_reward(cfg.reward.terms)
        self.sim = MobileManipEnv(cfg, device=device, episodes=episodes, curriculum=cfg.task.get("curriculum"))
        if self.sim.cameras is None:
            raise ValueError("the GAMMA task needs the depth cameras (env.cameras=true)")
        self.cfg = cfg
        self.device = self.sim.device
        self.num_envs = self.sim.num_envs
        self.num_actions = self.sim.num_actions
        self.max_episode_length = self.sim.max_episode_length
        task = cfg.task
        every = cfg.fusion.get("predict_every")
        self.grasp_every = int(task.grasp_every if every is None else every)
        if self.grasp_every < 1:
            raise ValueError(f"the grasp prediction period must be >= 1 policy step (task.grasp_every, or "
                             f"fusion.predict_every where set), got {self.grasp_every}")
        if task.grasp_frame not in tuple(GraspFrame):
            raise ValueError(f"task.grasp_frame={task.grasp_frame!r}; available: {', '.join(GraspFrame)}")
        self.use_fused = cfg.reward.grasp_observation == "fused"
        self.state_terms = check_state_terms(task.state)
        """The state vector's terms in order (``task.state``); :attr:`state_layout` gives their widths."""
        self.state_widths: list[int] = []
        n, d = self.num_envs, self.device
        self.build_timer = self.sim.build_timer
        self.build_timer.begin("task")

        # Ground truth of every object type, packed once: GraspSR, the diagnosis, the oracle predictor
        # and the oracle policy read it.
        self.ground_truth = GroundTruthGrasps.for_env(self.sim, cfg.robot.gripper_name)
        self.fusion = GraspFusion.from_config(n, d, cfg.fusion, seed=int(cfg.seed), reward_score=cfg.reward.fused_score)
        self.fusion.reset(self.sim.p_goal_wp)
        self.perception = PerceptionPipeline.from_config(self.sim, cfg.perception, cfg.grasp, fusion=self.fusion,
                                                         ground_truth=self.ground_truth)
        self.camera = cfg.perception.camera
        lay = self.sim.world.layout
        self._grasp_body = torch.as_tensor(lay.grasp_body_idx, dtype=torch.long, device=d)
        self._base_body = torch.as_tensor(lay.base_body_idx, dtype=torch.long, device=d)
        self._grasp_offset = torch.tensor(list(cfg.robot.grasp_offset), dtype=torch.float32, device=d)
        self._reach_quats = uniform_quaternions(cfg.fusion.num_samples, seed=int(cfg.seed), device=d)

        # Per-step buffers (reused; rsl-rl reads them).
        self._gripper = torch.zeros((n, 7), device=d)
        self._gripper_wp = wp.from_torch(self._gripper, dtype=wp.transform)
        self._done_wp = wp.zeros(n, dtype=wp.bool, device=d)
        self._call_mask = torch.zeros(n, dtype=torch.int32, device=d)
        self._call_mask_wp = wp.from_torch(self._call_mask)
        self._fused_errors_at: tuple[float, float] | None = None
        """The tolerances the fused errors of this step were computed with (None: not yet)."""
        self.prev_actions = torch.zeros((n, self.num_actions), device=d)
        self.prev_score_sum = torch.zeros(n, device=d)
        self.prev_gripper_distance = torch.full((n,), math.inf, device=d)
        self.prev_ee_distance = torch.zeros(n, device=d)
        self.common_step = 0
        self.lift_test = bool(task.lift.enabled)
        self.lift = LiftTest(self.sim, task.lift, float(cfg.robot.arm_action_scale), self.num_actions) if self.lift_test else None
        """The lift test after each grasp call (evaluation), or None."""
        self.kinematics = self.lift.kinematics if self.lift_test else None
        self._not_lifting = torch.zeros(n, dtype=torch.bool, device=d)
        at_call = ("success", "gaze_sr", "grasp_sr", "episode_steps", "top_level", "success_top_level")
        self._at_call = {k: torch.zeros(n, device=d) for k in at_call}
        self.call_tests = GraspCallTests(self.sim, self.ground_truth, self.fusion, task.grasp_sr_tolerance,
                                         precision=bool(task.get("call_diagnosis", False)))
        self.diagnosis_keys = DIAGNOSIS
        """Keys of the grasp-call diagnosis in ``extras["episode_end"]`` (the eval runner records them)."""
        self.curriculum = SpawnCurriculum(self.sim.curriculum_level, self.sim.curriculum_levels, int(cfg.seed))
        self.stats = EpisodeStats(at_call + (("lift_sr",) if self.lift_test else ()), int(task.stats_window), d)
        self.extras: dict = {}
        self._blowup_count = wp.to_torch(self.sim._blowup_count)
        self._update_gripper()
        self.build_timer.end("task")
        self.prev_ee_distance.copy_(self._ee_distance())
        self._obs = self._observe()

    # -------------------------------------------------------------------------------------- #
    @property
    def episode_length_buf(self) -> torch.Tensor:
        return self.sim.episode_length_buf

    @episode_length_buf.setter
    def episode_length_buf(self, value: torch.Tensor) -> None:
        # rsl-rl may randomise the episode starts by assigning this buffer.
        self.sim.episode_length_buf = value

    def state_dict(self) -> dict:
        """Training state beyond the policy, for checkpoints: the curriculum's levels."""
        return self.curriculum.state_dict()

    def load_state_dict(self, state: dict) -> str | None:
        """Restore :meth:`state_dict`; returns a note saying how the curriculum levels were set."""
        return self.curriculum.load_state_dict(state)

    @property
    def state_layout(self) -> list[str]:
        """``name[k]`` of each state term, in the state vector's order."""
        return state_layout(self.state_terms, self.state_widths)

    def get_observations(self) -> TensorDict:
        return self._obs

    # -------------------------------------------------------------------------------------- #
    def _update_gripper(self) -> None:
        """Grasp-frame pose of every gripper (world), into ``self._gripper`` (N, 7)."""
        body = self.sim.body_q[self._grasp_body]
        q = body[:, 3:]
        self._gripper[:, :3] = body[:, :3] + quat_rotate(q, self._grasp_offset.expand(self.num_envs, 3))
        self._gripper[:, 3:] = q

    def _ee_distance(self) -> torch.Tensor:
        """(N,) end-effector (grasp point) to the target's current centre [m]: a pushed target moves
        its goal with it (success, ReachMM's progress and ``failed_call`` read this)."""
        return torch.linalg.norm(self._gripper[:, :3] - self.sim.target_centre(), dim=-1)

    def _perceive(self) -> None:
        self.perception.perceive(self.sim)

    def _fused_match(self, distance: float, angle: float) -> torch.Tensor:
        """(N,) bool: the gripper within ``distance`` [m] and ``angle`` [rad] of a valid fused grasp, in
        the worlds that call the grasp this step (the reward's ``fused_match``)."""
        errors = self.fusion.gripper_errors(self._gripper_wp, distance, angle, self._call_mask_wp)
        self._fused_errors_at = (float(distance), float(angle))
        return errors["angle_within"] <= angle

    def _gaze_success(self) -> torch.Tensor:
        cam = self.sim.cameras.camera_transforms(self.camera)
        return gaze_success(cam, self.sim.target_centre(), float(self.cfg.task.gaze_distance),
                            float(self.cfg.task.gaze_angle_deg))

    def _observe(self) -> TensorDict:
        n = self.num_envs
        sim = self.sim
        base = sim.body_q[self._base_body]
        base_inv_q = quat_conjugate(base[:, 3:])
        to_frame = self.cfg.task.grasp_frame == "base"

        def local_pose(p, q):
            if not to_frame:
                return p, q
            rel = p - base[:, None, :3] if p.dim() == 3 else p - base[:, :3]
            bq = base_inv_q[:, None].expand(-1, p.shape[1], 4) if p.dim() == 3 else base_inv_q
            return quat_rotate(bq, rel), quat_multiply(bq, q)

        reach = reach_features(sim.p_goal, self._reach_quats, float(self.cfg.task.reach_score), local_pose)
        if self.use_fused:
            sample = self.fusion.sample()
            fused = grasp_features(sample["position"], sample["quat_xyzw"], sample["score"], local_pose)
            has = (self.fusion.num_valid > 0)[:, None, None]
            grasp = torch.where(has, fused, reach)
        else:
            grasp = reach
        depth = sim.depth.permute(1, 0, 2, 3) / float(self.cfg.task.depth_scale)
        grip_p, grip_q = local_pose(self._gripper[:, :3], self._gripper[:, 3:])
        goal_p, _ = local_pose(sim.p_goal, self._gripper[:, 3:])
        ctx = StateContext(sim=sim, gripper_position=grip_p, gripper_quat=grip_q, goal_position=goal_p,
                           previous_actions=self.prev_actions, max_episode_length=self.max_episode_length)
        state, self.state_widths = state_observation(self.state_terms, ctx)
        return TensorDict({"grasp": grasp, "depth": depth.contiguous(), "state": state}, batch_size=[n], device=self.device)

    # -------------------------------------------------------------------------------------- #
    def step(self, actions: torch.Tensor):
        sim = self.sim
        actions = actions.clamp(-1.0, 1.0)
        lifting = self.lift.lifting if self.lift_test else self._not_lifting
        if self.lift_test:
            actions = torch.where(lifting[:, None], self.lift.actions(self._gripper), actions)
        sim.step(actions, auto_reset=False)
        blown = sim.blown_up.bool()
        if self.common_step % self.grasp_every == 0:
            self._perceive()
        self.common_step += 1

        timer = sim.timer
        with timer.phase("d_gg"):
            self._update_gripper()
            distance = self.fusion.gripper_distance(self._gripper_wp)
            ee_distance = self._ee_distance()
        grasp_called = actions[:, -1] > float(self.cfg.task.grasp_action_threshold)
        calls = grasp_called & ~lifting
        time_out = (sim.episode_length_buf >= self.max_episode_length) & ~lifting
        at_call = (calls | time_out) & ~blown
        # The grasp-pose tests below look at the worlds that call only.
        self._call_mask.copy_(calls & ~blown)
        self._fused_errors_at = None
        timer.begin("rewards")
        # GraspSR (and the ground_truth_grasp reward term) at a grasp call only: a time-out fails it (the
        # paper measures "when the grasp action is called").
        on_ground_truth = self.call_tests.on_ground_truth(self._gripper_wp, self._call_mask_wp)
        sim.update_contact_sensor()
        force = torch.linalg.norm(sim.robot_contact_force().sum(dim=1), dim=-1)
        ctx = RewardContext(episode_step=sim.episode_length_buf, max_episode_steps=self.max_episode_length,
                            score_sum=self.fusion.score_sum, prev_score_sum=self.prev_score_sum,
                            gripper_distance=distance, prev_gripper_distance=self.prev_gripper_distance,
                            grasp_called=grasp_called, ee_target_distance=ee_distance,
                            prev_ee_target_distance=self.prev_ee_distance, contact_force=force,
                            fused_match=self._fused_match, ground_truth_match=on_ground_truth)
        reward, parts = self.reward(ctx)
        # A blown-up world's step is meaningless: no reward, the episode just ends; so is a lift test's.
        reward = torch.where(blown | lifting, torch.zeros_like(reward), reward)
        timer.end("rewards")
        timer.begin("metrics")  # success, GazeSR, GraspSR, the diagnosis, stats and the curriculum

        success = (calls & (ee_distance < float(self.cfg.task.success_radius))).float()
        tests = self.call_tests
        if self._fused_errors_at != (tests.distance, tests.angle):
            self.fusion.gripper_errors(self._gripper_wp, tests.distance, tests.angle, self._call_mask_wp)
        tests.record(calls & ~blown, at_call, self._call_mask_wp)
        top = self.curriculum.at_top()
        for key, value in (("success", success), ("gaze_sr", self._gaze_success()), ("grasp_sr", on_ground_truth.float()),
                           ("episode_steps", sim.episode_length_buf.float()), ("top_level", top),
                           ("success_top_level", success * top)):
            self._at_call[key] = torch.where(at_call, value, self._at_call[key])
        done = self.lift.advance(calls, time_out, blown, lifting, self._gripper) if self.lift_test else at_call
        metrics = dict(self._at_call)
        if self.lift_test:
            metrics["lift_sr"] = self.lift.lift_sr
        self.stats.record(done, metrics)

        ended = done | blown
        timer.end("metrics")
        self.curriculum.advance(done, self._at_call["success"])  # before the reset below, which spawns at it
        # One render per step: a world that starts a new episode here sees the depth of the frame
        # before its reset in its first observation (one step stale); its fused set starts empty.
        sim.reset_where(done.int(), render=False)
        # Ended worlds (grasp call, time-out, blow-up) start with an empty fused set on their new goal;
        # a blown-up world's grasps inserted above belonged to its new episode's first frame and go too.
        self.fusion.reset(sim.p_goal_wp, wp.from_torch(ended.int()))
        self._update_gripper()
        self.prev_score_sum = self.fusion.score_sum.clone()  # 0 in the worlds just reset
        # The fused sets of running worlds did not change since D_gg above; reset worlds have none.
        self.prev_gripper_distance = torch.where(ended, torch.full_like(distance, math.inf), distance)
        self.prev_ee_distance = self._ee_distance()
        self.prev_actions = torch.where(ended[:, None], torch.zeros_like(actions), actions)
        with timer.phase("observations"):
            self._obs = self._observe()
        means = self.stats.means()
        log = {f"Episode/{k}": v for k, v in means.items() if k not in ("top_level", "success_top_level")}
        log.update(self.curriculum.log(means["top_level"], means["success_top_level"]))
        # With o2g's two parts apart: which half pays, the graspability gain or the gripper's approach.
        log.update({f"Reward/{k}": v.mean() for k, v in {**parts, **self.reward.sub_parts}.items()})
        log["Perception/valid_fused_grasps"] = self.fusion.num_valid.float().mean()
        # Worlds reset after a numeric blow-up since the start (a device counter; never a crash).
        log["Sim/blow_up_resets"] = self._blowup_count.float()
        # A world that blew up before its grasp call has no measurement: its metrics read 0; one that
        # blew up during the lift test keeps those of its call and fails the lift.
        no_call = blown & ~lifting
        episode_end = {k: torch.where(no_call, torch.zeros_like(v), v) for k, v in metrics.items()}
        episode_end.update(tests.at_episode_end(no_call))
        self.extras = {"time_outs": time_out & ~calls, "log": log,
                       "episode_end": {"done": ended, "blown_up": blown, **episode_end}}
        return self._obs, reward, ended.float(), self.extras

