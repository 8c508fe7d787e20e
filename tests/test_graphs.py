"""GraphedCall (gamma_newton.utils.graphs): eager on the CPU; on CUDA (``GAMMA_TEST_DEVICE=cuda:0``)
the captured oracle arm IK and the planner's padded IK equal the eager ones on new inputs, and a
function that synchronises with the host falls back to eager with the reason recorded. The IK's rows
are independent, which the planner's padding needs (every device)."""

from __future__ import annotations

import math

import pytest
import torch

from conftest import TEST_DEVICE, compose
from gamma_newton.utils.graphs import GraphedCall

cuda_only = pytest.mark.skipif(not TEST_DEVICE.startswith("cuda"), reason="needs GAMMA_TEST_DEVICE=cuda:N")


def _affine(x: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    return 2.0 * x + y, (x * y).sum(-1)


def _host_sync(x: torch.Tensor) -> torch.Tensor:
    # Boolean indexing has a data-dependent shape: it waits for the device, which capture forbids.
    return x[x > 0].sum() * torch.ones_like(x)


def test_cpu_calls_stay_eager():
    call = GraphedCall(_affine, "affine")
    g = torch.Generator().manual_seed(0)
    x, y = torch.rand((5, 3), generator=g), torch.rand((5, 3), generator=g)
    a, b = call(x, y)
    torch.testing.assert_close(a, 2.0 * x + y)
    torch.testing.assert_close(b, (x * y).sum(-1))
    assert not call.captured and call.failure is None


@pytest.fixture(scope="module")
def kin():
    from gamma_newton.sim.kinematics import ArmKinematics
    from gamma_newton.sim.world import build_world

    cfg = compose([f"device={TEST_DEVICE}"])
    world = build_world(cfg, 1, TEST_DEVICE)
    return ArmKinematics.from_model(world.model, world.layout, cfg.robot, TEST_DEVICE)


def _ik_inputs(kin, n: int, seed: int):
    g = torch.Generator(device=TEST_DEVICE).manual_seed(seed)
    lo, hi = kin.arm_lower + 0.1, kin.arm_upper - 0.1
    arm = lo + (hi - lo) * torch.rand((n, kin.num_arm), generator=g, device=TEST_DEVICE)
    base = torch.cat([torch.rand((n, 2), generator=g, device=TEST_DEVICE) - 0.5,
                      math.pi * (2.0 * torch.rand((n, 1), generator=g, device=TEST_DEVICE) - 1.0)], -1)
    target = kin.forward(base, arm)
    seed_arm = (lo + hi).expand(n, -1) / 2
    return target, base, seed_arm


@cuda_only
@pytest.mark.slow
def test_captured_arm_ik_equals_eager(kin):
    def solve(target, base, seed_arm):
        return kin.solve(target, base, seed_arm, move_base=False, iterations=10)[1]

    call = GraphedCall(solve, "arm IK")
    first = _ik_inputs(kin, 256, seed=1)
    torch.testing.assert_close(call(*first), solve(*first))  # the capture call answers eagerly
    assert call.captured, call.failure
    for seed in (2, 3):  # replays on new inputs, copied into the graph's buffers
        inputs = _ik_inputs(kin, 256, seed=seed)
        torch.testing.assert_close(call(*inputs), solve(*inputs), atol=1e-4, rtol=0)
    # A new batch size is a new capture.
    inputs = _ik_inputs(kin, 64, seed=4)
    torch.testing.assert_close(call(*inputs), solve(*inputs), atol=1e-4, rtol=0)
    assert call.captured


@pytest.mark.parametrize("move_base", [False, True])
def test_ik_rows_are_independent_so_the_planner_may_pad_them(kin, move_base):
    """The oracle's planner pads its IK batch to a power of two on CUDA (OracleArmPolicy._plan_solve):
    that is sound only if a row's solution does not depend on the other rows of the batch."""
    target, base, seed_arm = _ik_inputs(kin, 5, seed=7)
    alone = kin.solve(target, base, seed_arm, move_base=move_base, iterations=20)
    padded = [torch.cat([x, x[:1].expand(3, -1)]) for x in (target, base, seed_arm)]
    together = kin.solve(*padded, move_base=move_base, iterations=20)
    for a, b in zip(alone, together):
        torch.testing.assert_close(b[:5], a, atol=0.0, rtol=0.0)


@cuda_only
@pytest.mark.slow
def test_planner_ik_replays_padded_graphs_equal_to_eager(kin):
    from types import SimpleNamespace

    from gamma_newton.eval.oracle_policy import OracleArmPolicy

    planner = SimpleNamespace(cfg=SimpleNamespace(cuda_graph=True, ik_kernel=False), kin=kin, _plan_solvers={})
    settings = dict(move_base=True, iterations=60, base_weight=1.0)

    def eager_on_padded(target, base, arm):  # the graph's own batch: the same kernels, sliced back
        rows = target.shape[0]
        padded = [torch.cat([x, x[:1].expand(256 - rows, -1)]) for x in (target, base, arm)]
        return tuple(o[:rows] for o in kin.solve(*padded, **settings))

    for rows, seed in ((192, 1), (200, 2), (256, 3), (192, 4)):  # one graph of 256 rows serves all four
        target, base, _ = _ik_inputs(kin, rows, seed=seed)
        seed_arm = kin.arm_lower.expand(rows, -1)  # stride 0, as the planner's start
        got = OracleArmPolicy._plan_solve(planner, target, base, seed_arm, **settings)
        want = eager_on_padded(target, base, seed_arm)
        assert [g.shape for g in got] == [w.shape for w in want] and got[0].shape == (rows, 3)
        for g, w in zip(got, want):
            torch.testing.assert_close(g, w, atol=1e-4, rtol=0)
    assert list(planner._plan_solvers) == [(True, 60, 1.0, 256)]
    assert planner._plan_solvers[(True, 60, 1.0, 256)].captured
    # Past the cap: eager and unpadded, no new graph.
    inputs = _ik_inputs(kin, 300, seed=5)
    got = OracleArmPolicy._plan_solve(planner, *inputs, **settings, graph_max_rows=256)
    for g, w in zip(got, kin.solve(*inputs, **settings)):
        torch.testing.assert_close(g, w, atol=1e-6, rtol=0.0)
    assert len(planner._plan_solvers) == 1


@cuda_only
def test_host_sync_falls_back_to_eager():
    call = GraphedCall(_host_sync, "host sync")
    x = torch.randn(64, device=TEST_DEVICE)
    torch.testing.assert_close(call(x), _host_sync(x))
    assert not call.captured and "synchronises" in call.failure  # found eagerly, before any capture
    y = torch.randn(64, device=TEST_DEVICE)
    torch.testing.assert_close(call(y), _host_sync(y))  # and stays eager


def _device_sync(x: torch.Tensor) -> torch.Tensor:
    # An explicit device-wide synchronise: illegal inside a capture.
    y = 2.0 * x
    torch.cuda.synchronize()
    return y + 1.0


@cuda_only
def test_broken_capture_leaves_random_draws_working():
    call = GraphedCall(_device_sync, "device sync")
    x = torch.randn(64, device=TEST_DEVICE)
    torch.testing.assert_close(call(x), 2.0 * x + 1.0)
    assert not call.captured and call.failure
    # A capture that broke off must not leave the default generator marked as capturing.
    torch.testing.assert_close(call(x), 2.0 * x + 1.0)
    assert torch.rand(8, device=TEST_DEVICE).isfinite().all()


@cuda_only
def test_disabled_never_captures():
    call = GraphedCall(_affine, "affine", enabled=False)
    x = torch.rand((4, 2), device=TEST_DEVICE)
    call(x, x)
    call(x, x)
    assert not call.captured and call.failure is None
