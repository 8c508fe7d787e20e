"""The lift test of evaluation (``task.lift``): after a grasp call the env takes over that world's
actions, closes the gripper, raises the grasp frame of the call by ``height`` and holds it; the
episode then ends, and LiftSR is 1 where the target rose at least ``min_rise``."""

from __future__ import annotations

import torch

__all__ = ["LiftTest"]


class LiftTest:
    """Per-world lift tests, all state on the device (no host sync).

    Args:
        sim: the MobileManipEnv whose arm is driven (base pose, arm joints and targets, object poses).
        lift: the ``task.lift`` config: ``close_steps``, ``lift_steps``, ``hold_steps`` [policy steps],
            ``height`` [m] (the grasp frame's rise), ``min_rise`` [m] (the target's rise that passes).
        arm_action_scale: ``robot.arm_action_scale`` [rad per unit action].
        num_actions: the action width (base 3, arm, gripper 1).

    Attributes:
        step: (N,) int64; 0 = no test running, k = the k-th step of the world's test.
        lift_sr: (N,) float; 1.0 where a test finished this step with the target raised.
        kinematics: the arm's :class:`~gamma_newton.sim.kinematics.ArmKinematics` (also used by the
            scripted oracle).
    """

    def __init__(self, sim, lift, arm_action_scale: float, num_actions: int):
        from gamma_newton.sim.kinematics import ArmKinematics

        close, rise, hold = int(lift.close_steps), int(lift.lift_steps), int(lift.hold_steps)
        if rise < 1 or min(close, hold) < 0:
            raise ValueError(f"task.lift: lift_steps must be >= 1 and close_steps, hold_steps >= 0; got {dict(lift)}")
        self.sim = sim
        self.close_steps, self.lift_steps, self.total_steps = close, rise, close + rise + hold
        self.height, self.min_rise = float(lift.height), float(lift.min_rise)
        self.arm_action_scale = float(arm_action_scale)
        self.num_actions = int(num_actions)
        n, d = sim.num_envs, sim.device
        self.kinematics = ArmKinematics.from_model(sim.model, sim.world.layout, sim.cfg.robot, d)
        self.step = torch.zeros(n, dtype=torch.long, device=d)
        self.lift_sr = torch.zeros(n, device=d)
        self._start_pose = torch.zeros((n, 7), device=d)
        """(N, 7) grasp-frame pose at the call (xyz + quat xyzw)."""
        self._start_height = torch.zeros(n, device=d)
        """(N,) the target's height at the call [m]."""
        self._worlds = torch.arange(n, device=d)

    @property
    def lifting(self) -> torch.Tensor:
        """(N,) bool: the worlds whose test is running."""
        return self.step > 0

    def _target_height(self) -> torch.Tensor:
        sim = self.sim
        return sim.object_poses()[self._worlds, sim.target_slot.long(), 2]

    def actions(self, gripper: torch.Tensor) -> torch.Tensor:
        """(N, A) actions of the test: base still, gripper closed, the arm tracking the call's grasp
        frame raised along a ramp (one damped-least-squares step of the arm Jacobian). ``gripper``:
        (N, 7) the current grasp-frame poses."""
        from gamma_newton.sim.kinematics import damped_step, rotation_error

        sim = self.sim
        rise = ((self.step - self.close_steps).clamp(min=0).float() / float(self.lift_steps)).clamp(max=1.0)
        target_p = self._start_pose[:, :3].clone()
        target_p[:, 2] += self.height * rise
        base, arm_q = sim.base_pose(), sim.arm_q()
        error = torch.cat([target_p - gripper[:, :3], rotation_error(self._start_pose[:, 3:], gripper[:, 3:])], -1)
        jac = self.kinematics.jacobian(base, arm_q)[:, :, 3:]
        arm = ((arm_q + damped_step(jac, error) - sim.arm_target()) / self.arm_action_scale).clamp(-1.0, 1.0)
        actions = torch.zeros((sim.num_envs, self.num_actions), device=sim.device)
        actions[:, 3:3 + arm.shape[1]] = arm
        actions[:, -1] = 1.0
        return actions

    def advance(self, calls: torch.Tensor, time_out: torch.Tensor, blown: torch.Tensor, lifting: torch.Tensor,
                gripper: torch.Tensor) -> torch.Tensor:
        """One step of the tests; (N,) bool masks in (``lifting``: running at the start of the step),
        ``gripper`` (N, 7) the grasp frames now. A call starts a test; returns the worlds whose
        episode ends now: a finished test (``lift_sr`` measured) or a time-out without a call."""
        start = calls & ~blown
        finished = lifting & (self.step >= self.total_steps) & ~blown
        height = self._target_height()
        risen = height - self._start_height
        # In place: a test's state runs over many steps, and a captured step reads the same buffers.
        self.lift_sr.copy_(torch.where(finished, (risen >= self.min_rise).float(), torch.zeros_like(risen)))
        self._start_pose.copy_(torch.where(start[:, None], gripper, self._start_pose))
        self._start_height.copy_(torch.where(start, height, self._start_height))
        running = lifting & ~finished & ~blown
        self.step.copy_(torch.where(start, torch.ones_like(self.step),
                                    torch.where(running, self.step + 1, torch.zeros_like(self.step))))
        return (time_out & ~calls & ~blown) | finished
