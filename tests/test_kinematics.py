"""Grasp-frame kinematics (gamma_newton.sim.kinematics) against Newton's own forward kinematics.

A two-world model (so world 1's absolute indices are exercised too) is built on the CPU; the
Jacobian is checked against float64 central differences and the IK on targets that forward()
makes from random joint configurations.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import warp as wp

import newton
from conftest import compose
from gamma_newton.utils.quaternions import quat_conjugate, quat_multiply, quat_rotate
from gamma_newton.sim.kinematics import ArmKinematics, quat_angle, rotation_vector, spd_solve
from gamma_newton.sim.world import build_world

pytestmark = pytest.mark.slow

POS_TOL = 5e-3  # [m] IK success
ANG_TOL = math.radians(1.0)
MARGIN = 0.1  # [rad] targets keep this far from the joint limits (the stretched-arm and folded-elbow edges are singular)


@pytest.fixture(scope="module")
def setup():
    cfg = compose(["device=cpu"])
    world = build_world(cfg, 2, "cpu")
    kin = ArmKinematics.from_model(world.model, world.layout, cfg.robot, "cpu")
    return cfg, world, kin


def _random_configs(kin: ArmKinematics, n: int, seed: int, margin: float = 0.0):
    """(base (n, 3) within +-2 m and any yaw, arm (n, 6) uniform within the limits less ``margin``)."""
    g = torch.Generator().manual_seed(seed)
    lo, hi = kin.arm_lower + margin, kin.arm_upper - margin
    arm = lo + (hi - lo) * torch.rand((n, kin.num_arm), generator=g)
    base = torch.cat([4.0 * torch.rand((n, 2), generator=g) - 2.0,
                      2.0 * math.pi * torch.rand((n, 1), generator=g) - math.pi], -1)
    return base, arm


def _success(result) -> torch.Tensor:
    _, _, pos_err, ang_err = result
    return (pos_err < POS_TOL) & (ang_err < ANG_TOL)


def test_chain_and_limits_come_from_the_model(setup):
    _, world, kin = setup
    assert kin.num_arm == 6
    np.testing.assert_allclose(kin.arm_lower.numpy(), world.layout.arm_lower)
    np.testing.assert_allclose(kin.arm_upper.numpy(), world.layout.arm_upper)
    assert kin.forward(torch.zeros(1, 3), torch.zeros(1, 6)).dtype == torch.float32


def test_forward_matches_newton_eval_fk(setup):
    cfg, world, kin = setup
    model, lay = world.model, world.layout
    n = 64
    base, arm = _random_configs(kin, n, seed=0)
    pose = kin.forward(base, arm)
    assert pose.shape == (n, 7)
    offset = torch.tensor(list(cfg.robot.grasp_offset), dtype=torch.float32)
    state = model.state()
    q = model.joint_q.numpy().copy()
    pos_err, ang_err = [], []
    for i in range(0, n, 2):  # one config per world, two worlds per eval_fk
        for w in range(2):
            q[lay.base_q_idx[w]] = base[i + w].numpy()
            q[lay.arm_q_idx[w]] = arm[i + w].numpy()
        newton.eval_fk(model, wp.array(q, dtype=wp.float32, device="cpu"), model.joint_qd, state)
        body_q = torch.as_tensor(state.body_q.numpy())
        for w in range(2):
            b = body_q[int(lay.grasp_body_idx[w])]
            p = b[:3] + quat_rotate(b[3:], offset)
            pos_err.append(float(torch.linalg.norm(p - pose[i + w, :3])))
            ang_err.append(float(quat_angle(b[3:], pose[i + w, 3:])))  # q and -q alike
    print(f"forward vs eval_fk: max position error {max(pos_err):.2e} m, max angle error {max(ang_err):.2e} rad")
    assert max(pos_err) < 1e-4
    assert max(ang_err) < 1e-4
    np.testing.assert_allclose(torch.linalg.norm(pose[:, 3:], dim=-1).numpy(), 1.0, atol=1e-6)


def test_chain_points_are_the_arm_joints_anchors_of_newton_eval_fk(setup):
    """chain_points: each arm joint's anchor (its child body's pose times the joint's child frame,
    from Newton's eval_fk), in chain order, then the grasp point of forward()."""
    cfg, world, kin = setup
    model, lay = world.model, world.layout
    base, arm = _random_configs(kin, 2, seed=3)
    points = kin.chain_points(base, arm)
    assert points.shape == (2, kin.num_arm + 1, 3)
    torch.testing.assert_close(points[:, -1], kin.forward(base, arm)[:, :3], atol=1e-6, rtol=0)
    q = model.joint_q.numpy().copy()
    for w in range(2):
        q[lay.base_q_idx[w]] = base[w].numpy()
        q[lay.arm_q_idx[w]] = arm[w].numpy()
    state = model.state()
    newton.eval_fk(model, wp.array(q, dtype=wp.float32, device="cpu"), model.joint_qd, state)
    body_q = torch.as_tensor(state.body_q.numpy(), dtype=torch.float64)
    x_c = torch.as_tensor(model.joint_X_c.numpy(), dtype=torch.float64)
    child = model.joint_child.numpy()
    q_start = model.joint_q_start.numpy()
    for w in range(2):
        joints = [int(np.flatnonzero(q_start[:-1] == c)[0]) for c in lay.arm_q_idx[w]]
        anchors = torch.stack([body_q[child[j], :3] + quat_rotate(body_q[child[j], 3:], x_c[j, :3]) for j in joints])
        torch.testing.assert_close(points[w, :-1].double(), anchors, atol=1e-4, rtol=0)


def test_jacobian_matches_float64_finite_differences(setup):
    cfg, world, kin = setup
    kin64 = ArmKinematics.from_model(world.model, world.layout, cfg.robot, "cpu", dtype=torch.float64)
    n = 32
    base, arm = _random_configs(kin, n, seed=1)
    jac = kin.jacobian(base, arm)
    assert jac.shape == (n, 6, 9) and jac.dtype == torch.float32
    z = torch.cat([base, arm], -1).double()
    h = 1e-6
    fd = torch.zeros((n, 6, 9), dtype=torch.float64)
    for k in range(9):
        dz = torch.zeros(9, dtype=torch.float64)
        dz[k] = h
        plus, minus = kin64.forward(*(z + dz).split([3, 6], -1)), kin64.forward(*(z - dz).split([3, 6], -1))
        fd[:, :3, k] = (plus[:, :3] - minus[:, :3]) / (2 * h)
        # World-frame angular velocity: the rotation from minus to plus, expressed in the world.
        fd[:, 3:, k] = rotation_vector(quat_multiply(plus[:, 3:], quat_conjugate(minus[:, 3:]))) / (2 * h)
    scale = fd.abs().amax(dim=(1, 2), keepdim=True)
    rel = ((jac.double() - fd).abs() / scale).amax()
    rel64 = ((kin64.jacobian(base, arm) - fd).abs() / scale).amax()
    print(f"jacobian vs central differences: max relative error {rel:.2e} (float32), {rel64:.2e} (float64)")
    assert rel < 1e-3
    assert rel64 < 1e-6
    # The base's x and y columns are pure world-frame translations.
    torch.testing.assert_close(jac[:, :, 0], torch.tensor([1.0, 0, 0, 0, 0, 0]).expand(n, 6))
    torch.testing.assert_close(jac[:, :, 1], torch.tensor([0, 1.0, 0, 0, 0, 0]).expand(n, 6))


def _check_reported_errors(kin, target, result):
    """The returned errors are those of the returned configuration, the angle against the nearer of target and its flip."""
    base, arm, pos_err, ang_err = result
    reached = kin.forward(base, arm)
    flipped = quat_multiply(target[:, 3:], torch.tensor([1.0, 0.0, 0.0, 0.0]))
    angle = torch.minimum(quat_angle(reached[:, 3:], target[:, 3:]), quat_angle(reached[:, 3:], flipped))
    torch.testing.assert_close(pos_err, torch.linalg.norm(reached[:, :3] - target[:, :3], dim=-1), atol=1e-5, rtol=0)
    torch.testing.assert_close(ang_err, angle, atol=1e-4, rtol=0)
    assert bool(((arm >= kin.arm_lower) & (arm <= kin.arm_upper)).all())


def test_solve_arm_only_and_with_base(setup):
    cfg, _, kin = setup
    n = 256
    base, arm = _random_configs(kin, n, seed=2, margin=MARGIN)
    target = kin.forward(base, arm)
    start = torch.tensor(list(cfg.robot.arm_init), dtype=torch.float32).expand(n, 6)

    # Arm only, from arm_init. Targets in front of the first joint (|q1| < 90 deg: where grasps are)
    # with the defaults; over the whole range of q1 with restarts (DLS alone is local).
    front = arm[:, 0].abs() < 0.5 * math.pi
    plain = kin.solve(target, base, start)
    restarted = kin.solve(target, base, start, restarts=3)
    assert torch.equal(plain[0], base) and torch.equal(restarted[0], base)
    for result in (plain, restarted):
        _check_reported_errors(kin, target, result)
    rate_front = float(_success(plain)[front].float().mean())
    rate_all = float(_success(plain).float().mean())
    rate_restarts = float(_success(restarted).float().mean())

    # Base and arm, from a base 0.3 m and 0.3 rad off the target config's.
    offset = torch.tensor([0.3 * math.cos(1.0), 0.3 * math.sin(1.0), 0.3])
    moved = kin.solve(target, base + offset, start, move_base=True)
    _check_reported_errors(kin, target, moved)
    rate_base = float(_success(moved).float().mean())
    ok = _success(moved)
    print(f"IK success (< {POS_TOL * 1e3:.0f} mm, < 1 deg), {n} targets: arm-only {rate_front:.3f} of {int(front.sum())} "
          f"in front, {rate_all:.3f} of all, {rate_restarts:.3f} of all with 3 restarts; with base {rate_base:.3f}; "
          f"worst errors of its successes {float(moved[2][ok].max()):.1e} m, {float(moved[3][ok].max()):.1e} rad")
    assert rate_front >= 0.9
    assert rate_restarts >= 0.9
    assert rate_base >= 0.9


def test_solve_symmetric_gripper_half_turn(setup):
    cfg, _, kin = setup
    n = 128
    base, arm = _random_configs(kin, n, seed=3, margin=MARGIN)
    base[:, 2] = 0.0
    arm[:, 0] = arm[:, 0].clamp(-0.5 * math.pi, 0.5 * math.pi)
    target = kin.forward(base, arm)
    half_turn_x = torch.tensor([1.0, 0.0, 0.0, 0.0])
    flipped = torch.cat([target[:, :3], quat_multiply(target[:, 3:], half_turn_x)], -1)
    start = torch.tensor(list(cfg.robot.arm_init), dtype=torch.float32).expand(n, 6)

    # Restarts, so that the success rates compare the symmetry rather than DLS's local minima.
    original = kin.solve(target, base, start, restarts=3)
    turned = kin.solve(flipped, base, start, restarts=3)
    _check_reported_errors(kin, flipped, turned)
    rate, rate_turned = float(_success(original).float().mean()), float(_success(turned).float().mean())
    # Without the symmetry, the turned target is a different (often unreachable) orientation.
    strict = kin.solve(flipped, base, start, symmetric=False, restarts=3)
    rate_strict = float(_success(strict).float().mean())
    print(f"symmetric IK: original {rate:.3f}, turned 180 deg about x {rate_turned:.3f}; symmetric=False on the turned "
          f"targets {rate_strict:.3f}")
    assert rate >= 0.9 and rate_turned >= 0.9
    assert abs(rate - rate_turned) <= 0.02
    # With the symmetry both are the same problem: the same configurations come out.
    same = (original[1] - turned[1]).abs().amax(-1) < 1e-3
    assert float(same.float().mean()) >= 0.95
    # symmetric=False measures the angle against the turned target itself.
    reached = kin.forward(strict[0], strict[1])
    torch.testing.assert_close(strict[3], quat_angle(reached[:, 3:], flipped[:, 3:]), atol=1e-4, rtol=0)


@pytest.mark.parametrize("dtype,tolerance", [(torch.float64, 1e-10), (torch.float32, 5e-5)])
def test_spd_solve_matches_float64_linalg(dtype, tolerance):
    """The capturable solve of the IK's CUDA path against torch.linalg.solve in float64, on random
    damped normal matrices J J^T + lambda^2 I (J 6 x 9, some nearly rank-deficient) like the DLS step's."""
    g = torch.Generator().manual_seed(3)
    jac = torch.randn((300, 6, 9), generator=g, dtype=torch.float64)
    jac[:100, 5] = jac[:100, 4] + 1e-6 * torch.randn((100, 9), generator=g, dtype=torch.float64)  # two rows alike
    normal = jac @ jac.transpose(1, 2) + 0.05**2 * torch.eye(6, dtype=torch.float64)
    rhs = torch.randn((300, 6), generator=g, dtype=torch.float64)
    want = torch.linalg.solve(normal, rhs)
    got = spd_solve(normal.to(dtype), rhs.to(dtype)).double()
    library = torch.linalg.solve(normal.to(dtype), rhs.to(dtype)).double()
    relative = lambda x: (x - want).norm(dim=-1) / want.norm(dim=-1)  # noqa: E731
    # Well-conditioned systems within the tolerance; the nearly singular ones (condition about 2e4,
    # bounded by the damping) no worse than the library's own solve in the same precision.
    assert float(relative(got)[100:].max()) < tolerance
    assert float(relative(got)[:100].max()) <= 2.0 * float(relative(library)[:100].max()) + tolerance
    step = (jac.transpose(1, 2) @ spd_solve(normal, rhs)[:, :, None])[:, :, 0]
    torch.testing.assert_close(step, ArmKinematics._dls_step(jac, rhs, 0.05**2 * torch.eye(6, dtype=torch.float64)))
