"""Every Warp kernel of the world against a numpy reference on random inputs."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

from gamma_newton.sim import kernels

from conftest import TEST_DEVICE as DEVICE  # noqa: E402
from helpers import quat_to_mat  # noqa: E402


def _arr(a, dtype):
    return wp.array(np.ascontiguousarray(a), dtype=dtype, device=DEVICE)


def _layout(rng, n, n_arm, total):
    """Random disjoint index sets into a flat array of ``total`` coordinates."""
    perm = rng.permutation(total)[: n * (3 + n_arm + 1)].reshape(n, 3 + n_arm + 1)
    return perm[:, :3], perm[:, 3 : 3 + n_arm], perm[:, 3 + n_arm]


def apply_actions_ref(actions, base_q, base_qd, arm_q, grip_q, lo, hi, q, vmax, vlat, wmax, scale, g_open, g_closed, tq, tqd):
    tq, tqd = tq.copy(), tqd.copy()
    a = np.clip(actions, -1, 1)
    for w in range(actions.shape[0]):
        yaw = q[base_q[w, 2]]
        vx, vy, wz = a[w, 0] * vmax, a[w, 1] * vlat, a[w, 2] * wmax
        tqd[base_qd[w, 0]] = np.cos(yaw) * vx - np.sin(yaw) * vy
        tqd[base_qd[w, 1]] = np.sin(yaw) * vx + np.cos(yaw) * vy
        tqd[base_qd[w, 2]] = wz
        tq[arm_q[w]] = np.clip(tq[arm_q[w]] + scale * a[w, 3 : 3 + arm_q.shape[1]], lo, hi)
        tq[grip_q[w]] = g_closed if actions[w, -1] > 0 else g_open
    return tq, tqd


@pytest.mark.parametrize("seed", range(5))
def test_apply_actions_matches_numpy(seed):
    rng = np.random.default_rng(seed)
    n, n_arm, total = 7, 6, 200
    base_q, arm_q, grip_q = _layout(rng, n, n_arm, total)
    base_qd = rng.permutation(total)[: n * 3].reshape(n, 3)
    actions = rng.uniform(-1.6, 1.6, (n, 3 + n_arm + 1)).astype(np.float32)
    q = rng.uniform(-4, 4, total).astype(np.float32)
    lo = rng.uniform(-2, -0.1, n_arm).astype(np.float32)
    hi = rng.uniform(0.1, 2, n_arm).astype(np.float32)
    tq = rng.uniform(-2.5, 2.5, total).astype(np.float32)
    tqd = rng.uniform(-1, 1, total).astype(np.float32)
    ref_q, ref_qd = apply_actions_ref(actions, base_q, base_qd, arm_q, grip_q, lo, hi, q, 0.8, 0.6, 1.2, 0.1, -1.5, 0.0, tq, tqd)
    out_q, out_qd = _arr(tq, wp.float32), _arr(tqd, wp.float32)
    wp.launch(
        kernels.apply_actions, dim=n,
        inputs=[_arr(actions, wp.float32), _arr(base_q.astype(np.int32), wp.int32), _arr(base_qd.astype(np.int32), wp.int32),
                _arr(arm_q.astype(np.int32), wp.int32), _arr(grip_q.astype(np.int32), wp.int32), _arr(lo, wp.float32),
                _arr(hi, wp.float32), _arr(q, wp.float32), 0.8, 0.6, 1.2, 0.1, -1.5, 0.0],
        outputs=[out_q, out_qd], device=DEVICE,
    )
    np.testing.assert_allclose(out_q.numpy(), ref_q, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(out_qd.numpy(), ref_qd, rtol=1e-5, atol=1e-6)


def test_compose_mount_transforms_matches_numpy():
    rng = np.random.default_rng(3)
    bodies = np.zeros((10, 7), dtype=np.float32)
    bodies[:, :3] = rng.normal(size=(10, 3))
    quats = rng.normal(size=(10, 4))
    bodies[:, 3:] = quats / np.linalg.norm(quats, axis=1, keepdims=True)
    mount_q = rng.normal(size=4)
    mount_q /= np.linalg.norm(mount_q)
    mount_p = rng.normal(size=3)
    idx = rng.integers(0, 10, 6).astype(np.int32)
    out = wp.zeros(6, dtype=wp.transform, device=DEVICE)
    wp.launch(
        kernels.compose_mount_transforms, dim=6,
        inputs=[wp.array(bodies, dtype=wp.transform, device=DEVICE), _arr(idx, wp.int32),
                wp.transform(wp.vec3(*mount_p), wp.quat(*mount_q))],
        outputs=[out], device=DEVICE,
    )
    got = out.numpy()
    for i, b in enumerate(idx):
        rb = quat_to_mat(bodies[b, 3:])
        expect_p = bodies[b, :3] + rb @ mount_p
        expect_r = rb @ quat_to_mat(mount_q)
        np.testing.assert_allclose(got[i, :3], expect_p, atol=1e-5)
        np.testing.assert_allclose(quat_to_mat(got[i, 3:]), expect_r, atol=1e-5)


def test_depth_valid_range_matches_numpy():
    rng = np.random.default_rng(4)
    depth = rng.uniform(-1, 6, (3, 5, 7)).astype(np.float32)
    depth[0, 0, 0] = np.nan
    depth[1, 2, 3] = np.inf
    depth[2, 4, 6] = 0.0
    ref = np.where((depth >= 0.2) & (depth <= 4.0), depth, 0.0)
    arr = _arr(depth, wp.float32)
    wp.launch(kernels.depth_valid_range, dim=depth.shape, inputs=[arr, 0.2, 4.0], device=DEVICE)
    np.testing.assert_array_equal(arr.numpy(), ref)


def test_check_worlds_matches_numpy():
    rng = np.random.default_rng(5)
    n = 6
    q_start = np.array([0, 4, 9, 9, 15, 20, 24], dtype=np.int32)
    qd_start = np.array([0, 3, 7, 8, 13, 17, 20], dtype=np.int32)
    q = rng.normal(size=24).astype(np.float32)
    qd = rng.normal(size=20).astype(np.float32)
    q[5] = np.nan  # world 1
    qd[14] = 500.0  # world 4
    qd[19] = -np.inf  # world 5
    ref = np.zeros(n, dtype=np.int32)
    for w in range(n):
        qs, qe, ds, de = q_start[w], q_start[w + 1], qd_start[w], qd_start[w + 1]
        bad = (~np.isfinite(q[qs:qe])).any() or (~np.isfinite(qd[ds:de])).any() or (np.abs(qd[ds:de]) > 100).any()
        ref[w] = int(bad)
    flags = wp.zeros(n, dtype=wp.int32, device=DEVICE)
    count = wp.zeros(1, dtype=wp.int32, device=DEVICE)
    wp.launch(kernels.check_worlds, dim=n, inputs=[_arr(q, wp.float32), _arr(qd, wp.float32), _arr(q_start, wp.int32),
                                                   _arr(qd_start, wp.int32), 100.0], outputs=[flags, count], device=DEVICE)
    np.testing.assert_array_equal(flags.numpy(), ref)
    assert ref.tolist() == [0, 1, 0, 0, 1, 1]
    assert count.numpy()[0] == 3


def test_reset_worlds_matches_numpy_and_leaves_others_untouched():
    """Masked worlds get their next bank episode, the robot at the world's curriculum level, and a
    finger that mimics the gripper joint starts at the gripper's opening."""
    rng = np.random.default_rng(6)
    n, e, k, n_arm = 4, 3, 2, 6
    q_per, qd_per = 3 + n_arm + 2 + 7 * k, 3 + n_arm + 2 + 6 * k
    q_ws = (np.arange(n + 1) * q_per).astype(np.int32)
    qd_ws = (np.arange(n + 1) * qd_per).astype(np.int32)
    base_q = np.stack([q_ws[:-1] + i for i in range(3)], 1).astype(np.int32)
    arm_q = np.stack([q_ws[:-1] + 3 + i for i in range(n_arm)], 1).astype(np.int32)
    grip_q = (q_ws[:-1] + 3 + n_arm).astype(np.int32)
    mimic_q = (q_ws[:-1] + 4 + n_arm).astype(np.int32)[:, None]  # (N, 1): one follower finger
    obj_q = np.stack([q_ws[:-1] + 5 + n_arm + 7 * i for i in range(k)], 1).astype(np.int32)
    levels = 3
    bank_robot = rng.normal(size=(n, e, levels, 3)).astype(np.float32)  # a spawn per curriculum level
    level = np.array([2, 1, 0, 1], dtype=np.int32)
    bank_obj = rng.normal(size=(n, e, k, 7)).astype(np.float32)
    bank_goal = rng.normal(size=(n, e, 3)).astype(np.float32)
    bank_target = rng.integers(0, k, (n, e)).astype(np.int32)
    arm_init = rng.normal(size=n_arm).astype(np.float32)
    slot = np.array([0, 2, 1, 0], dtype=np.int32)
    mask = np.array([1, 0, 1, 0], dtype=np.int32)
    q = rng.normal(size=n * q_per).astype(np.float32)
    qd = rng.normal(size=n * qd_per).astype(np.float32)
    tq = rng.normal(size=n * q_per).astype(np.float32)
    tqd = rng.normal(size=n * qd_per).astype(np.float32)
    goal = rng.normal(size=(n, 3)).astype(np.float32)
    tslot = rng.integers(0, k, n).astype(np.int32)

    ref = [a.copy() for a in (q, qd, tq, tqd, goal, tslot, slot)]
    rq, rqd, rtq, rtqd, rgoal, rts, rslot = ref
    for w in np.flatnonzero(mask):
        kk = (slot[w] + 1) % e
        rslot[w] = kk
        rq[base_q[w]] = bank_robot[w, kk, level[w]]
        rq[arm_q[w]] = arm_init
        rtq[arm_q[w]] = arm_init
        rq[grip_q[w]] = -1.2
        rtq[grip_q[w]] = -1.2
        rq[mimic_q[w]] = -1.2  # the follower's position only: its drive target is not the gripper's
        for o in range(k):
            rq[obj_q[w, o] : obj_q[w, o] + 7] = bank_obj[w, kk, o]
        rqd[qd_ws[w] : qd_ws[w + 1]] = 0
        rtqd[qd_ws[w] : qd_ws[w + 1]] = 0
        rgoal[w] = bank_goal[w, kk]
        rts[w] = bank_target[w, kk]

    arrs = dict(q=_arr(q, wp.float32), qd=_arr(qd, wp.float32), tq=_arr(tq, wp.float32), tqd=_arr(tqd, wp.float32),
                goal=_arr(goal, wp.vec3), ts=_arr(tslot, wp.int32), slot=_arr(slot, wp.int32))
    wp.launch(
        kernels.reset_worlds, dim=n,
        inputs=[_arr(mask, wp.int32), e, _arr(base_q, wp.int32), _arr(arm_q, wp.int32), _arr(grip_q, wp.int32),
                _arr(mimic_q, wp.int32), _arr(obj_q, wp.int32), _arr(qd_ws, wp.int32), _arr(bank_robot, wp.float32), _arr(bank_obj, wp.float32),
                _arr(bank_goal, wp.float32), _arr(bank_target, wp.int32), _arr(arm_init, wp.float32), -1.2,
                _arr(level, wp.int32), arrs["slot"]],
        outputs=[arrs["q"], arrs["qd"], arrs["tq"], arrs["tqd"], arrs["goal"], arrs["ts"]], device=DEVICE,
    )
    for name, expect in zip(("q", "qd", "tq", "tqd", "goal", "ts", "slot"), ref):
        np.testing.assert_array_equal(arrs[name].numpy(), expect, err_msg=name)
    # The unmasked worlds are bit-identical to their inputs.
    for w in np.flatnonzero(mask == 0):
        np.testing.assert_array_equal(arrs["q"].numpy()[q_ws[w] : q_ws[w + 1]], q[q_ws[w] : q_ws[w + 1]])


def test_world_mask_to_articulation_mask():
    art_world = np.array([0, 0, 1, 2, 2, 2, 3], dtype=np.int32)
    mask = np.array([0, 1, 1, 0], dtype=np.int32)
    art = wp.zeros(7, dtype=wp.bool, device=DEVICE)
    solver = wp.zeros(5, dtype=wp.bool, device=DEVICE)
    wp.launch(kernels.world_mask_to_articulation_mask, dim=7, inputs=[_arr(mask, wp.int32), _arr(art_world, wp.int32)],
              outputs=[art, solver], device=DEVICE)
    np.testing.assert_array_equal(art.numpy(), mask[art_world].astype(bool))
    np.testing.assert_array_equal(solver.numpy(), [False, True, True, False, False])


def test_update_episodes_and_clear_match_numpy():
    rng = np.random.default_rng(7)
    n, max_len = 12, 50
    lengths = rng.integers(0, max_len + 3, n).astype(np.int64)
    blown = (rng.random(n) < 0.3).astype(np.int32)
    expect_len = lengths + 1
    expect_mask = ((expect_len >= max_len) | (blown != 0)).astype(np.int32)
    arr_len = _arr(lengths, wp.int64)
    mask = wp.full(n, 7, dtype=wp.int32, device=DEVICE)  # poisoned: every entry must be written
    wp.launch(kernels.update_episodes, dim=n, inputs=[_arr(blown, wp.int32), max_len], outputs=[arr_len, mask], device=DEVICE)
    np.testing.assert_array_equal(arr_len.numpy(), expect_len)
    np.testing.assert_array_equal(mask.numpy(), expect_mask)
    assert 0 < expect_mask.sum() < n
    wp.launch(kernels.clear_masked_lengths, dim=n, inputs=[mask], outputs=[arr_len], device=DEVICE)
    np.testing.assert_array_equal(arr_len.numpy(), np.where(expect_mask != 0, 0, expect_len))


def test_solver_overflow_collect_and_count_match_numpy():
    """Substep bitmasks OR into the step's; a step's worlds are counted once per kind (iteration limit,
    capacity), whatever their number of substeps or bits."""
    from gamma_newton.envs.mm_env import ITERATION_LIMIT_BITS

    rng = np.random.default_rng(11)
    n, substeps = 64, 5
    bits = rng.choice([0, 1, 2, 4, 512, 1024, 65536, 131072], size=(substeps, n), p=[0.6] + [0.4 / 7] * 7).astype(np.int32)
    step = wp.zeros(n, dtype=wp.int32, device=DEVICE)
    for s in range(substeps):
        wp.launch(kernels.collect_solver_overflow, dim=n, inputs=[_arr(bits[s], wp.int32)], outputs=[step], device=DEVICE)
    ored = np.bitwise_or.reduce(bits, axis=0)
    np.testing.assert_array_equal(step.numpy(), ored)
    counts = wp.zeros(2, dtype=wp.int32, device=DEVICE)
    wp.launch(kernels.count_solver_overflow, dim=n, inputs=[step, ITERATION_LIMIT_BITS], outputs=[counts], device=DEVICE)
    expected = [int(((ored & ITERATION_LIMIT_BITS) != 0).sum()), int(((ored & ~ITERATION_LIMIT_BITS) != 0).sum())]
    assert counts.numpy().tolist() == expected and min(expected) > 0
