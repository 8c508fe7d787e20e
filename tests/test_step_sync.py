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


def test_a_captured_step_gives_the_observations_and_rewards_of_the_eager_step():
    """``sim.capture_step=true``: the whole step replayed as CUDA graphs (a perception step and a plain
    one) gives what eager steps give, over three perception periods with grasp calls and resets. An
    eager twin of the eager env measures the device's own run-to-run spread (contact atomics), which
    bounds the tolerance; the captured solver runs its fixed iteration counts where the eager one
    may stop at convergence, hence the 1e-3 floor."""
    from gamma_newton.envs.gamma_env import GammaEnv

    base = [f"device={TEST_DEVICE}", "env.num_envs=8", "scene=non_cluttered", "env.settle_steps=0",
            "sim.cuda_output=cubin", "task.grasp_action_threshold=0.5"]
    eager, twin = (GammaEnv(compose(base, config_name="train")) for _ in range(2))
    captured = GammaEnv(compose(base + ["sim.capture_step=true"], config_name="train"))
    generator = torch.Generator(device=eager.device).manual_seed(0)
    spread = {"state": 0.0, "grasp": 0.0, "depth": 0.0, "reward": 0.0}
    worst = dict(spread)
    near_end = torch.arange(eager.num_envs, device=eager.device) % 2 == 0
    for step in range(3 * eager.grasp_every):
        actions = torch.rand((eager.num_envs, eager.num_actions), generator=generator, device=eager.device) * 2 - 1
        # Every world calls three times: the reset path runs in both graphs (step 20 is a perception step).
        actions[:, -1] = 1.0 if step in (6, 17, 2 * eager.grasp_every) else -1.0
        if step == 2 * eager.grasp_every + 3:  # as rsl-rl does: the episode clocks assigned after the capture
            for env in (eager, twin, captured):
                env.episode_length_buf = torch.where(near_end, env.max_episode_length - 2, env.episode_length_buf)
        outs = [env.step(actions.clone()) for env in (eager, twin, captured)]
        (obs_e, r_e, d_e, x_e), (obs_t, r_t, d_t, x_t), (obs_c, r_c, d_c, x_c) = outs
        assert all(bool(torch.isfinite(obs_c[key]).all()) for key in ("state", "grasp", "depth"))
        assert bool(torch.isfinite(r_c).all())
        for key in ("state", "grasp", "depth"):
            spread[key] = max(spread[key], float((obs_t[key] - obs_e[key]).abs().max()))
            worst[key] = max(worst[key], float((obs_c[key] - obs_e[key]).abs().max()))
        spread["reward"] = max(spread["reward"], float((r_t - r_e).abs().max()))
        worst["reward"] = max(worst["reward"], float((r_c - r_e).abs().max()))
        if torch.equal(d_t, d_e):
            assert torch.equal(d_c, d_e), f"step {step}: the captured step ends other episodes"
            assert torch.equal(x_c["time_outs"], x_e["time_outs"]), f"step {step}: other time-outs"
            for key, value in x_e["episode_end"].items():
                if value.dtype == torch.bool:
                    assert torch.equal(x_c["episode_end"][key], value), f"step {step}: episode_end[{key!r}] differs"
        if step == 2 * eager.grasp_every + 4:
            assert bool(d_e[near_end].all()), "the assigned episode clocks end those worlds' episodes"
            assert torch.equal(d_c, d_e), "the captured step reads the episode clocks assigned to it"
        assert set(x_c["log"]) == set(outs[0][3]["log"])
    assert captured.uses_step_graph, "the capture fell back to eager steps (see its warning)"
    for key, value in worst.items():
        assert value <= max(10 * spread[key], 1e-3), f"{key}: captured differs by {value:.3g}, eager twins by {spread[key]:.3g}"
