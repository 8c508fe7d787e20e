"""The GAMMA step keeps the state it carries from one step to the next in buffers of its own, written
in place: a captured CUDA graph of the step reads and writes the same memory at every replay, so a
step that rebinds an attribute to a new tensor would have its replays read the stale one. What the
step hands out (its observation, its extras, the reward's parts) is new at every step, and stays as
it was handed out while the next steps run."""

from __future__ import annotations

import pytest
import torch
import warp as wp

from conftest import compose

pytestmark = pytest.mark.slow

STEP_OUTPUTS = ("env._obs", "env.extras", "env.reward.sub_parts")
"""Attributes that hold what a step returns or logs (a new object per step)."""


def _buffers(obj, path: str, out: dict, seen: set) -> None:
    """Every tensor and Warp array reachable from ``obj`` through the package's objects, dicts and
    lists, by attribute path."""
    if id(obj) in seen:
        return
    seen.add(id(obj))
    if isinstance(obj, (torch.Tensor, wp.array)):
        out[path] = obj
    elif isinstance(obj, dict):
        for key, value in obj.items():
            _buffers(value, f"{path}[{key!r}]", out, seen)
    elif isinstance(obj, (list, tuple)):
        for i, value in enumerate(obj):
            _buffers(value, f"{path}[{i}]", out, seen)
    elif type(obj).__module__.startswith("gamma_newton") and hasattr(obj, "__dict__"):
        for key, value in vars(obj).items():
            _buffers(value, f"{path}.{key}", out, seen)


@pytest.mark.parametrize("lift", [False, True], ids=["training", "with the lift test"])
def test_the_step_writes_its_state_in_place_and_hands_out_new_outputs(lift):
    from gamma_newton.envs.gamma_env import GammaEnv

    cfg = compose(["device=cpu", "env.num_envs=2", "scene=non_cluttered", "env.settle_steps=0",
                   f"task.lift.enabled={str(lift).lower()}", "task.lift.close_steps=2", "task.lift.lift_steps=3",
                   "task.lift.hold_steps=2"], config_name="train")
    env = GammaEnv(cfg)
    actions = torch.full((env.num_envs, env.num_actions), -1.0)
    for _ in range(env.grasp_every + 2):
        env.step(actions)
    before: dict = {}
    _buffers(env, "env", before, set())  # holds them: a freed tensor's id cannot come back
    assert any(path.startswith("env.metrics.values") for path in before) and "env.prev_actions" in before
    handed_out = None
    for step in range(2 * env.grasp_every):  # two perception steps; both worlds call at step 5 and reset
        actions[:, -1] = 1.0 if step == 5 else -1.0
        obs, _, done, extras = env.step(actions)
        if step >= 5 and handed_out is None and done.bool().all():  # at the call, or after its lift test
            handed_out = (obs, {k: v.clone() for k, v in extras["episode_end"].items()}, extras)
    after: dict = {}
    _buffers(env, "env", after, set())
    rebound = sorted(path for path, buffer in before.items()
                     if path in after and after[path] is not buffer and not path.startswith(STEP_OUTPUTS))
    assert rebound == [], f"the step put new tensors in place of its state: {rebound}"
    assert handed_out is not None, "the episodes of the grasp call at step 5 did not end"
    obs, kept, extras = handed_out
    assert env.get_observations()["grasp"] is not obs["grasp"]  # each step's observation is its own
    for key, value in kept.items():  # the call's episode ends, read after more steps
        torch.testing.assert_close(extras["episode_end"][key], value, rtol=0, atol=0, equal_nan=True, msg=key)
