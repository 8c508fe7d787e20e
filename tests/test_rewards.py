"""Reward terms against hand-computed values, and the registry's validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import warp as wp

from gamma_newton.mdp.rewards import (RewardContext, gripper_grasp_reward, graspability_reward, make_reward,
                                      o2g_parts, o2g_sigma)
from gamma_newton.perception.grasps import GraspBatch

from conftest import TEST_DEVICE as DEVICE  # noqa: E402
from helpers import make_fusion  # noqa: E402

INF = math.inf


def _ctx(**kw):
    n = 3
    base = dict(episode_step=torch.tensor([0, 50, 100]), max_episode_steps=100, score_sum=torch.tensor([3.5, 1.0, 0.0]),
                prev_score_sum=torch.tensor([2.0, 1.0, 0.0]), gripper_distance=torch.tensor([0.5, INF, 0.2]),
                prev_gripper_distance=torch.tensor([0.8, 0.4, INF]), grasp_called=torch.tensor([True, True, False]),
                ee_target_distance=torch.tensor([0.149, 0.151, 0.05]),
                prev_ee_target_distance=torch.tensor([0.2, 0.15, 0.05]), contact_force=torch.tensor([0.0, 12.0, 3.0]))
    base.update(kw)
    assert all(len(v) == n for v in base.values() if isinstance(v, torch.Tensor))
    return RewardContext(**base)


def test_sigma_schedule_hand_values():
    sigma = o2g_sigma(torch.tensor([0, 50, 100]), 100)
    np.testing.assert_allclose(sigma.numpy(), [1 / (1 + math.exp(0.5)), 0.5, 1 / (1 + math.exp(-0.5))], rtol=1e-6)
    assert sigma[0].item() == pytest.approx(0.3775406688, abs=1e-7)


def test_r_go_and_r_gg_hand_values():
    np.testing.assert_allclose(graspability_reward(torch.tensor([3.5, 1.0]), torch.tensor([2.0, 1.5])).numpy(), [1.5, -0.5])
    r_gg = gripper_grasp_reward(torch.tensor([0.5, INF, 0.2, 0.9]), torch.tensor([0.8, 0.4, INF, 0.3]))
    np.testing.assert_allclose(r_gg.numpy(), [0.3, 0.0, 0.0, -0.6], rtol=1e-6)


def test_weighted_terms_hand_values():
    reward = make_reward({"o2g": {"weight": 1.0}, "success": {"weight": 10.0, "params": {"radius": 0.15}},
                          "slack": {"weight": -0.01}, "force": {"weight": -1e-4}, "reach": {"weight": 2.0}})
    total, parts = reward(_ctx())
    s0, s1 = 1 / (1 + math.exp(0.5)), 0.5
    o2g = [(1 - s0) * 1.5 + s0 * 0.3, (1 - s1) * 0.0 + s1 * 0.0, 0.0]
    np.testing.assert_allclose(parts["o2g"].numpy(), o2g, rtol=1e-6)
    halves = o2g_parts(_ctx())  # the logged halves: (1 - sigma) r_go and sigma r_gg
    np.testing.assert_allclose(halves["r_go"].numpy(), [(1 - s0) * 1.5, 0.0, 0.0], rtol=1e-6)
    np.testing.assert_allclose(halves["r_gg"].numpy(), [s0 * 0.3, 0.0, 0.0], rtol=1e-6)
    np.testing.assert_allclose(parts["success"].numpy(), [10.0, 0.0, 0.0])  # 0.149 < 0.15 m; 0.151 is not; no call
    np.testing.assert_allclose(parts["slack"].numpy(), [-0.01] * 3)
    np.testing.assert_allclose(parts["force"].numpy(), [0.0, -12e-4, -3e-4], rtol=1e-6)
    np.testing.assert_allclose(parts["reach"].numpy(), [2 * 0.051, 2 * -0.001, 0.0], rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(total.numpy(), sum(p.numpy() for p in parts.values()), rtol=1e-6)


def test_failed_call_charges_the_skipped_slack():
    reward = make_reward({"failed_call": {"weight": -0.01, "params": {"radius": 0.15}}, "slack": {"weight": -0.01}})
    _, parts = reward(_ctx())
    # world 0 calls within 0.149 m (a success: no charge); world 1 calls at 0.151 m, step 50 of 100
    # (50 steps left); world 2 does not call
    np.testing.assert_allclose(parts["failed_call"].numpy(), [0.0, -0.5, 0.0], rtol=1e-6)
    late = reward(_ctx(episode_step=torch.tensor([0, 120, 100])))[1]["failed_call"]
    assert late[1].item() == 0.0  # past t_max nothing is left to charge
    # A missed call at step t plus the slack paid before it equals the slack of a full episode.
    t_max, t = 100, 37
    paid = t * 0.01 + 0.01 * (t_max - t)
    assert paid == pytest.approx(t_max * 0.01)


def test_discounted_failed_call_equals_the_discounted_slack_it_skips():
    """With discount g, a missed call at step t pays 0.01 * sum_{k < t_max - t} g^k: the discounted
    return of the slack the episode would still have paid, summed here step by step."""
    reward = make_reward({"failed_call": {"weight": -0.01, "params": {"radius": 0.15, "discount": 0.99}}})
    charge = reward(_ctx())[1]["failed_call"][1].item()  # world 1: missed call at step 50 of 100
    skipped = -0.01 * sum(0.99**k for k in range(100 - 50))
    assert charge == pytest.approx(skipped, rel=1e-5)
    assert -0.5 < charge < -0.39  # less than the 50 undiscounted steps (-0.5)
    with pytest.raises(ValueError, match=r"failed_call': discount must be in \(0, 1\]"):
        make_reward({"failed_call": {"weight": -0.01, "params": {"radius": 0.15, "discount": 1.5}}})


def test_gripper_distance_hand_value():
    """One valid fused grasp (tau_count 1) with score 0.5 at p; the gripper 0.1 m away, turned 90 deg
    about z: D_gg = exp(-0.5) (0.3 * 0.1 + 0.2 * pi / 2)."""
    fusion = make_fusion(1, DEVICE, cluster_min_count=1)
    fusion.reset(wp.array(np.zeros((1, 3), np.float32), dtype=wp.vec3, device=DEVICE))
    batch = GraspBatch.allocate(1, 1, DEVICE)
    batch.views()["position"][:] = torch.tensor([[[0.1, 0.2, 0.3]]])
    batch.views()["quat_xyzw"][:] = torch.tensor([[[0.0, 0.0, 0.0, 1.0]]])
    batch.views()["score"][:] = 0.5
    fusion.insert(batch)
    half = math.sqrt(0.5)
    grip = wp.array(np.array([[0.1, 0.2, 0.4, 0.0, 0.0, half, half]], np.float32), dtype=wp.transform, device=DEVICE)
    d = float(fusion.gripper_distance(grip)[0])
    assert d == pytest.approx(math.exp(-0.5) * (0.3 * 0.1 + 0.2 * math.pi / 2), rel=1e-5)


def test_bad_reward_config_names_the_problem():
    with pytest.raises(ValueError, match=r"unknown reward term 'sucess'.*known terms: failed_call, force, grasp_success, ground_truth_grasp, o2g, reach, slack, success"):
        make_reward({"sucess": {"weight": 10.0}})
    with pytest.raises(ValueError, match=r"'success' has no parameter 'radus'; its parameters: radius"):
        make_reward({"success": {"weight": 10.0, "params": {"radus": 0.1}}})
    with pytest.raises(ValueError, match=r"'slack' needs a weight"):
        make_reward({"slack": {"params": {}}})
    with pytest.raises(ValueError, match=r"'force': unknown key 'wieght'"):
        make_reward({"force": {"weight": 1.0, "wieght": 2.0}})
    with pytest.raises(ValueError, match="reward.terms is empty"):
        make_reward({})


def test_paper_o2g_config_pins_the_papers_terms():
    """reward=o2g_paper is the paper's form: o2g without scale or horizon, +10 within 15 cm, -1e-2 slack,
    -1e-4 force (failed_call aside, documented in the YAML), beta1 0.3, beta2 0.2."""
    import os

    from hydra import compose, initialize_config_dir

    from gamma_newton.config import register_configs

    register_configs()
    conf = os.path.join(os.path.dirname(__file__), "..", "conf")
    with initialize_config_dir(config_dir=os.path.abspath(conf), version_base=None):
        cfg = compose("train", overrides=["reward=o2g_paper"])
        default = compose("train")
    terms = cfg.reward.terms
    assert terms.o2g.weight == 1.0 and not terms.o2g.get("params")
    assert terms.success.weight == 10.0 and terms.success.params.radius == 0.15
    assert terms.slack.weight == -0.01 and terms.force.weight == -1e-4
    assert "grasp_success" not in terms
    assert cfg.fusion.dgg_beta_position == 0.3 and cfg.fusion.dgg_beta_angle == 0.2
    total, parts = make_reward(terms)(_ctx())
    s0 = 1 / (1 + math.exp(0.5))
    np.testing.assert_allclose(parts["o2g"].numpy(), [(1 - s0) * 1.5 + s0 * 0.3, 0.0, 0.0], rtol=1e-6)
    # The default (reward=o2g) is the paper's form paying for the grasp pose at GraspSR's tolerances.
    ours = default.reward.terms
    assert default.reward.name == "o2g" and ours.grasp_success.weight == 4.0 and ours.ground_truth_grasp.weight == 10.0
    assert ours.grasp_success.params.distance == 0.10 and ours.grasp_success.params.angle_deg == 10.0
    assert ours.success.weight == 2.0 and ours.o2g.params.gg_scale == 100.0 and ours.o2g.params.sigma_horizon == 100
    assert ours.slack == terms.slack and ours.force == terms.force and ours.failed_call == terms.failed_call


def test_reach_paper_is_reachmm_as_published_and_reach_adds_the_non_gamma_terms_of_o2g():
    """reward=reach_paper: reach progress, +10 within 15 cm, slack, failed_call, force. reward=reach is
    that with the terms of reward=o2g that do not read the fused grasps, at o2g's weights."""
    import os

    from hydra import compose, initialize_config_dir

    from gamma_newton.config import register_configs

    register_configs()
    conf = os.path.join(os.path.dirname(__file__), "..", "conf")
    with initialize_config_dir(config_dir=os.path.abspath(conf), version_base=None):
        paper = compose("train", overrides=["reward=reach_paper"]).reward
        ours = compose("train", overrides=["reward=reach"]).reward
        o2g = compose("train", overrides=["reward=o2g"]).reward
    assert paper.grasp_observation == ours.grasp_observation == "reach"
    assert sorted(paper.terms) == ["failed_call", "force", "reach", "slack", "success"]
    assert paper.terms.success.weight == 10.0 and paper.terms.reach.weight == 1.0
    assert sorted(ours.terms) == sorted([*paper.terms, "ground_truth_grasp"])
    for name in ("success", "ground_truth_grasp", "slack", "failed_call", "force"):
        assert ours.terms[name] == o2g.terms[name], name


def test_o2g_scale_and_sigma_horizon_hand_values():
    halves = o2g_parts(_ctx(), gg_scale=100.0, sigma_horizon=50)
    sigma = [1 / (1 + math.exp(0.5 - t / 50)) for t in (0, 50, 100)]
    np.testing.assert_allclose(halves["r_go"].numpy(), [(1 - sigma[0]) * 1.5, 0.0, 0.0], rtol=1e-6)
    np.testing.assert_allclose(halves["r_gg"].numpy(), [sigma[0] * 100 * 0.3, 0.0, 0.0], rtol=1e-5)
    reward = make_reward({"o2g": {"weight": 1.0, "params": {"gg_scale": 100.0, "sigma_horizon": 50}}})
    _, parts = reward(_ctx())
    np.testing.assert_allclose(parts["o2g"].numpy(), (halves["r_go"] + halves["r_gg"]).numpy(), rtol=1e-6)
    with pytest.raises(ValueError, match="sigma_horizon must be >= 1"):
        make_reward({"o2g": {"weight": 1.0, "params": {"sigma_horizon": 0}}})


def test_grasp_success_pays_only_calls_on_a_fused_grasp():
    """Called and matched: 1; called, not matched: 0; matched without a call: 0; no fusion: 0."""
    asked = []

    def fused_match(distance, angle):
        asked.append((distance, angle))
        return torch.tensor([True, False, True])

    reward = make_reward({"grasp_success": {"weight": 10.0, "params": {"distance": 0.08, "angle_deg": 15.0}}})
    _, parts = reward(_ctx(fused_match=fused_match))
    np.testing.assert_allclose(parts["grasp_success"].numpy(), [10.0, 0.0, 0.0])
    assert asked == [(0.08, pytest.approx(math.radians(15.0)))]
    _, parts = reward(_ctx())
    np.testing.assert_allclose(parts["grasp_success"].numpy(), [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="angle_deg in"):
        make_reward({"grasp_success": {"weight": 1.0, "params": {"angle_deg": 0.0}}})


def test_ground_truth_grasp_pays_only_calls_on_a_ground_truth_grasp():
    """Called on a ground-truth grasp: 1; called off one: 0; on one without a call: 0; an env
    without ground truth fails, naming the term."""
    reward = make_reward({"ground_truth_grasp": {"weight": 10.0}})
    _, parts = reward(_ctx(ground_truth_match=torch.tensor([True, False, True])))
    np.testing.assert_allclose(parts["ground_truth_grasp"].numpy(), [10.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="ground_truth_grasp.*ground-truth grasps"):
        reward(_ctx())
    with pytest.raises(ValueError, match="has no parameter 'distance'"):
        make_reward({"ground_truth_grasp": {"weight": 1.0, "params": {"distance": 0.1}}})


def test_success_radius_is_set_once_for_the_metric_and_every_reward():
    """task.success_radius is the one value: the success metric, the success and failed_call terms
    of reward=o2g, o2g_paper and reach all read it."""
    import os

    from hydra import compose, initialize_config_dir

    from gamma_newton.config import register_configs

    register_configs()
    conf = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "conf"))
    with initialize_config_dir(config_dir=conf, version_base=None):
        for reward in ("o2g", "o2g_paper", "reach", "reach_paper"):
            cfg = compose("train", overrides=[f"reward={reward}", "task.success_radius=0.2"])
            terms = cfg.reward.terms
            assert terms.success.params.radius == 0.2, reward
            if "failed_call" in terms:
                assert terms.failed_call.params.radius == 0.2, reward
    with pytest.raises(ValueError, match=r"'success': missing a required argument: 'radius'"):
        make_reward({"success": {"weight": 10.0}})
