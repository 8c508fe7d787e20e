"""Adding a reward term, a state-observation term or a termination is one registered function and
one YAML line: all three registered here from the test itself, then used by a built env. The default state layout is
the one the committed checkpoints were trained on."""

from __future__ import annotations

import json

import pytest
import torch

from conftest import REPO, compose

pytestmark = pytest.mark.slow


def test_a_reward_term_a_state_term_and_a_termination_from_outside_the_package(monkeypatch):
    from gamma_newton.envs.gamma_env import GammaEnv
    from gamma_newton.mdp import observations, rewards, terminations

    monkeypatch.setitem(rewards.REWARD_TERMS, "called", lambda ctx: ctx.grasp_called.float())
    monkeypatch.setitem(observations.STATE_TERMS, "goal_distance",
                        lambda ctx: torch.linalg.norm(ctx.goal_position - ctx.gripper_position, dim=-1)[:, None])
    # a failure ending in world 1 only (say, the robot left the room)
    monkeypatch.setitem(terminations.TERMINATION_TERMS, "world_one_fails", terminations.TerminationTerm(
        lambda ctx: torch.arange(ctx.actions.shape[0]) == 1, terminations.Ending.FAILURE))
    default = compose(["device=cpu"], config_name="train").task.state
    cfg = compose(["device=cpu", "env.num_envs=2", "scene=non_cluttered", "env.settle_steps=0",
                   "+reward.terms.called.weight=3.0", f"task.state=[{','.join(default)},goal_distance]",
                   "task.terminations=[grasp_call,time_out,world_one_fails]"],
                  config_name="train")
    env = GammaEnv(cfg)
    assert env.state_layout[-1] == "goal_distance[1]"
    state = env.get_observations()["state"]
    assert state.shape[1] == sum(env.observations.widths) == 33 + 1  # arm 6, gripper 1, base 3, goal 3, gripper 3 + 6, actions 10, progress 1
    actions = torch.zeros((2, env.num_actions))
    actions[0, -1] = 1.0  # world 0 calls the grasp
    obs, _, dones, extras = env.step(actions)
    assert float(extras["log"]["Reward/called"]) == pytest.approx(3.0 / 2)
    # world 0 ends at its call, world 1 by the failure: terminal (not a time-out), measured without a call
    assert dones.tolist() == [1.0, 1.0] and extras["time_outs"].tolist() == [False, False]
    assert extras["episode_end"]["success"][1] == 0 and extras["episode_end"]["grasp_sr"][1] == 0
    assert extras["episode_end"]["episode_steps"][1] == 1
    goal, grip = obs["state"][:, 10:13], obs["state"][:, 13:16]  # goal_in_frame, gripper_position_in_frame
    torch.testing.assert_close(obs["state"][:, -1], torch.linalg.norm(goal - grip, dim=-1))


def test_default_state_layout_is_the_committed_checkpoints_and_bad_names_fail():
    from gamma_newton.mdp.observations import STATE_TERMS, check_state_terms

    default = list(compose(["device=cpu"], config_name="train").task.state)
    for method in ("gamma", "reachmm", "nofusion"):
        meta = json.loads((REPO / "checkpoints" / "b1z1" / method / "policy_meta.json").read_text())
        assert [entry.split("[")[0] for entry in meta["state_layout"]] == default, method
    assert set(default) <= set(STATE_TERMS)
    with pytest.raises(ValueError, match="unknown state term 'arm_qq' in task.state; known: arm_q, "):
        check_state_terms(["arm_qq"])
    with pytest.raises(ValueError, match="lists 'arm_q' twice"):
        check_state_terms(["arm_q", "gripper_q", "arm_q"])


def test_terminations_fail_on_unknown_repeated_or_without_the_grasp_call():
    from gamma_newton.mdp.terminations import make_terminations

    assert make_terminations(compose(["device=cpu"], config_name="train").task.terminations).names == ["grasp_call", "time_out"]
    with pytest.raises(ValueError, match="unknown termination term 'timeout' in task.terminations; known: grasp_call, time_out"):
        make_terminations(["grasp_call", "timeout"])
    with pytest.raises(ValueError, match="lists 'time_out' twice"):
        make_terminations(["grasp_call", "time_out", "time_out"])
    with pytest.raises(ValueError, match="needs the grasp call"):
        make_terminations(["time_out"])


def test_the_privileged_group_holds_the_grippers_ground_truth_errors_in_every_world():
    """task.privileged=[gt_grasp_errors]: a (N, 4) group beside the actor's, in every world and step,
    equal to GraspSR's own errors where a world calls (1 m and pi where no grasp qualifies); unknown names
    fail with the known ones; without it there is no such group."""
    import math

    from gamma_newton.envs.gamma_env import GammaEnv

    base = ["device=cpu", "env.num_envs=3", "scene=non_cluttered", "env.settle_steps=0"]
    env = GammaEnv(compose([*base, "task.privileged=[gt_grasp_errors]"], config_name="train"))
    privileged = env.get_observations()["privileged"]
    assert privileged.shape == (3, 4) and set(env.get_observations().keys()) == {"grasp", "depth", "state", "privileged"}
    assert torch.isfinite(privileged).all()
    actions = torch.zeros((3, env.num_actions))
    actions[:, -1] = 1.0  # every world calls: GraspSR's errors are computed in all three
    before = env.get_observations()["privileged"].clone()
    env.call_tests.begin(torch.ones(3, dtype=torch.bool))
    env.call_tests.on_ground_truth(env.gripper.pose_wp)
    at_call = torch.stack([env.call_tests.errors[k] for k in ("min_distance", "angle_within", "min_angle",
                                                               "distance_within")], -1)
    caps = torch.tensor([1.0, math.pi, math.pi, 1.0]).expand_as(at_call)
    torch.testing.assert_close(before, torch.where(torch.isinf(at_call), caps, at_call))
    assert torch.all(at_call[:, 0] < 1.0), "the gripper starts within a metre of its target's grasps"
    obs, _, _, _ = env.step(actions)
    assert obs["privileged"].shape == (3, 4) and torch.isfinite(obs["privileged"]).all()
    with pytest.raises(ValueError, match="unknown privileged term 'gt' in task.privileged; known: gt_grasp_errors"):
        GammaEnv(compose([*base, "task.privileged=[gt]"], config_name="train"))
    assert "privileged" not in GammaEnv(compose(base, config_name="train")).get_observations().keys()
