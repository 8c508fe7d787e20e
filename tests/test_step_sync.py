"""A training step of the GAMMA env waits for nothing on the host: no torch operation that synchronises
with the device and no Warp synchronisation or copy to the host, over steps with perception, fusion,
grasp calls and resets. CUDA only (``GAMMA_TEST_DEVICE=cuda:0 pytest tests/test_step_sync.py``):
on a CPU nothing is asynchronous."""

from __future__ import annotations

import pytest
import torch

from conftest import TEST_DEVICE, compose

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not TEST_DEVICE.startswith("cuda"), reason="needs GAMMA_TEST_DEVICE=cuda:N")]


def test_a_training_step_issues_no_host_sync(monkeypatch):
    import warp as wp

    from gamma_newton.envs.gamma_env import GammaEnv

    cfg = compose([f"device={TEST_DEVICE}", "env.num_envs=8", "scene=non_cluttered", "env.settle_steps=0",
                   "sim.cuda_output=cubin"], config_name="train")
    env = GammaEnv(cfg)
    actions = torch.full((env.num_envs, env.num_actions), -1.0, device=env.device)
    for _ in range(env.grasp_every + 2):  # warm-up: graph captures, the first perception and fusion insert
        env.step(actions)
    torch.cuda.synchronize()

    def forbidden(name):
        def fail(*args, **kwargs):
            raise AssertionError(f"{name} on the step path")
        return fail

    for name in ("synchronize", "synchronize_device", "synchronize_stream"):
        monkeypatch.setattr(wp, name, forbidden(f"wp.{name}"))
    monkeypatch.setattr(wp.array, "numpy", forbidden("wp.array.numpy"))
    torch.cuda.set_sync_debug_mode("error")
    try:
        for step in range(2 * env.grasp_every):  # two perception steps; every world calls at step 5 and resets
            actions[:, -1] = 1.0 if step == 5 else -1.0
            _, reward, done, _ = env.step(actions)
            if step == 5:
                done_at_call = done.clone()
    finally:
        torch.cuda.set_sync_debug_mode(0)
    torch.cuda.synchronize()
    assert done_at_call.bool().all(), "the grasp call of every world ends its episode (the reset path ran)"
    assert torch.isfinite(reward).all()
