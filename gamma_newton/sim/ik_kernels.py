"""Warp kernel of the damped-least-squares IK of :class:`gamma_newton.sim.kinematics.ArmKinematics`.

One thread solves one row (a target pose and a start configuration) through every iteration, so a
solve is one launch, however many iterations and rows it has. The torch solve
(``ArmKinematics.solve(kernel=False)``) issues about 2,100 small operators per iteration; a planner
that solves 180 iterations per plan is launch-bound with it on every device. The torch solve is this
kernel's reference (tests/test_ik_kernel.py): the same chain, error, clipping, active set and
best-iterate rules, in float32. No torch here.

The chain is the list of elementary steps of ``ArmKinematics`` (see its module docstring):
``step_kind`` 0 constant transform (``step_pos``, ``step_quat``), 1 translation by variable
``step_var`` along ``step_axis``, 2 rotation by it about ``step_axis``. Variables: base x, y, yaw,
then the arm joints (at most ``MAX_VARS`` in all).
"""

from __future__ import annotations

import warp as wp

__all__ = ["MAX_VARS", "STEP_FIXED", "STEP_PRISMATIC", "STEP_REVOLUTE", "dls_solve"]

MAX_VARS = 12
"""Largest number of chain variables (3 base + up to 9 arm joints) the kernel holds in registers."""
NUM_BASE = 3
STEP_FIXED, STEP_PRISMATIC, STEP_REVOLUTE = 0, 1, 2

_vec_vars = wp.types.vector(length=MAX_VARS, dtype=wp.float32)
_mat6_vars = wp.types.matrix(shape=(6, MAX_VARS), dtype=wp.float32)
_mat3_vars = wp.types.matrix(shape=(3, MAX_VARS), dtype=wp.float32)
_mat66 = wp.types.matrix(shape=(6, 6), dtype=wp.float32)
_vec6 = wp.types.vector(length=6, dtype=wp.float32)


@wp.func
def _quat_angle(a: wp.quat, b: wp.quat) -> float:
    """Rotation angle [rad] between a and b, sign-insensitive (as ``kinematics.quat_angle``)."""
    d = a * wp.quat_inverse(b)
    return 2.0 * wp.atan2(wp.length(wp.vec3(d[0], d[1], d[2])), wp.abs(d[3]))


@wp.func
def _rotation_vector(q: wp.quat) -> wp.vec3:
    """Axis * angle [rad] of unit q, angle in [0, pi] (as ``kinematics.rotation_vector``)."""
    if q[3] < 0.0:
        q = wp.quat(-q[0], -q[1], -q[2], -q[3])
    v = wp.vec3(q[0], q[1], q[2])
    s = wp.length(v)
    scale = 2.0 / wp.max(q[3], 1e-12)
    if s > 1e-7:
        scale = 2.0 * wp.atan2(s, q[3]) / wp.max(s, 1e-12)
    return v * scale


@wp.func
def _clamp_keeping_nan(x: float, lower: float, upper: float) -> float:
    """x clamped to [lower, upper] by comparisons, so NaN stays NaN (wp.min / wp.max would return the
    other argument, as torch.minimum / maximum do not)."""
    if x < lower:
        return lower
    if x > upper:
        return upper
    return x


@wp.func
def _chain(z: _vec_vars, kind: wp.array[wp.int32], var: wp.array[wp.int32], pos: wp.array[wp.vec3],
           rot: wp.array[wp.quat], axis: wp.array[wp.vec3]):
    """Grasp-frame pose (transform) of variables z, the steps composed from the world on, and its
    (6, MAX_VARS) world-frame Jacobian (rows: linear, angular; columns of unused variables zero)."""
    p = wp.vec3(0.0)
    q = wp.quat_identity()
    axes = _mat3_vars()  # per variable: its motion axis in the world and a point on it
    points = _mat3_vars()
    revolute = _vec_vars()
    for s in range(kind.shape[0]):
        k = kind[s]
        if k == STEP_FIXED:
            p = p + wp.quat_rotate(q, pos[s])
            q = q * rot[s]
        else:
            v = var[s]
            world_axis = wp.quat_rotate(q, axis[s])
            for r in range(3):
                axes[r, v] = world_axis[r]
                points[r, v] = p[r]
            if k == STEP_PRISMATIC:
                p = p + wp.quat_rotate(q, axis[s] * z[v])
            else:
                revolute[v] = 1.0
                half = 0.5 * z[v]
                a = axis[s] * wp.sin(half)
                q = q * wp.quat(a[0], a[1], a[2], wp.cos(half))
    jac = _mat6_vars()
    for v in range(MAX_VARS):
        world_axis = wp.vec3(axes[0, v], axes[1, v], axes[2, v])
        linear = world_axis
        angular = wp.vec3(0.0)
        if revolute[v] > 0.0:
            linear = wp.cross(world_axis, p - wp.vec3(points[0, v], points[1, v], points[2, v]))
            angular = world_axis
        for r in range(3):
            jac[r, v] = linear[r]
            jac[r + 3, v] = angular[r]
    return wp.transform(p, wp.normalize(q)), jac


@wp.func
def _dls_step(jac: _mat6_vars, e: _vec6, damping_sq: float, num_vars: int) -> _vec_vars:
    """J^T (J J^T + damping^2 I)^-1 e, through a Cholesky factorisation of the 6 x 6 normal matrix
    (pivots clamped at 1e-30, as ``kinematics.spd_solve``)."""
    normal = _mat66()
    for r in range(6):
        for c in range(6):
            acc = float(0.0)
            for v in range(num_vars):
                acc += jac[r, v] * jac[c, v]
            if r == c:
                acc += damping_sq
            normal[r, c] = acc
    low = _mat66()
    for c in range(6):
        pivot = float(1.0)
        for r in range(c, 6):
            rest = normal[r, c]
            for k in range(c):
                rest -= low[r, k] * low[c, k]
            if r == c:
                pivot = wp.sqrt(wp.max(rest, 1e-30))
            low[r, c] = rest / pivot
    y = _vec6()
    for r in range(6):  # L y = e
        acc = e[r]
        for k in range(r):
            acc -= low[r, k] * y[k]
        y[r] = acc / low[r, r]
    x = _vec6()
    for i in range(6):  # L^T x = y
        r = 5 - i
        acc = y[r]
        for k in range(r + 1, 6):
            acc -= low[k, r] * x[k]
        x[r] = acc / low[r, r]
    step = _vec_vars()
    for v in range(num_vars):
        acc = float(0.0)
        for r in range(6):
            acc += jac[r, v] * x[r]
        step[v] = acc
    return step


@wp.kernel(enable_backward=False)
def dls_solve(target: wp.array2d[wp.float32], start: wp.array2d[wp.float32],
              step_kind: wp.array[wp.int32], step_var: wp.array[wp.int32], step_pos: wp.array[wp.vec3],
              step_quat: wp.array[wp.quat], step_axis: wp.array[wp.vec3],
              arm_lower: wp.array[wp.float32], arm_upper: wp.array[wp.float32],
              num_vars: int, move_base: int, iterations: int, damping: float, rotation_weight: float,
              symmetric: int, base_weight: float, clip_position: float, clip_angle: float,
              best_z: wp.array2d[wp.float32], best_position_error: wp.array[wp.float32],
              best_angle_error: wp.array[wp.float32], best_cost: wp.array[wp.float32]):
    """Damped least squares of one row towards its grasp-frame pose. Launch dim: rows M.

    target (M, 7) position [m] and xyzw quaternion; start (M, num_vars) base x, y, yaw and arm angles.
    Out: the iterate of least weighted error ``|e_p|^2 + (rotation_weight * angle)^2`` (M, num_vars),
    its position error [m], angle error [rad] and that cost; +inf errors where no iterate was finite.
    The rules are ``ArmKinematics._solve``'s (its docstring gives their reasons).
    """
    m = wp.tid()
    target_p = wp.vec3(target[m, 0], target[m, 1], target[m, 2])
    target_q = wp.quat(target[m, 3], target[m, 4], target[m, 5], target[m, 6])
    flipped_q = target_q * wp.quat(1.0, 0.0, 0.0, 0.0)  # half a turn about the grasp frame's x axis
    z = _vec_vars()
    scale = _vec_vars()
    for v in range(num_vars):
        z[v] = start[m, v]
        scale[v] = 1.0
        if v < NUM_BASE:
            scale[v] = 0.0
            if move_base != 0:
                scale[v] = base_weight
        else:
            z[v] = _clamp_keeping_nan(z[v], arm_lower[v - NUM_BASE], arm_upper[v - NUM_BASE])
    kept_z = z
    kept_cost = float(wp.inf)
    kept_position = float(wp.inf)
    kept_angle = float(wp.inf)
    damping_sq = damping * damping
    for it in range(iterations + 1):
        pose, jac = _chain(z, step_kind, step_var, step_pos, step_quat, step_axis)
        p = wp.transform_get_translation(pose)
        q = wp.transform_get_rotation(pose)
        aim = target_q
        if symmetric != 0:
            if _quat_angle(flipped_q, q) < _quat_angle(target_q, q):
                aim = flipped_q
        e_p = target_p - p
        e_r = _rotation_vector(aim * wp.quat_inverse(q))
        position_error = wp.length(e_p)
        angle_error = wp.length(e_r)
        cost = position_error * position_error + (rotation_weight * angle_error) * (rotation_weight * angle_error)
        if cost < kept_cost:
            kept_z = z
            kept_cost = cost
            kept_position = position_error
            kept_angle = angle_error
        if it == iterations:
            break
        e_p = e_p * (clip_position / wp.max(position_error, clip_position))
        e_r = e_r * (clip_angle / wp.max(angle_error, clip_angle))
        e = _vec6(e_p[0], e_p[1], e_p[2], rotation_weight * e_r[0], rotation_weight * e_r[1], rotation_weight * e_r[2])
        for v in range(num_vars):
            for r in range(6):
                w = 1.0
                if r >= 3:
                    w = rotation_weight
                jac[r, v] = jac[r, v] * w * scale[v]
        dz = _dls_step(jac, e, damping_sq, num_vars)
        # Active set: an arm joint on a limit whose step points further out drops out of the re-solve.
        for v in range(NUM_BASE, num_vars):
            step = dz[v] * scale[v]
            lower = arm_lower[v - NUM_BASE]
            upper = arm_upper[v - NUM_BASE]
            if (z[v] <= lower and step < 0.0) or (z[v] >= upper and step > 0.0):
                for r in range(6):
                    jac[r, v] = 0.0
        dz = _dls_step(jac, e, damping_sq, num_vars)
        for v in range(num_vars):
            z[v] = z[v] + dz[v] * scale[v]
            if v >= NUM_BASE:
                z[v] = _clamp_keeping_nan(z[v], arm_lower[v - NUM_BASE], arm_upper[v - NUM_BASE])
    for v in range(num_vars):
        best_z[m, v] = kept_z[v]
    best_position_error[m] = kept_position
    best_angle_error[m] = kept_angle
    best_cost[m] = kept_cost
