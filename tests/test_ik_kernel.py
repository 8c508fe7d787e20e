"""The Warp IK kernel (gamma_newton.sim.ik_kernels, ``ArmKinematics.solve(kernel=True)``) against its
reference, the torch solve, on random targets and starts: every robot's chain, arm alone and whole
body, at a joint limit, with restarts, and for targets with no finite error. Runs on
``GAMMA_TEST_DEVICE`` (the CPU by default)."""

from __future__ import annotations

import math

import pytest
import torch

from conftest import TEST_DEVICE, compose


@pytest.fixture(scope="module", params=["b1z1", "fetch", "spot"])
def chains(request):
    """One robot's chain in float32 and in float64 (the reference both float32 solves are measured against)."""
    from gamma_newton.sim.kinematics import ArmKinematics
    from gamma_newton.sim.world import build_world

    cfg = compose([f"device={TEST_DEVICE}", f"robot={request.param}"])
    world = build_world(cfg, 1, TEST_DEVICE)
    return tuple(ArmKinematics.from_model(world.model, world.layout, cfg.robot, TEST_DEVICE, dtype=dtype)
                 for dtype in (torch.float32, torch.float64))


@pytest.fixture(scope="module")
def kin(chains):
    return chains[0]


def _problems(kin, n: int, seed: int, base_offset: float = 0.2):
    """Reachable targets (forward kinematics of random configurations), starts at mid-range arms and
    bases ``base_offset`` off (m and rad)."""
    g = torch.Generator(device=TEST_DEVICE).manual_seed(seed)
    rand = lambda *shape: torch.rand(shape, generator=g, device=TEST_DEVICE)  # noqa: E731
    lo, hi = kin.arm_lower + 0.1, kin.arm_upper - 0.1
    arm = lo + (hi - lo) * rand(n, kin.num_arm)
    base = torch.cat([rand(n, 2) - 0.5, math.pi * (2.0 * rand(n, 1) - 1.0)], -1)
    target = kin.forward(base, arm)
    start_base = base + base_offset * (2.0 * rand(n, 3) - 1.0)
    start_arm = ((lo + hi) / 2).expand(n, -1).clone()
    return target, start_base, start_arm


def _both(kin, *args, **kwargs):
    return kin.solve(*args, **kwargs), kin.solve(*args, kernel=True, **kwargs)


@pytest.mark.parametrize("move_base", [False, True])
@pytest.mark.parametrize("iterations", [0, 1, 4])
def test_the_first_iterations_are_as_close_to_float64_as_the_torch_solve(chains, move_base, iterations):
    """Against the float64 solve, the kernel's configurations err no more than 3x the float32 torch
    solve's (99th percentile over rows; a redundant arm amplifies rounding alike in both) and stay
    within 1 mrad / 1 mm everywhere; the errors it reports agree with the torch solve's.

    The 10 urad / 10 um floor: on CUDA the kernel's float32 sin / cos round differently from torch's,
    and after four iterations of Spot's redundant arm with the base moving the kernel's 99th
    percentile is about 7.3e-6 against torch's 1.8e-6 on an H100: float32 rounding, not a wrong step."""
    kin, kin64 = chains
    target, base, arm = _problems(kin, 256, seed=iterations)
    kw = dict(move_base=move_base, iterations=iterations, base_weight=0.5)
    reference, result = _both(kin, target, base, arm, **kw)
    exact = kin64.solve(target.double(), base.double(), arm.double(), **kw)
    gap = lambda r: (torch.cat(r[:2], -1).double() - torch.cat(exact[:2], -1)).abs().max(-1).values  # noqa: E731
    assert gap(result).quantile(0.99) <= 3.0 * gap(reference).quantile(0.99) + 1e-5
    assert gap(result).max() < 1e-3
    for a, b in zip(reference[2:], result[2:]):
        torch.testing.assert_close(b, a, atol=2e-4, rtol=0.0)
    if not move_base:  # the base stays where it started
        torch.testing.assert_close(result[0], base)


@pytest.mark.parametrize("move_base", [False, True])
def test_a_whole_solve_converges_where_the_torch_solve_does(kin, move_base):
    """60 iterations: rounding may move an iterate across a joint limit's active set, so rows may part
    by a little; the converged rows, the errors and nearly every solution agree."""
    target, base, arm = _problems(kin, 512, seed=7)
    reference, result = _both(kin, target, base, arm, move_base=move_base, iterations=60, base_weight=0.1)
    converged = lambda r: (r[2] < 5e-3) & (r[3] < math.radians(1.0))  # noqa: E731
    assert converged(reference).float().mean() > 0.5  # the comparison means something
    assert (converged(reference) != converged(result)).float().mean() <= 0.01
    z_gap = (torch.cat(reference[:2], -1) - torch.cat(result[:2], -1)).abs().max(-1).values
    assert (z_gap < 1e-3).float().mean() >= 0.98
    both = converged(reference) & converged(result)
    torch.testing.assert_close(result[2][both], reference[2][both], atol=1e-4, rtol=0.0)


def test_a_start_on_the_joint_limits_keeps_within_them(kin):
    target, base, _ = _problems(kin, 256, seed=3, base_offset=0.0)
    for limit in (kin.arm_lower, kin.arm_upper):
        start = limit.expand(256, -1).clone()
        reference, result = _both(kin, target, base, start, iterations=3)
        torch.testing.assert_close(result[1], reference[1], atol=1e-4, rtol=1e-4)
        assert (result[1] >= kin.arm_lower - 1e-6).all() and (result[1] <= kin.arm_upper + 1e-6).all()


def test_restarts_pick_the_same_starts(kin):
    target, base, arm = _problems(kin, 128, seed=5, base_offset=0.0)
    reference, result = _both(kin, target, base, arm, iterations=4, restarts=2, seed=11)
    for a, b in zip(reference, result):
        torch.testing.assert_close(b, a, atol=1e-4, rtol=1e-4)


def test_rows_without_finite_error_report_infinite_errors_and_their_start(kin):
    """A NaN target or a NaN start never reports success (as the torch solve); zero rows are no launch."""
    target, base, arm = _problems(kin, 12, seed=1)
    target[:4] = float("nan")
    arm[8:10, 0] = float("nan")
    base[10:, 2] = float("nan")
    reference, result = _both(kin, target, base, arm, iterations=5, move_base=True)
    for a, b in zip(reference, result):
        torch.testing.assert_close(b, a, atol=1e-4, rtol=1e-4, equal_nan=True)
    position_error, angle_error = result[2], result[3]
    assert torch.isinf(position_error[:4]).all() and torch.isinf(angle_error[:4]).all()
    assert torch.isinf(position_error[8:]).all()
    torch.testing.assert_close(result[1][:4], arm[:4])
    torch.testing.assert_close(result[0][:4], base[:4])
    assert torch.isfinite(position_error[4:8]).all()
    empty = kin.solve(target[:0], base[:0], arm[:0], kernel=True)
    assert [tuple(t.shape) for t in empty] == [(0, 3), (0, kin.num_arm), (0,), (0,)]


def test_a_half_turned_target_is_the_same_grasp_and_asymmetric_solves_agree(kin):
    target, base, arm = _problems(kin, 64, seed=2, base_offset=0.0)
    from gamma_newton.utils.quaternions import quat_multiply

    turned = torch.cat([target[:, :3], quat_multiply(target[:, 3:], torch.tensor([1.0, 0.0, 0.0, 0.0], device=TEST_DEVICE)
                                                     .expand(64, 4))], -1)
    plain = kin.solve(target, base, arm, iterations=30, kernel=True)
    half = kin.solve(turned, base, arm, iterations=30, kernel=True)
    torch.testing.assert_close(half[1], plain[1], atol=1e-3, rtol=0.0)
    reference, asymmetric = _both(kin, turned, base, arm, iterations=3, symmetric=False)
    for a, b in zip(reference, asymmetric):  # within float32 rounding, which a redundant arm amplifies
        torch.testing.assert_close(b, a, atol=5e-4, rtol=0.0)


def test_float64_and_oversized_chains_are_refused_with_the_fix(chains):
    kin, kin64 = chains
    target, base, arm = _problems(kin, 4, seed=0)
    with pytest.raises(ValueError, match="float32.*kernel=False"):
        kin64.solve(target.double(), base.double(), arm.double(), kernel=True)
    import copy

    oversized = copy.copy(kin)
    oversized.num_vars = 13
    with pytest.raises(ValueError, match="at most 12 variables.*kernel=False"):
        oversized.solve(target, base, arm, kernel=True)
