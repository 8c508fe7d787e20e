"""Warp kernels of the vectorized world (no torch here).

Index arrays are absolute indices into Newton's flat arrays, precomputed per world at build time:
``*_q_idx`` index the coordinate layout (``joint_q``, ``control.joint_target_q``), ``*_qd_idx``
the DoF layout (``joint_qd``, ``control.joint_target_qd``). Each kernel has a numpy reference in
``tests/test_kernels.py``.
"""

from __future__ import annotations

import warp as wp

__all__ = [
    "apply_actions",
    "check_worlds",
    "collect_solver_overflow",
    "compose_mount_transforms",
    "count_solver_overflow",
    "depth_valid_range",
    "reset_worlds",
    "update_episodes",
    "world_mask_to_articulation_mask",
]


@wp.kernel(enable_backward=False)
def apply_actions(
    actions: wp.array2d[wp.float32],
    base_q_idx: wp.array2d[wp.int32],
    base_qd_idx: wp.array2d[wp.int32],
    arm_q_idx: wp.array2d[wp.int32],
    grip_q_idx: wp.array[wp.int32],
    arm_lower: wp.array[wp.float32],
    arm_upper: wp.array[wp.float32],
    joint_q: wp.array[wp.float32],
    max_lin_vel: wp.float32,
    max_lat_vel: wp.float32,
    max_yaw_rate: wp.float32,
    arm_scale: wp.float32,
    grip_open: wp.float32,
    grip_closed: wp.float32,
    joint_target_q: wp.array[wp.float32],
    joint_target_qd: wp.array[wp.float32],
):
    """Turn policy actions into drive targets. Launch dim: worlds.

    ``actions[w]`` = (vx, vy, yaw rate, arm residual x n_arm, gripper), each clipped to [-1, 1]:
    the base velocity (forward up to ``max_lin_vel``, lateral up to ``max_lat_vel``) is commanded in the body frame and rotated by the current yaw into the
    world-frame D6 velocity targets; each arm target moves by ``arm_scale * a`` [rad] and is clipped
    to the joint limits; the gripper closes for ``a > 0`` and opens otherwise.
    """
    w = wp.tid()
    n_arm = arm_q_idx.shape[1]
    vx = wp.clamp(actions[w, 0], -1.0, 1.0) * max_lin_vel
    vy = wp.clamp(actions[w, 1], -1.0, 1.0) * max_lat_vel
    wz = wp.clamp(actions[w, 2], -1.0, 1.0) * max_yaw_rate
    yaw = joint_q[base_q_idx[w, 2]]
    c = wp.cos(yaw)
    s = wp.sin(yaw)
    joint_target_qd[base_qd_idx[w, 0]] = c * vx - s * vy
    joint_target_qd[base_qd_idx[w, 1]] = s * vx + c * vy
    joint_target_qd[base_qd_idx[w, 2]] = wz
    for j in range(n_arm):
        i = arm_q_idx[w, j]
        a = wp.clamp(actions[w, 3 + j], -1.0, 1.0)
        joint_target_q[i] = wp.clamp(joint_target_q[i] + arm_scale * a, arm_lower[j], arm_upper[j])
    g = actions[w, 3 + n_arm]
    if g > 0.0:
        joint_target_q[grip_q_idx[w]] = grip_closed
    else:
        joint_target_q[grip_q_idx[w]] = grip_open


@wp.kernel(enable_backward=False)
def compose_mount_transforms(
    body_q: wp.array[wp.transform],
    mount_body: wp.array[wp.int32],
    mount: wp.transform,
    out: wp.array[wp.transform],
):
    """World pose of a body-mounted frame: ``out[i] = body_q[mount_body[i]] * mount``. Launch dim: views."""
    i = wp.tid()
    out[i] = wp.transform_multiply(body_q[mount_body[i]], mount)


@wp.kernel(enable_backward=False)
def depth_valid_range(depth: wp.array3d[wp.float32], min_range: wp.float32, max_range: wp.float32):
    """Mark depth outside [min_range, max_range] (and misses, which read 0) invalid (0), in place.

    Launch dim: (views, height, width).
    """
    v, y, x = wp.tid()
    d = depth[v, y, x]
    if not (d >= min_range and d <= max_range):
        depth[v, y, x] = 0.0


@wp.kernel(enable_backward=False)
def check_worlds(
    joint_q: wp.array[wp.float32],
    joint_qd: wp.array[wp.float32],
    q_world_start: wp.array[wp.int32],
    qd_world_start: wp.array[wp.int32],
    max_speed: wp.float32,
    blown_up: wp.array[wp.int32],
    blowup_count: wp.array[wp.int32],
):
    """Flag worlds whose state is non-finite or moving faster than ``max_speed``. Launch dim: worlds.

    ``blown_up[w]`` is set to 1 or 0; ``blowup_count[0]`` accumulates the number of flagged worlds.
    """
    w = wp.tid()
    bad = int(0)
    for i in range(q_world_start[w], q_world_start[w + 1]):
        if not wp.isfinite(joint_q[i]):
            bad = 1
    for i in range(qd_world_start[w], qd_world_start[w + 1]):
        v = joint_qd[i]
        if not wp.isfinite(v) or wp.abs(v) > max_speed:
            bad = 1
    blown_up[w] = bad
    if bad != 0:
        wp.atomic_add(blowup_count, 0, 1)


@wp.kernel(enable_backward=False)
def collect_solver_overflow(overflow: wp.array[wp.int32], step_overflow: wp.array[wp.int32]):
    """OR one substep's per-world overflow bitmask (MuJoCo-Warp's ``OverflowType`` bits, as
    SolverMuJoCo reports them) into ``step_overflow``. Launch dim: worlds."""
    w = wp.tid()
    step_overflow[w] = step_overflow[w] | overflow[w]


@wp.kernel(enable_backward=False)
def count_solver_overflow(step_overflow: wp.array[wp.int32], limit_bits: wp.int32, counts: wp.array[wp.int32]):
    """Count the worlds of a policy step whose solver hit an iteration limit (any of ``limit_bits``)
    into ``counts[0]`` and those that overflowed a capacity (any other bit: contacts or constraint
    rows dropped) into ``counts[1]``. Launch dim: worlds."""
    w = wp.tid()
    bits = step_overflow[w]
    if (bits & limit_bits) != 0:
        wp.atomic_add(counts, 0, 1)
    if (bits & ~limit_bits) != 0:
        wp.atomic_add(counts, 1, 1)


@wp.kernel(enable_backward=False)
def reset_worlds(
    reset_mask: wp.array[wp.int32],
    episode_bank_size: wp.int32,
    base_q_idx: wp.array2d[wp.int32],
    arm_q_idx: wp.array2d[wp.int32],
    grip_q_idx: wp.array[wp.int32],
    grip_mimic_q_idx: wp.array2d[wp.int32],
    obj_q_idx: wp.array2d[wp.int32],
    qd_world_start: wp.array[wp.int32],
    bank_robot: wp.array4d[wp.float32],
    bank_objects: wp.array4d[wp.float32],
    bank_goal: wp.array3d[wp.float32],
    bank_target: wp.array2d[wp.int32],
    arm_init: wp.array[wp.float32],
    grip_open: wp.float32,
    curriculum_level: wp.array[wp.int32],
    episode_slot: wp.array[wp.int32],
    joint_q: wp.array[wp.float32],
    joint_qd: wp.array[wp.float32],
    joint_target_q: wp.array[wp.float32],
    joint_target_qd: wp.array[wp.float32],
    p_goal: wp.array[wp.vec3],
    target_slot: wp.array[wp.int32],
):
    """Start the next pre-generated episode in every world with ``reset_mask[w] != 0``.

    Launch dim: worlds. ``episode_slot[w]`` advances to ``(slot + 1) % episode_bank_size`` and the
    world's joint state (``grip_mimic_q_idx`` [N, M]: finger coordinates that follow the driven
    gripper joint, set to its opening; M may be 0), drive targets, ``p_goal`` and ``target_slot`` are
    written from the bank
    (``bank_robot`` [N, E, L, 3] x/y/yaw per spawn level, read at ``curriculum_level[w]``;
    ``bank_objects`` [N, E, K, 7] pose xyz + quat xyzw, ``bank_goal`` [N, E, 3], ``bank_target``
    [N, E]). All velocities in the world are zeroed.
    Worlds with a zero mask are not touched at all.
    """
    w = wp.tid()
    if reset_mask[w] == 0:
        return
    k = (episode_slot[w] + 1) % episode_bank_size
    episode_slot[w] = k
    for j in range(3):
        joint_q[base_q_idx[w, j]] = bank_robot[w, k, curriculum_level[w], j]
    for j in range(arm_q_idx.shape[1]):
        joint_q[arm_q_idx[w, j]] = arm_init[j]
        joint_target_q[arm_q_idx[w, j]] = arm_init[j]
    joint_q[grip_q_idx[w]] = grip_open
    joint_target_q[grip_q_idx[w]] = grip_open
    # Fingers that mimic the driven one start where the constraint will hold them, not where the
    # last episode left them (a mismatch would be a constraint violation the solver snaps out).
    for j in range(grip_mimic_q_idx.shape[1]):
        joint_q[grip_mimic_q_idx[w, j]] = grip_open
    for o in range(obj_q_idx.shape[1]):
        start = obj_q_idx[w, o]
        for j in range(7):
            joint_q[start + j] = bank_objects[w, k, o, j]
    for i in range(qd_world_start[w], qd_world_start[w + 1]):
        joint_qd[i] = 0.0
        joint_target_qd[i] = 0.0
    p_goal[w] = wp.vec3(bank_goal[w, k, 0], bank_goal[w, k, 1], bank_goal[w, k, 2])
    target_slot[w] = bank_target[w, k]


@wp.kernel(enable_backward=False)
def world_mask_to_articulation_mask(
    reset_mask: wp.array[wp.int32],
    articulation_world: wp.array[wp.int32],
    articulation_mask: wp.array[wp.bool],
    solver_world_mask: wp.array[wp.bool],
):
    """Expand a per-world reset mask to articulations (for FK) and to the solver's world mask.

    Launch dim: articulations. ``solver_world_mask`` has worlds + 1 entries (the last is Newton's
    global world, never reset here); entries are written by the articulation threads.
    """
    a = wp.tid()
    w = articulation_world[a]
    on = reset_mask[w] != 0
    articulation_mask[a] = on
    solver_world_mask[w] = on


@wp.kernel(enable_backward=False)
def update_episodes(
    blown_up: wp.array[wp.int32],
    max_episode_length: wp.int64,
    episode_length: wp.array[wp.int64],
    reset_mask: wp.array[wp.int32],
):
    """Count the step and flag worlds to reset (time-out or blow-up). Launch dim: worlds.

    ``episode_length[w]`` is incremented; ``reset_mask[w]`` = 1 when it reaches
    ``max_episode_length`` or the world blew up, else 0. The reset itself zeroes the length.
    """
    w = wp.tid()
    n = episode_length[w] + wp.int64(1)
    episode_length[w] = n
    if n >= max_episode_length or blown_up[w] != 0:
        reset_mask[w] = 1
    else:
        reset_mask[w] = 0


@wp.kernel(enable_backward=False)
def clear_masked_lengths(reset_mask: wp.array[wp.int32], episode_length: wp.array[wp.int64]):
    """Zero the episode length of every reset world. Launch dim: worlds."""
    w = wp.tid()
    if reset_mask[w] != 0:
        episode_length[w] = wp.int64(0)
