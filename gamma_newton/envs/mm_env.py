"""The vectorized mobile-manipulation world: actions in, physics, resets, depth out.

One policy step = ``sim.decimation`` physics steps at ``sim.physics_hz``, then the blow-up guard,
time-outs and resets of the affected worlds, then the depth cameras. Everything stays on the
device; on CUDA the physics substeps and the camera render are replayed as CUDA graphs. State is
exposed as zero-copy torch views (see the attributes documented in ``__init__``).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import torch
import warp as wp

import mujoco_warp
import newton
from gamma_newton.assets import load_object_index
from gamma_newton.config import Config
from gamma_newton.utils.quaternions import quat_rotate
from gamma_newton.sensors.depth import DepthCameras
from gamma_newton.sim import kernels
from gamma_newton.sim.world import BuiltWorld, build_world
from gamma_newton.utils.runs import resolve_device
from gamma_newton.utils.timing import PhaseTimer

ITERATION_LIMIT_BITS = int(mujoco_warp.OverflowType.ITERATIONS | mujoco_warp.OverflowType.LS_ITERATIONS)
"""MuJoCo-Warp's overflow bits of a solve that stopped at ``sim.iterations`` or ``sim.ls_iterations``
(the step goes on with the last iterate); every other bit is a dropped contact or constraint row."""

__all__ = ["MobileManipEnv", "resolve_num_envs"]


def resolve_num_envs(cfg: Config, device: str) -> int:
    n = cfg.env.num_envs
    if n is None:
        n = cfg.env.num_envs_cuda if device.startswith("cuda") else cfg.env.num_envs_cpu
    if int(n) < 1:
        raise ValueError(f"env.num_envs must be a positive number of worlds, got {n}")
    return int(n)


class MobileManipEnv:
    """N mobile manipulators in procedurally generated rooms, stepped together.

    Args:
        cfg: The composed configuration (see ``gamma_newton.config.Config``).
        device: Overrides ``cfg.device`` when given.
        episodes: ``(scenes, episodes[w][k])`` to play instead of generated ones (an evaluation set);
            the number of worlds is then ``len(scenes)``.
        curriculum: A spawn curriculum (``task.curriculum``) for generated episodes; ignored (one
            level, the episodes' own spawns) when ``episodes`` is given or it is not enabled.
    """

    def __init__(self, cfg: Config, *, device: str | None = None, episodes=None, curriculum=None):
        self.cfg = cfg
        stored_episodes = episodes is not None
        self.device = resolve_device(device or cfg.device)
        self.num_envs = len(episodes[0]) if episodes is not None else resolve_num_envs(cfg, self.device)
        output = cfg.sim.get("cuda_output")
        if output not in (None, "cubin", "ptx"):
            raise ValueError(f"sim.cuda_output={output!r}; use null (Warp's choice), cubin or ptx")
        if output is not None:
            wp.config.cuda_output = output  # before the first kernel loads
        wp.set_device(self.device)
        self.build_timer = PhaseTimer(self.device, enabled=True)
        """Seconds of each phase of construction (``world``, ``solver``, ``cameras``, ``settle``; a task
        env adds its own), for the build line of the tools."""
        with wp.ScopedDevice(self.device), self.build_timer.phase("world"):
            self.world: BuiltWorld = build_world(cfg, self.num_envs, self.device, episodes)
        model = self.world.model
        self.model = model
        lay = self.world.layout
        n = self.num_envs
        self.n_arm = len(cfg.robot.arm_joints)
        self.num_actions = 3 + self.n_arm + 1
        """Action layout: base vx, vy, yaw rate (body frame), arm residuals, gripper (> 0 closes)."""
        self.physics_dt = 1.0 / float(cfg.sim.physics_hz)
        self.decimation = int(cfg.sim.decimation)
        if self.decimation < 1:
            raise ValueError(f"sim.decimation must be >= 1, got {self.decimation}")
        self.step_dt = self.physics_dt * self.decimation
        self.max_episode_length = int(math.ceil(cfg.env.episode_length_s / self.step_dt))

        d = self.device
        i32 = lambda a: wp.array(np.ascontiguousarray(a, dtype=np.int32), dtype=wp.int32, device=d)  # noqa: E731
        self._base_q_idx = i32(lay.base_q_idx)
        self._base_qd_idx = i32(lay.base_qd_idx)
        self._arm_q_idx = i32(lay.arm_q_idx)
        self._grip_q_idx = i32(lay.grip_q_idx)
        self._grip_mimic_q_idx = i32(lay.grip_mimic_q_idx)
        self._obj_q_idx = i32(lay.obj_q_idx)
        self._obj_body_idx = i32(lay.obj_body_idx)
        self._q_world_start = i32(lay.q_world_start)
        self._qd_world_start = i32(lay.qd_world_start)
        self._arm_lower = wp.array(lay.arm_lower, dtype=wp.float32, device=d)
        self._arm_upper = wp.array(lay.arm_upper, dtype=wp.float32, device=d)
        self._arm_init = wp.array(np.asarray(cfg.robot.arm_init, dtype=np.float32), dtype=wp.float32, device=d)
        self._articulation_world = wp.array(model.articulation_world.numpy().astype(np.int32), dtype=wp.int32, device=d)

        episodes = self.world.episodes
        e = len(episodes[0])
        k = len(self.world.scenes[0].object_names)
        self._bank_size = e
        spawns = self._spawn_levels(cfg, None if stored_episodes else curriculum)
        self.curriculum_levels = spawns.shape[2]
        """Spawn levels per episode (1: no curriculum; the top level is the episode's own spawn)."""
        self._bank_robot = wp.array(spawns.astype(np.float32), dtype=wp.float32, device=d)
        self._curriculum_level = wp.zeros(n, dtype=wp.int32, device=d)
        self._bank_objects = wp.array(
            np.array([[ep.object_poses for ep in row] for row in episodes], dtype=np.float32).reshape(n, e, k, 7), dtype=wp.float32, device=d
        )
        self._bank_goal = wp.array(np.array([[ep.p_goal for ep in row] for row in episodes], dtype=np.float32), dtype=wp.float32, device=d)
        self._bank_target = wp.array(np.array([[ep.target_slot for ep in row] for row in episodes], dtype=np.int32), dtype=wp.int32, device=d)
        # Every world starts in its episode 0; a reset advances the slot first.
        self._episode_slot = wp.array(np.zeros(n, dtype=np.int32), dtype=wp.int32, device=d)
        self._p_goal = wp.array(np.array([row[0].p_goal for row in episodes], dtype=np.float32), dtype=wp.vec3, device=d)
        self._target_slot = wp.array(np.array([row[0].target_slot for row in episodes], dtype=np.int32), dtype=wp.int32, device=d)

        self._actions = wp.zeros((n, self.num_actions), dtype=wp.float32, device=d)
        self._reset_mask = wp.zeros(n, dtype=wp.int32, device=d)
        self._blown_up = wp.zeros(n, dtype=wp.int32, device=d)
        self._blowup_count = wp.zeros(1, dtype=wp.int32, device=d)
        self._step_overflow = wp.zeros(n, dtype=wp.int32, device=d)
        self._solver_overflow_counts = wp.zeros(2, dtype=wp.int32, device=d)
        self.solver_overflow_counts = wp.to_torch(self._solver_overflow_counts)
        """(2,) int32 of the latest policy step: worlds whose MuJoCo solver hit its iteration or
        line-search limit in a substep, and worlds that overflowed a capacity (contacts or constraint
        rows dropped). Zero with a solver that reports none (``sim=steel``)."""
        self._articulation_mask = wp.zeros(model.articulation_count, dtype=wp.bool, device=d)
        self._solver_world_mask = wp.zeros(n + 1, dtype=wp.bool, device=d)

        self.timer = PhaseTimer(d)
        """Phase times of :meth:`step` (``physics``, ``cameras``, ``resets``) when enabled (benches)."""
        self.state_0 = model.state()
        self.state_1 = model.state()
        self.control = model.control()
        with self.build_timer.phase("solver"):
            self._make_solver()
        with self.build_timer.phase("cameras"):
            self.cameras = (DepthCameras(model, dict(cfg.robot.cameras), lay.camera_body_idx, render=cfg.sim.render)
                            if cfg.env.cameras else None)
        self.render_cameras = self.cameras is not None
        """Render depth every step; switch off at run time to step physics only (depth then goes stale)."""

        # Zero-copy torch views.
        t = wp.to_torch
        self.actions = t(self._actions)
        """(N, A) float32, written by :meth:`step`."""
        self.p_goal = t(self._p_goal)
        index = load_object_index()
        half_z = [[index[name].info.half_extents[2] for name in scene.object_names] for scene in self.world.scenes]
        self._slot_centre_offset = torch.zeros((n, k, 3), device=d)
        """(N, K, 3) each slot's bounding-box centre in its body frame [m] (half its height up z)."""
        self._slot_centre_offset[..., 2] = torch.tensor(half_z, dtype=torch.float32, device=d)
        """(N, 3) target location [m] (world frame), part of the world state."""
        self.target_slot = t(self._target_slot)
        """(N,) int32 object slot of the target."""
        self.reset_mask = t(self._reset_mask)
        """(N,) int32: worlds reset in the last step (time-out or blow-up)."""
        self.blown_up = t(self._blown_up)
        """(N,) int32: worlds whose state blew up in the last step."""
        self.episode_length_buf = torch.zeros(n, dtype=torch.long, device=self.device)
        self.nan_resets = 0
        """Worlds reset because of a non-finite or runaway state, since construction (host count)."""
        self._lay_t = {
            "base_q": torch.as_tensor(lay.base_q_idx, dtype=torch.long, device=self.device),
            "base_qd": torch.as_tensor(lay.base_qd_idx, dtype=torch.long, device=self.device),
            "arm_q": torch.as_tensor(lay.arm_q_idx, dtype=torch.long, device=self.device),
            "grip_q": torch.as_tensor(lay.grip_q_idx, dtype=torch.long, device=self.device),
            "obj_body": torch.as_tensor(lay.obj_body_idx, dtype=torch.long, device=self.device),
        }
        self.curriculum_level = t(self._curriculum_level)
        """(N,) int32 spawn level of each world's next reset (always 0 without a curriculum)."""
        if self.curriculum_levels > 1:
            # The worlds were built at their episode 0's own spawn; start them at level 0.
            q = self.state_0.joint_q.numpy()
            q[lay.base_q_idx] = spawns[:, 0, 0]
            self.state_0.joint_q.assign(q)
        self._graph_physics = None
        self._graph_cameras = None
        with self.build_timer.phase("settle"):
            self._settle()

    def _spawn_levels(self, cfg: Config, curriculum) -> np.ndarray:
        """(N, E, L, 3) robot spawn x, y, yaw of every bank episode at every curriculum level."""
        episodes = self.world.episodes
        if curriculum is None or not curriculum.enabled:
            return np.array([[ep.robot_pose for ep in row] for row in episodes], dtype=np.float64)[:, :, None]
        levels = int(curriculum.levels)
        if levels < 2:
            raise ValueError(f"task.curriculum.levels must be >= 2 with the curriculum on, got {levels}; "
                             f"or turn it off with task.curriculum.enabled=false")
        from omegaconf import OmegaConf

        from gamma_newton.sim.scene import curriculum_spawns

        scene_cfg = OmegaConf.to_object(cfg.scene) if OmegaConf.is_config(cfg.scene) else cfg.scene
        return np.array([[curriculum_spawns(scene_cfg, scene, ep, int(cfg.seed), levels, curriculum.start_distance,
                                            float(curriculum.start_heading_deg)) for ep in row]
                         for scene, row in zip(self.world.scenes, episodes)])

    # ----------------------------------------------------------------------------------------- #
    def _make_solver(self) -> None:
        sim = self.cfg.sim
        model = self.model
        self.collision_pipeline = None
        if sim.solver == "mujoco":
            self.solver = newton.solvers.SolverMuJoCo(
                model, njmax=sim.njmax, nconmax=sim.nconmax, iterations=sim.iterations, ls_iterations=sim.ls_iterations,
                cone="elliptic", impratio=10.0, enable_multiccd=sim.multiccd,
            )
            max_contacts = self.solver.get_max_contact_count()
            if not sim.print_iteration_limits:
                # MuJoCo-Warp prints a line per world and substep at an iteration limit (thousands per
                # training iteration in cluttered worlds); they are counted instead (solver_overflow_counts).
                opt = self.solver.mjw_model.opt
                opt.warn_overflow = int(opt.warn_overflow) & ~ITERATION_LIMIT_BITS
        elif sim.solver == "steel":
            self.solver = newton.solvers.SolverSteel(model, articulation_constraint_max=128)
            max_contacts = None
        else:
            raise ValueError(f"unknown sim.solver {sim.solver!r}; available: mujoco, steel")
        # With SolverMuJoCo the pipeline only holds the contacts MuJoCo reports (for the contact
        # sensor); it never runs narrow phase, so its triangle-pair buffers stay at the minimum.
        self.collision_pipeline = newton.CollisionPipeline(
            model, rigid_contact_max=max_contacts, soft_contact_max=0,
            max_triangle_pairs=1_000_000 if sim.solver == "mujoco" else None,
        )
        self.contacts = self.collision_pipeline.contacts()
        self._uses_newton_contacts = sim.solver != "mujoco"
        self.contact_sensor = newton.sensors.SensorContact(
            model, sensing_bodies=[int(b) for b in self.world.layout.robot_body_idx.ravel()], measure_total=True,
            request_contact_attributes=False,
        )
        kinds = set(self.contact_sensor.solver_observable_kinds)
        if sim.solver == "mujoco":
            kinds.add(newton.solvers.SolverMuJoCo.ObservableKind.OVERFLOW)
        self.observables = self.solver.observables(contacts=self.contacts, kinds=kinds)
        self._overflow = getattr(self.observables, "overflow", None)

    # ----------------------------------------------------------------------------------------- #
    def _physics(self) -> None:
        if self._overflow is not None:
            self._step_overflow.zero_()
            self._solver_overflow_counts.zero_()
        for i in range(self.decimation):
            self.state_0.clear_forces()
            if self._uses_newton_contacts:
                self.collision_pipeline.collide(self.state_0, self.contacts)
            self.solver.step(self.state_0, self.state_1, self.control, self.contacts, self.physics_dt, observables=self.observables)
            if self._overflow is not None:  # reset by the solver at every substep
                wp.launch(kernels.collect_solver_overflow, dim=self.num_envs, inputs=[self._overflow],
                          outputs=[self._step_overflow])
            self.state_0, self.state_1 = self.state_1, self.state_0
        if self._overflow is not None:
            wp.launch(kernels.count_solver_overflow, dim=self.num_envs, inputs=[self._step_overflow, ITERATION_LIMIT_BITS],
                      outputs=[self._solver_overflow_counts])
        if self.decimation % 2 == 1:
            # Graph replay needs the same buffers to be "current" after every step.
            self.state_1.assign(self.state_0)
            self.state_0, self.state_1 = self.state_1, self.state_0

    def _run_physics(self) -> None:
        with self.timer.phase("physics"):
            if self._graph_physics is not None:
                wp.capture_launch(self._graph_physics)
            else:
                self._physics()

    def _render(self) -> None:
        if self.cameras is None or not self.render_cameras:
            return
        with self.timer.phase("cameras"):
            if self._graph_cameras is not None:
                wp.capture_launch(self._graph_cameras)
            else:
                self.cameras.render(self.state_0)

    def _capture(self) -> None:
        if not (self.device.startswith("cuda") and self.cfg.sim.cuda_graph):
            return
        try:
            with wp.ScopedCapture(device=self.device) as capture:
                self._physics()
            self._graph_physics = capture.graph
            if self.cameras is not None:
                with wp.ScopedCapture(device=self.device) as capture:
                    self.cameras.render(self.state_0)
                self._graph_cameras = capture.graph
        except Exception as error:  # a capture failure costs speed, not correctness
            self._graph_physics = self._graph_cameras = None
            warnings.warn(f"CUDA graph capture failed ({error}); stepping without graphs", stacklevel=2)

    @property
    def uses_cuda_graph(self) -> bool:
        return self._graph_physics is not None

    @property
    def p_goal_wp(self) -> wp.array:
        """(N,) vec3 target location [m] (world frame) as the Warp array that :attr:`p_goal` views, for
        kernels (RoI centres, fusion grids)."""
        return self._p_goal

    def _settle(self) -> None:
        """Let objects come to rest on their receptacles before the first step."""
        newton.eval_fk(self.model, self.state_0.joint_q, self.state_0.joint_qd, self.state_0)
        self.control.joint_target_qd.zero_()
        steps = max(int(self.cfg.env.settle_steps), 0)
        saved = self.decimation
        for _ in range(steps // saved):
            self._physics()
        self._capture()
        self._render()

    # ----------------------------------------------------------------------------------------- #
    def step(self, actions: torch.Tensor, auto_reset: bool = True) -> None:
        """Advance all worlds by one policy step with ``actions`` (N, A) in [-1, 1].

        Worlds that blew up are always reset. With ``auto_reset`` so are worlds at their time limit;
        without, the caller ends their episodes (after reading their final state) with
        :meth:`reset_where`."""
        self.actions.copy_(actions)
        wp.launch(
            kernels.apply_actions, dim=self.num_envs,
            inputs=[self._actions, self._base_q_idx, self._base_qd_idx, self._arm_q_idx, self._grip_q_idx,
                    self._arm_lower, self._arm_upper, self.state_0.joint_q, float(self.cfg.robot.base_max_lin_vel),
                    float(self.cfg.robot.base_max_lat_vel), float(self.cfg.robot.base_max_yaw_rate),
                    float(self.cfg.robot.arm_action_scale),
                    float(self.cfg.robot.gripper_open), float(self.cfg.robot.gripper_closed)],
            outputs=[self.control.joint_target_q, self.control.joint_target_qd],
        )
        self._run_physics()
        wp.launch(
            kernels.check_worlds, dim=self.num_envs,
            inputs=[self.state_0.joint_q, self.state_0.joint_qd, self._q_world_start, self._qd_world_start,
                    float(self.cfg.sim.nan_guard_max_speed)],
            outputs=[self._blown_up, self._blowup_count],
        )
        # rsl-rl may replace episode_length_buf between steps: wrap whatever tensor is there now.
        lengths = wp.from_torch(self.episode_length_buf, dtype=wp.int64)
        limit = self.max_episode_length if auto_reset else 2**62
        wp.launch(kernels.update_episodes, dim=self.num_envs, inputs=[self._blown_up, limit],
                  outputs=[lengths, self._reset_mask])
        self._reset_masked()
        self._render()

    def reset(self, env_ids: torch.Tensor | None = None) -> None:
        """Start the next episode in the given worlds (all when ``None``) without touching the others."""
        mask = torch.zeros(self.num_envs, dtype=torch.int32, device=self.device)
        if env_ids is None:
            mask[:] = 1
        else:
            mask[env_ids] = 1
        self.reset_mask.copy_(mask)
        self._reset_masked()
        self._render()

    def reset_where(self, mask: torch.Tensor, render: bool = True) -> None:
        """Start the next episode in the worlds where ``mask`` (N,) is non-zero (no host sync).

        ``render=False`` keeps the depth of before the reset (saves a second render in a step)."""
        self.reset_mask.copy_(mask)
        self._reset_masked()
        if render:
            self._render()

    def _reset_masked(self) -> None:
        """Reset the worlds flagged in ``reset_mask`` (device-side; no host sync)."""
        with self.timer.phase("resets"):
            self._reset_kernels()

    def _reset_kernels(self) -> None:
        wp.launch(
            kernels.reset_worlds, dim=self.num_envs,
            inputs=[self._reset_mask, self._bank_size, self._base_q_idx, self._arm_q_idx, self._grip_q_idx,
                    self._grip_mimic_q_idx, self._obj_q_idx, self._qd_world_start, self._bank_robot, self._bank_objects, self._bank_goal,
                    self._bank_target, self._arm_init, float(self.cfg.robot.gripper_open), self._curriculum_level,
                    self._episode_slot],
            outputs=[self.state_0.joint_q, self.state_0.joint_qd, self.control.joint_target_q,
                     self.control.joint_target_qd, self._p_goal, self._target_slot],
        )
        self._solver_world_mask.zero_()
        wp.launch(
            kernels.world_mask_to_articulation_mask, dim=self.model.articulation_count,
            inputs=[self._reset_mask, self._articulation_world],
            outputs=[self._articulation_mask, self._solver_world_mask],
        )
        newton.eval_fk(self.model, self.state_0.joint_q, self.state_0.joint_qd, self.state_0, mask=self._articulation_mask)
        self.solver.reset(self.state_0, self._solver_world_mask, flags=newton.StateFlags.NONE)
        wp.launch(kernels.clear_masked_lengths, dim=self.num_envs, inputs=[self._reset_mask],
                  outputs=[wp.from_torch(self.episode_length_buf, dtype=wp.int64)])

    # ----------------------------------------------------------------------------------------- #
    def nan_reset_count(self) -> int:
        """Worlds reset after a blow-up since construction (reads one int from the device)."""
        return int(self._blowup_count.numpy()[0])

    @property
    def joint_q(self) -> torch.Tensor:
        """(total coords,) float32 view of the current joint coordinates."""
        return wp.to_torch(self.state_0.joint_q)

    @property
    def joint_qd(self) -> torch.Tensor:
        return wp.to_torch(self.state_0.joint_qd)

    @property
    def body_q(self) -> torch.Tensor:
        """(bodies, 7) float32 world poses (xyz + quat xyzw)."""
        return wp.to_torch(self.state_0.body_q)

    def base_pose(self) -> torch.Tensor:
        """(N, 3) base x, y [m], yaw [rad]."""
        return self.joint_q[self._lay_t["base_q"]]

    def base_velocity(self) -> torch.Tensor:
        """(N, 3) world-frame base vx, vy [m/s], yaw rate [rad/s]."""
        return self.joint_qd[self._lay_t["base_qd"]]

    def base_velocity_body(self) -> torch.Tensor:
        """(N, 3) base vx, vy [m/s] in the trunk's heading frame and yaw rate [rad/s] (what a robot's
        odometry reports; the ``base_velocity_body`` state term)."""
        vel = self.base_velocity()
        yaw = self.base_pose()[:, 2]
        c, s = torch.cos(yaw), torch.sin(yaw)
        return torch.stack([c * vel[:, 0] + s * vel[:, 1], -s * vel[:, 0] + c * vel[:, 1], vel[:, 2]], -1)

    def arm_q(self) -> torch.Tensor:
        """(N, n_arm) arm joint positions [rad]."""
        return self.joint_q[self._lay_t["arm_q"]]

    def arm_target(self) -> torch.Tensor:
        return wp.to_torch(self.control.joint_target_q)[self._lay_t["arm_q"]]

    def gripper_q(self) -> torch.Tensor:
        """(N,) gripper joint position [rad]."""
        return self.joint_q[self._lay_t["grip_q"]]

    def object_poses(self) -> torch.Tensor:
        """(N, K, 7) object body poses (xyz + quat xyzw), K = object slots per world."""
        return self.body_q[self._lay_t["obj_body"]]

    def target_centre(self) -> torch.Tensor:
        """(N, 3) the centre of each target's bounding box now [m] (world frame): p_goal moves with
        the target when the robot pushes it. An object's body origin is its bottom face's centre, so
        the centre sits half its height up the body's z axis."""
        rows = torch.arange(self.num_envs, device=self.device)
        slot = self.target_slot.long()
        pose = self.object_poses()[rows, slot]
        return pose[:, :3] + quat_rotate(pose[:, 3:], self._slot_centre_offset[rows, slot])

    def robot_contact_force(self) -> torch.Tensor:
        """(N, bodies per robot, 3) total contact force on each robot body from everything [N]."""
        force = wp.to_torch(self.contact_sensor.total_force)
        return force.view(self.num_envs, -1, 3)

    def update_contact_sensor(self) -> None:
        self.contact_sensor.update(self.state_0, self.contacts, observables=self.observables)

    @property
    def depth(self) -> torch.Tensor:
        """(camera, N, H, W) depth [m]; camera order = ``cameras.names``."""
        if self.cameras is None:
            raise RuntimeError("cameras are off (env.cameras=false)")
        return self.cameras.depth
