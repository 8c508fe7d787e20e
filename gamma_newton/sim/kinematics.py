"""Batched torch kinematics of the robot's grasp frame: forward kinematics, Jacobian, DLS inverse kinematics.

The kinematic chain is read from the Newton model itself (joint transforms, axes and coordinate
indices from the world through the D6 base joint and the arm joints to the grasp body), so the
poses equal what ``newton.eval_fk`` writes into ``body_q`` for the same coordinates. Newton's
convention for a joint between parent body P and child body C is

    X_wc = X_wp * X_p * X_j(q) * inverse(X_c),

with ``X_j`` a rotation about the joint axis (revolute), a translation along it (prismatic), or
for a D6 joint the translation ``sum_k axis_k q_k`` over its linear axes followed by the rotation
about its angular axis. Bodies merged by the importer (the Z1 link00 into the trunk) need no
special case: their offsets are already folded into the next joint's ``X_p``.

The chain is stored as a short list of elementary steps (constant transform, translation along a
constant axis by one coordinate, rotation about a constant axis by one coordinate), composed with
xyzw quaternions in the same order as Newton, so float32 results match the simulator to rounding.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import warp as wp

import newton
from gamma_newton.utils.quaternions import quat_conjugate, quat_multiply, quat_rotate

__all__ = ["ArmKinematics", "damped_step", "quat_angle", "rotation_error", "rotation_vector"]

NUM_BASE = 3  # x, y, yaw of the planar D6 base joint
CLIP_POSITION = 0.2  # [m] largest position error one DLS step aims to remove
CLIP_ANGLE = 0.5  # [rad]


def rotation_vector(q: torch.Tensor) -> torch.Tensor:
    """(..., 3) rotation vector (axis * angle [rad], angle in [0, pi]) of unit xyzw quaternions (..., 4)."""
    # q and -q are the same rotation: flip to w >= 0 so the vector is the shortest one.
    q = torch.where(q[..., 3:] < 0, -q, q)
    v, w = q[..., :3], q[..., 3:]
    s = torch.linalg.norm(v, dim=-1, keepdim=True)
    angle = 2.0 * torch.atan2(s, w)
    # angle / |v| -> 2 / w as the rotation vanishes (w ~ 1 there), which avoids 0 / 0.
    scale = torch.where(s > 1e-7, angle / s.clamp_min(1e-12), 2.0 / w.clamp_min(1e-12))
    return v * scale


def quat_angle(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(...,) rotation angle [rad] between xyzw quaternions a and b (..., 4); sign-insensitive (q ~ -q)."""
    d = quat_multiply(a, quat_conjugate(b))
    # atan2 stays accurate near 0 where acos(|dot|) loses half the digits.
    return 2.0 * torch.atan2(torch.linalg.norm(d[..., :3], dim=-1), d[..., 3].abs())


def rotation_error(target: torch.Tensor, current: torch.Tensor) -> torch.Tensor:
    """(..., 3) world-frame rotation vector that turns ``current`` into ``target`` (xyzw (..., 4)):
    the rotation rows of a pose error that matches :meth:`ArmKinematics.jacobian`."""
    return rotation_vector(quat_multiply(target, quat_conjugate(current)))


def spd_solve(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(N, K) solution x of ``a x = b`` for symmetric positive definite a (N, K, K), b (N, K).

    Cholesky (column by column) and two triangular substitutions written as plain batched tensor
    operations: no library call and no host sync, so a CUDA graph can capture it. For the small
    systems of the IK (K = 6); ``torch.linalg`` is the reference (tests/test_kinematics.py).
    """
    k = a.shape[-1]
    low = torch.zeros_like(a)
    for col in range(k):
        # a[:, col:, col] minus the part the earlier columns explain.
        rest = a[:, col:, col] - (low[:, col:, :col] * low[:, col:col + 1, :col]).sum(-1)
        pivot = rest[:, :1].clamp_min(1e-30).sqrt()
        low[:, col:, col] = rest / pivot
    y = torch.zeros_like(b)
    for row in range(k):  # L y = b
        y[:, row] = (b[:, row] - (low[:, row, :row] * y[:, :row]).sum(-1)) / low[:, row, row]
    x = torch.zeros_like(b)
    for row in reversed(range(k)):  # L^T x = y
        x[:, row] = (y[:, row] - (low[:, row + 1:, row] * x[:, row + 1:]).sum(-1)) / low[:, row, row]
    return x


def damped_step(jacobian: torch.Tensor, error: torch.Tensor, damping: float = 0.05) -> torch.Tensor:
    """(N, C) damped least-squares step ``J^T (J J^T + damping^2 I)^-1 e`` for J (N, 6, C), e (N, 6)."""
    eye = torch.eye(jacobian.shape[1], dtype=jacobian.dtype, device=jacobian.device) * damping**2
    return ArmKinematics._dls_step(jacobian, error, eye)


@dataclass
class _Step:
    kind: str  # "fixed" | "prismatic" | "revolute"
    var: int = -1  # column in the (x, y, yaw, q1..q6) variable vector, for motion steps
    pos: torch.Tensor | None = None  # (3,) fixed translation
    quat: torch.Tensor | None = None  # (4,) fixed rotation, xyzw
    axis: torch.Tensor | None = None  # (3,) unit motion axis in the current frame


def _compose(p1, q1, p2, q2):
    """Transform product (p1, q1) * (p2, q2), as wp.transform_multiply (float64 numpy in and out,
    through the shared torch quaternion helpers)."""
    t = lambda a: torch.as_tensor(a, dtype=torch.float64)  # noqa: E731
    return (p1 + quat_rotate(t(q1), t(p2)).numpy()), quat_multiply(t(q1), t(q2)).numpy()


def _inverse(p, q):
    qi = quat_conjugate(torch.as_tensor(q, dtype=torch.float64))
    return -quat_rotate(qi, torch.as_tensor(p, dtype=torch.float64)).numpy(), qi.numpy()


class ArmKinematics:
    """Grasp-frame kinematics of one robot type, batched over worlds, in torch (float32 by default).

    Variables are ``z = (x, y, yaw, q1..q6)``: the D6 base coordinates [m, m, rad] and the arm
    joint angles [rad]. The grasp frame is the grasp body's frame moved to ``robot_cfg.grasp_offset``
    (grasp-body coordinates) with the grasp body's orientation: x = approach, y = closing axis.
    """

    num_arm: int
    arm_lower: torch.Tensor
    arm_upper: torch.Tensor

    def __init__(self, steps: list[_Step], num_arm: int, arm_lower: torch.Tensor, arm_upper: torch.Tensor,
                 device: torch.device | str, dtype: torch.dtype):
        self._steps = steps
        self.num_arm = num_arm
        self.num_vars = NUM_BASE + num_arm
        self.arm_lower = arm_lower
        self.arm_upper = arm_upper
        self.device = torch.device(device)
        self.dtype = dtype
        self._chain_arrays: tuple | None = None
        """The chain as Warp arrays for ``solve(kernel=True)`` (:meth:`_kernel_chain`, built on first use)."""
        # 180 deg about the grasp frame's own x axis: the parallel gripper's symmetry.
        self._half_turn_x = torch.tensor([1.0, 0.0, 0.0, 0.0], device=self.device, dtype=dtype)

    # ------------------------------------------------------------------------------------------ #
    @classmethod
    def from_model(cls, model: newton.Model, layout, robot_cfg, device, *, dtype: torch.dtype = torch.float32
                   ) -> ArmKinematics:
        """Extract the chain world -> D6 base -> arm joints -> grasp body from world 0 of ``model``.

        ``layout`` is the :class:`~gamma_newton.sim.world.RobotLayout` (all worlds share it, so world 0
        stands for every world); ``robot_cfg`` is ``cfg.robot`` (for ``grasp_offset``). ``dtype``
        (keyword, an addition to the base API) selects the torch precision of every computation.
        Raises ``ValueError`` if the chain holds a coordinate that is neither a base nor an arm
        coordinate, or a joint type this chain model cannot express (ball, free, multi-axis rotation).
        """
        jtype = model.joint_type.numpy()
        parent = model.joint_parent.numpy()
        child = model.joint_child.numpy()
        X_p = model.joint_X_p.numpy().astype(np.float64)
        X_c = model.joint_X_c.numpy().astype(np.float64)
        axis = model.joint_axis.numpy().astype(np.float64)
        q_start = model.joint_q_start.numpy()
        qd_start = model.joint_qd_start.numpy()
        dof_dim = model.joint_dof_dim.numpy()

        base_coords = [int(c) for c in np.asarray(layout.base_q_idx)[0]]
        arm_coords = [int(c) for c in np.asarray(layout.arm_q_idx)[0]]
        var_of_coord = {c: i for i, c in enumerate(base_coords + arm_coords)}
        num_arm = len(arm_coords)
        if len(base_coords) != NUM_BASE:
            raise ValueError(f"expected {NUM_BASE} base coordinates (x, y, yaw), got {len(base_coords)}")

        joint_of_child = {int(c): j for j, c in enumerate(child.tolist())}
        body = int(np.asarray(layout.grasp_body_idx)[0])
        chain = []
        while body >= 0:
            if body not in joint_of_child:
                raise ValueError(f"body {body} has no joint to its parent: the grasp body must hang from the world")
            j = joint_of_child[body]
            chain.append(j)
            body = int(parent[j])
        chain.reverse()

        def var(coord: int, j: int) -> int:
            if coord not in var_of_coord:
                raise ValueError(f"joint {model.joint_label[j]!r}: coordinate {coord} on the grasp-body chain is neither "
                                 "a base nor an arm coordinate")
            return var_of_coord[coord]

        # Constant transforms are accumulated in float64 and flushed as one step before each motion.
        steps: list[_Step] = []
        acc_p, acc_q = np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0])
        seen: set[int] = set()

        def fixed(p, q):
            nonlocal acc_p, acc_q
            acc_p, acc_q = _compose(acc_p, acc_q, p, q)

        def motion(kind: str, ax, v: int):
            nonlocal acc_p, acc_q
            steps.append(_Step("fixed", pos=acc_p.copy(), quat=acc_q.copy()))
            acc_p, acc_q = np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0])
            steps.append(_Step(kind, var=v, axis=ax / np.linalg.norm(ax)))
            seen.add(v)

        for j in chain:
            t = int(jtype[j])
            fixed(X_p[j, :3], X_p[j, 3:])
            qs, ds = int(q_start[j]), int(qd_start[j])
            if t == int(newton.JointType.FIXED):
                pass
            elif t == int(newton.JointType.REVOLUTE):
                motion("revolute", axis[ds], var(qs, j))
            elif t == int(newton.JointType.PRISMATIC):
                motion("prismatic", axis[ds], var(qs, j))
            elif t == int(newton.JointType.D6):
                n_lin, n_ang = int(dof_dim[j, 0]), int(dof_dim[j, 1])
                if n_ang > 1:
                    raise ValueError(f"joint {model.joint_label[j]!r}: D6 with {n_ang} angular axes is not supported")
                # X_j = (sum_k axis_k q_k, rotation about the angular axis): translate, then rotate.
                for k in range(n_lin):
                    motion("prismatic", axis[ds + k], var(qs + k, j))
                if n_ang == 1:
                    motion("revolute", axis[ds + n_lin], var(qs + n_lin, j))
            else:
                raise ValueError(f"joint {model.joint_label[j]!r}: type {t} cannot be part of the grasp-body chain")
            fixed(*_inverse(X_c[j, :3], X_c[j, 3:]))
        offset = np.asarray([float(v) for v in robot_cfg.grasp_offset], dtype=np.float64)
        fixed(offset, np.array([0.0, 0.0, 0.0, 1.0]))
        steps.append(_Step("fixed", pos=acc_p.copy(), quat=acc_q.copy()))
        missing = sorted(set(range(NUM_BASE + num_arm)) - seen)
        if missing:
            raise ValueError(f"variables {missing} (of x, y, yaw, arm joints) do not move the grasp body")

        def tensor(a):
            return None if a is None else torch.as_tensor(a, dtype=dtype, device=device)

        # Identity constants are dropped: they would only add rounding.
        steps = [_Step(s.kind, s.var, tensor(s.pos), tensor(s.quat), tensor(s.axis)) for s in steps
                 if not (s.kind == "fixed" and not s.pos.any() and np.array_equal(s.quat, [0.0, 0.0, 0.0, 1.0]))]
        lower = torch.as_tensor(np.asarray(layout.arm_lower), dtype=dtype, device=device)
        upper = torch.as_tensor(np.asarray(layout.arm_upper), dtype=dtype, device=device)
        return cls(steps, num_arm, lower, upper, device, dtype)

    # ------------------------------------------------------------------------------------------ #
    def _variables(self, base: torch.Tensor, arm_q: torch.Tensor) -> torch.Tensor:
        return torch.cat([base, arm_q], -1).to(device=self.device, dtype=self.dtype)

    def _chain(self, z: torch.Tensor, with_jacobian: bool, arm_points: list[torch.Tensor] | None = None
               ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Pose (N, 7) of the grasp frame for variables z (N, 9), and the (N, 6, 9) Jacobian if asked.
        ``arm_points``, if given, receives each arm joint's frame origin (N, 3) in chain order."""
        n = z.shape[0]
        p = torch.zeros((n, 3), dtype=z.dtype, device=z.device)
        q = torch.zeros((n, 4), dtype=z.dtype, device=z.device)
        q[:, 3] = 1.0
        # Per motion step: (variable, world axis, world point on the axis, revolute?).
        motions = []
        for s in self._steps:
            if s.kind == "fixed":
                p = p + quat_rotate(q, s.pos.expand(n, 3))
                q = quat_multiply(q, s.quat)
                continue
            value = z[:, s.var : s.var + 1]
            if arm_points is not None and s.var >= NUM_BASE:
                arm_points.append(p)
            if with_jacobian:
                motions.append((s.var, quat_rotate(q, s.axis.expand(n, 3)), p, s.kind == "revolute"))
            if s.kind == "prismatic":
                p = p + quat_rotate(q, s.axis * value)
            else:
                half = 0.5 * value
                q = quat_multiply(q, torch.cat([s.axis * torch.sin(half), torch.cos(half)], -1))
        q = q / torch.linalg.norm(q, dim=-1, keepdim=True)
        pose = torch.cat([p, q], -1)
        if not with_jacobian:
            return pose, None
        columns: list[torch.Tensor | None] = [None] * self.num_vars
        for v, axis, point, revolute in motions:
            if revolute:
                col = torch.cat([torch.cross(axis, p - point, dim=-1), axis], -1)
            else:
                col = torch.cat([axis, torch.zeros_like(axis)], -1)
            columns[v] = col
        return pose, torch.stack(columns, -1)

    def chain_points(self, base: torch.Tensor, arm_q: torch.Tensor) -> torch.Tensor:
        """(N, M, 3) world positions [m] along the arm: the origin of every arm joint's frame, in
        chain order, then the grasp point. Consecutive points bound the links (a polyline of the
        arm). Inputs as in :meth:`forward`."""
        points: list[torch.Tensor] = []
        pose, _ = self._chain(self._variables(base, arm_q), False, arm_points=points)
        return torch.stack([*points, pose[:, :3]], 1)

    def forward(self, base: torch.Tensor, arm_q: torch.Tensor) -> torch.Tensor:
        """Grasp-frame pose in the world.

        Args:
            base: (N, 3) base x, y [m] and yaw [rad] (the D6 joint's coordinates).
            arm_q: (N, num_arm) arm joint angles [rad].
        Returns:
            (N, 7) position [m] and unit quaternion (xyzw), in ``self.dtype``.
        """
        return self._chain(self._variables(base, arm_q), False)[0]

    def jacobian(self, base: torch.Tensor, arm_q: torch.Tensor) -> torch.Tensor:
        """(N, 6, 3 + num_arm) geometric Jacobian in the world frame w.r.t. (x, y, yaw, q1..q6).

        Rows 0-2: linear velocity of the grasp-frame origin [m per unit of the variable]; rows 3-5:
        angular velocity of the grasp frame [rad per unit], i.e. d(rotation vector) at zero rotation.
        Inputs as in :meth:`forward`.
        """
        return self._chain(self._variables(base, arm_q), True)[1]

    def angle_between(self, a: torch.Tensor, b: torch.Tensor, symmetric: bool = True) -> torch.Tensor:
        """(N,) angle [rad] between grasp-frame orientations a and b (N, 4); with ``symmetric`` the
        smaller of the angles to b and to b turned half about its approach axis (a parallel gripper)."""
        angle = quat_angle(a, b)
        if symmetric:
            angle = torch.minimum(angle, quat_angle(a, quat_multiply(b, self._half_turn_x)))
        return angle

    # ------------------------------------------------------------------------------------------ #
    def _errors(self, pose: torch.Tensor, target: torch.Tensor, symmetric: bool):
        """(position error (N, 3) [m], rotation error vector (N, 3) [rad], both world frame, target - reached)."""
        tq = target[:, 3:]
        if symmetric:
            flipped = quat_multiply(tq, self._half_turn_x)
            nearer = quat_angle(flipped, pose[:, 3:]) < quat_angle(tq, pose[:, 3:])
            tq = torch.where(nearer[:, None], flipped, tq)
        # q_err * q_reached = q_target, with q_err in the world frame (matches the world Jacobian).
        rot = rotation_vector(quat_multiply(tq, quat_conjugate(pose[:, 3:])))
        return target[:, :3] - pose[:, :3], rot

    @staticmethod
    def _dls_step(j: torch.Tensor, e: torch.Tensor, damped_eye: torch.Tensor) -> torch.Tensor:
        """(N, C) damped least-squares step J^T (J J^T + lambda^2 I)^-1 e for J (N, 6, C), e (N, 6)."""
        normal = j @ j.transpose(1, 2) + damped_eye
        if normal.is_cuda:
            # Elementwise kernels only: a CUDA graph can capture them (cholesky_solve's batched
            # library path checks its status on the host).
            return (j.transpose(1, 2) @ spd_solve(normal, e)[:, :, None])[:, :, 0]
        # Cholesky of the SPD damped normal matrix; the _ex form skips the error check.
        chol, _ = torch.linalg.cholesky_ex(normal)
        return (j.transpose(1, 2) @ torch.cholesky_solve(e[:, :, None], chol))[:, :, 0]

    def solve(self, target: torch.Tensor, base: torch.Tensor, arm_q: torch.Tensor, *, move_base: bool = False,
              iterations: int = 50, damping: float = 0.05, rotation_weight: float = 0.3, symmetric: bool = True,
              base_weight: float = 1.0, restarts: int = 0, seed: int = 0, kernel: bool = False
              ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Damped least squares from (base, arm_q) towards the grasp-frame pose ``target``.

        Each iteration takes the step ``dz = J^T (J J^T + damping^2 I)^-1 e`` on the weighted task
        error ``e = (p_target - p, rotation_weight * rotation vector of q_target q^-1)`` (the rotation
        rows of J weighted alike), then clamps the arm joints to their limits. Two safeguards:

        - the error is clipped per iteration (0.2 m, 0.5 rad), so a far target is approached in
          several short linearised steps instead of one long one that the nonlinearity spoils;
        - a joint held at a limit whose step points further out is dropped from that iteration's
          Jacobian and the step re-solved (an active set), so the other joints make up for it
          instead of assuming it moves.

        The iterate with the smallest weighted error ``|e_p|^2 + (rotation_weight * angle)^2`` is
        returned, so a late overshoot near a limit or a singularity cannot make the answer worse.

        DLS is a local method. From ``arm_init`` it reaches (5 mm, 1 deg) about 85 % of targets made
        from joint angles drawn uniformly within the limits (less 0.1 rad), about 95 % of those in
        front of the first joint (|q1| < 90 deg), and about 97 % with ``move_base`` from a base 0.3 m
        and 0.3 rad off; almost every miss ends with a joint on its limit, on the way to another IK branch.
        ``restarts=3`` brings the arm-only rate over the whole range to about 95 %
        (tests/test_kinematics.py).

        Args:
            target: (N, 7) grasp-frame pose in the world: position [m], unit quaternion xyzw.
            base: (N, 3) start base x, y [m], yaw [rad].
            arm_q: (N, num_arm) start arm angles [rad] (clamped to the limits first).
            move_base: False keeps the base fixed (arm-only IK, 6 columns); True also moves x, y, yaw.
            iterations: DLS steps (a fixed number: no early exit, so no host sync).
            damping: lambda of the DLS step [m]; trades accuracy near singularities for smooth steps.
            rotation_weight: [m/rad] how much 1 rad of orientation error counts against 1 m of position.
            symmetric: a parallel gripper is symmetric under a half turn about its approach (x) axis,
                so the target and the target rotated 180 deg about its own x axis are equivalent. The
                nearer of the two to the current orientation is re-chosen per world every iteration
                (cheap, and a solve that a joint limit pushes towards the other one can follow it); the
                returned angle error is against the nearer of the two for the returned pose.
            base_weight: mobility of the base relative to the arm: the base columns are scaled by it, so
                the damping cost of a base step is ``(damping / base_weight)^2`` per unit squared; values
                above 1 let the base do more of the motion, below 1 less (only with ``move_base``).
            restarts: (an addition to the base API) extra starts per world: the arm angles drawn uniformly
                within the limits (the base start is kept), all solved in one batch of N * (1 + restarts).
                A restart replaces the caller's start only where it lowers the weighted error by more
                than 1e-6 m^2 (about 1 mm), so a start that converges keeps its own IK branch.
            seed: seed of the restarts' random arm angles (deterministic per seed and device).
            kernel: run the iterations as one Warp kernel launch (:mod:`gamma_newton.sim.ik_kernels`,
                float32 only) instead of about 2,100 torch operators per iteration; the same rules,
                with this torch path as its reference.
        Returns:
            base (N, 3), arm_q (N, num_arm), position error (N,) [m], angle error (N,) [rad] of the
            returned configuration.
        """
        n = target.shape[0]
        target = target.to(device=self.device, dtype=self.dtype)
        z = self._variables(base, arm_q)
        if restarts > 0:
            gen = torch.Generator(device=self.device).manual_seed(seed)
            u = torch.rand((restarts * n, self.num_arm), generator=gen, device=self.device, dtype=self.dtype)
            arm_seeds = self.arm_lower + (self.arm_upper - self.arm_lower) * u
            z = torch.cat([z, torch.cat([z[:, :NUM_BASE].repeat(restarts, 1), arm_seeds], -1)], 0)
            target = target.repeat(1 + restarts, 1)
        solve = self._solve_kernel if kernel else self._solve
        z, pos_err, ang_err, cost = solve(target, z, move_base=move_base, iterations=iterations, damping=damping,
                                          rotation_weight=rotation_weight, symmetric=symmetric, base_weight=base_weight)
        if restarts > 0:
            # (1 + restarts, N): restart-major, as built above.
            cost = cost.view(1 + restarts, n).clone()
            cost[1:] += 1e-6
            pick = cost.argmin(0)
            rows = pick * n + torch.arange(n, device=self.device)
            z, pos_err, ang_err = z[rows], pos_err[rows], ang_err[rows]
        return z[:, :NUM_BASE], z[:, NUM_BASE:], pos_err, ang_err

    def _solve(self, target: torch.Tensor, z: torch.Tensor, *, move_base: bool, iterations: int, damping: float,
               rotation_weight: float, symmetric: bool, base_weight: float):
        """DLS on variables z (M, 9) -> (best z (M, 9), position error (M,) [m], angle error (M,) [rad], cost (M,))."""
        m = z.shape[0]
        z = z.clone()
        z[:, NUM_BASE:] = torch.maximum(torch.minimum(z[:, NUM_BASE:], self.arm_upper), self.arm_lower)
        first = 0 if move_base else NUM_BASE
        scale = torch.ones(self.num_vars - first, dtype=self.dtype, device=self.device)
        if move_base:
            scale[:NUM_BASE] = base_weight
        # Built by fills on the device, not torch.tensor(list): a host-to-device copy would wait for the stream.
        row_weight = torch.ones(6, dtype=self.dtype, device=self.device)
        row_weight[3:] = rotation_weight
        eye = torch.eye(6, dtype=self.dtype, device=self.device) * damping**2
        free_base = torch.ones((m, NUM_BASE - first), dtype=torch.bool, device=self.device)

        best_z = z.clone()
        best_cost = torch.full((m,), float("inf"), dtype=self.dtype, device=self.device)
        # inf, not 0: a world whose error is NaN throughout must not report success.
        best_pos = torch.full((m,), float("inf"), dtype=self.dtype, device=self.device)
        best_ang = torch.full((m,), float("inf"), dtype=self.dtype, device=self.device)
        for it in range(iterations + 1):
            pose, jac = self._chain(z, with_jacobian=it < iterations)
            e_p, e_r = self._errors(pose, target, symmetric)
            pos_err = torch.linalg.norm(e_p, dim=-1)
            ang_err = torch.linalg.norm(e_r, dim=-1)
            cost = pos_err**2 + (rotation_weight * ang_err) ** 2
            better = cost < best_cost
            best_z = torch.where(better[:, None], z, best_z)
            best_cost = torch.where(better, cost, best_cost)
            best_pos = torch.where(better, pos_err, best_pos)
            best_ang = torch.where(better, ang_err, best_ang)
            if it == iterations:
                break
            # Clip by norm, not per component, so the step keeps the error's direction.
            e_p = e_p * (CLIP_POSITION / pos_err.clamp_min(CLIP_POSITION))[:, None]
            e_r = e_r * (CLIP_ANGLE / ang_err.clamp_min(CLIP_ANGLE))[:, None]
            e = torch.cat([e_p, e_r], -1) * row_weight
            j = jac[:, :, first:] * row_weight[:, None] * scale
            dz = self._dls_step(j, e, eye) * scale
            arm, arm_dz = z[:, NUM_BASE:], dz[:, NUM_BASE - first:]
            blocked = ((arm <= self.arm_lower) & (arm_dz < 0)) | ((arm >= self.arm_upper) & (arm_dz > 0))
            keep = torch.cat([free_base, ~blocked], -1)
            dz = self._dls_step(j * keep[:, None, :], e, eye) * scale
            z = torch.cat([z[:, :first], z[:, first:] + dz], -1)
            z[:, NUM_BASE:] = torch.maximum(torch.minimum(z[:, NUM_BASE:], self.arm_upper), self.arm_lower)
        return best_z, best_pos, best_ang, best_cost

    def _kernel_chain(self) -> tuple:
        """The chain's steps as Warp arrays on this device (built on first use): kind, variable,
        constant translation, constant rotation, motion axis."""
        if self._chain_arrays is None:
            from gamma_newton.sim import ik_kernels

            kinds = {"fixed": ik_kernels.STEP_FIXED, "prismatic": ik_kernels.STEP_PRISMATIC, "revolute": ik_kernels.STEP_REVOLUTE}
            host = lambda t, size: np.zeros(size) if t is None else t.detach().double().cpu().numpy()  # noqa: E731
            device = str(self.device)
            self._chain_arrays = (
                wp.array([kinds[s.kind] for s in self._steps], dtype=wp.int32, device=device),
                wp.array([s.var for s in self._steps], dtype=wp.int32, device=device),
                wp.array([host(s.pos, 3) for s in self._steps], dtype=wp.vec3, device=device),
                wp.array([host(s.quat, 4) if s.quat is not None else (0.0, 0.0, 0.0, 1.0) for s in self._steps],
                         dtype=wp.quat, device=device),
                wp.array([host(s.axis, 3) for s in self._steps], dtype=wp.vec3, device=device),
                wp.from_torch(self.arm_lower.contiguous()), wp.from_torch(self.arm_upper.contiguous()),
            )
        return self._chain_arrays

    def _solve_kernel(self, target: torch.Tensor, z: torch.Tensor, *, move_base: bool, iterations: int, damping: float,
                      rotation_weight: float, symmetric: bool, base_weight: float):
        """:meth:`_solve` as one launch of :func:`gamma_newton.sim.ik_kernels.dls_solve` (float32)."""
        from gamma_newton.sim import ik_kernels

        if self.dtype != torch.float32:
            raise ValueError(f"ArmKinematics.solve(kernel=True) runs in float32; this chain is {self.dtype}: "
                             "pass kernel=False for the torch solve")
        if self.num_vars > ik_kernels.MAX_VARS:
            raise ValueError(f"ArmKinematics.solve(kernel=True) holds at most {ik_kernels.MAX_VARS} variables; this "
                             f"chain has {self.num_vars}: pass kernel=False for the torch solve")
        m = z.shape[0]
        target = target.contiguous()
        z = z.to(dtype=self.dtype).contiguous()
        best_z = torch.empty_like(z)
        errors = torch.empty((3, m), dtype=self.dtype, device=self.device)
        if m > 0:
            kind, var, pos, rot, axis, lower, upper = self._kernel_chain()
            # On CUDA, on torch's current stream: ordered with the torch operations around it.
            stream = wp.stream_from_torch(torch.cuda.current_stream(self.device)) if self.device.type == "cuda" else None
            wp.launch(ik_kernels.dls_solve, dim=m, device=str(self.device), stream=stream,
                      inputs=[wp.from_torch(target), wp.from_torch(z), kind, var, pos, rot, axis, lower, upper,
                              self.num_vars, int(move_base), int(iterations), float(damping), float(rotation_weight),
                              int(symmetric), float(base_weight), CLIP_POSITION, CLIP_ANGLE],
                      outputs=[wp.from_torch(best_z), wp.from_torch(errors[0]), wp.from_torch(errors[1]),
                               wp.from_torch(errors[2])])
        return best_z, errors[0], errors[1], errors[2]
