"""PerceptionPipeline: the one RoI -> predictor -> fusion chain that the env and the evaluation tools run."""

from __future__ import annotations

import pytest
import torch

from conftest import compose
from gamma_newton.envs.mm_env import MobileManipEnv
from gamma_newton.perception.build import make_roi
from gamma_newton.perception.fusion import GraspFusion
from gamma_newton.perception.pipeline import PerceptionPipeline

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def env_and_cfg():
    # The oracle predictor returns camera-facing ground-truth grasps wherever the robot stands, so the
    # chain has grasps to carry at spawn; the antipodal one would need the target in view.
    # The camera's whole range: at spawn the targets lie beyond the default 0.7 m RoI range.
    cfg = compose(["device=cpu", "env.num_envs=2", "grasp=oracle", "grasp.facing_angle_deg=90", "seed=5",
                   "perception.roi_max_range=null"], config_name="train")
    env = MobileManipEnv(cfg)
    env.reset()
    return env, cfg


def _fusion(env, cfg) -> GraspFusion:
    fusion = GraspFusion.from_config(env.num_envs, env.device, cfg.fusion, seed=int(cfg.seed), reward_score=cfg.reward.fused_score)
    fusion.reset(env.p_goal_wp)
    return fusion


def test_perceive_runs_the_roi_the_predictor_and_the_fusion_insert(env_and_cfg):
    env, cfg = env_and_cfg
    fused = _fusion(env, cfg)
    perception = PerceptionPipeline.from_config(env, cfg.perception, cfg.grasp, fusion=fused)
    assert perception.camera == cfg.perception.camera

    grasps = perception.perceive(env)
    assert grasps is perception.grasps
    scores = grasps.views()["score"]
    assert bool((scores > 0).any(dim=1).all()), "every world should get oracle grasps"

    # The RoI is the camera's, around p_goal: the same points as an extractor run by hand.
    roi = make_roi(env, cfg.perception)
    roi.update(env.cameras.depth_view(perception.camera), env.cameras.transforms_view(perception.camera),
               env.p_goal_wp)
    assert int(roi.counts.sum()) > 0  # the target is in view in at least one world
    assert torch.equal(perception.roi.counts, roi.counts)
    assert torch.equal(perception.roi.points, roi.points)

    # The fusion received exactly this frame's predictions: inserting them into a fresh module by
    # hand gives the same fused set.
    by_hand = _fusion(env, cfg)
    by_hand.insert(grasps)
    assert bool((fused.num_valid > 0).all())
    assert torch.equal(fused.num_valid, by_hand.num_valid)
    assert torch.allclose(fused.score_sum, by_hand.score_sum)


def test_predict_leaves_the_fusion_alone_and_a_pipeline_without_fusion_only_predicts(env_and_cfg):
    env, cfg = env_and_cfg
    fused = _fusion(env, cfg)
    perception = PerceptionPipeline.from_config(env, cfg.perception, cfg.grasp, fusion=fused)
    perception.predict(env)
    assert bool((perception.grasps.views()["score"] > 0).any())
    assert int(fused.num_valid.sum()) == 0  # predict() never inserts

    alone = PerceptionPipeline.from_config(env, cfg.perception, cfg.grasp)
    assert alone.fusion is None
    assert bool((alone.perceive(env).views()["score"] > 0).any())


def test_a_camera_the_robot_lacks_is_named_in_the_error(env_and_cfg):
    env, cfg = env_and_cfg
    perception = cfg.perception.copy()
    perception.camera = "belly"
    with pytest.raises(ValueError, match=r"perception.camera='belly' needs that depth camera"):
        PerceptionPipeline.from_config(env, perception, cfg.grasp)


def test_render_size_at_the_cameras_own_size_reproduces_the_observation_roi(env_and_cfg):
    env, cfg = env_and_cfg
    cam = cfg.robot.cameras[cfg.perception.camera]
    perception = cfg.perception.copy()
    perception.render_size = [cam.width, cam.height]
    own = PerceptionPipeline.from_config(env, perception, cfg.grasp)
    shared = PerceptionPipeline.from_config(env, cfg.perception, cfg.grasp)
    assert own.cameras is not None and shared.cameras is None
    own.predict(env)
    shared.predict(env)
    assert int(shared.roi.counts.sum()) > 0
    assert torch.equal(own.roi.counts, shared.roi.counts)
    assert torch.equal(own.roi.points, shared.roi.points)


def test_render_size_gives_the_roi_a_finer_image_and_leaves_the_observation_alone(env_and_cfg):
    env, cfg = env_and_cfg
    cam = cfg.robot.cameras[cfg.perception.camera]
    perception = cfg.perception.copy()
    perception.render_size = [2 * cam.width, 2 * cam.height]
    perception.roi_max_points = 4 * cfg.perception.roi_max_points
    fine = PerceptionPipeline.from_config(env, perception, cfg.grasp)
    coarse = PerceptionPipeline.from_config(env, cfg.perception, cfg.grasp)
    observation = env.cameras.depth.clone()
    fine.predict(env)
    coarse.predict(env)
    assert torch.equal(env.cameras.depth, observation)  # the policy's image is not touched
    assert fine.cameras.depth.shape[-2:] == (2 * cam.height, 2 * cam.width)
    seen = coarse.roi.counts > 0
    assert bool(seen.any())
    # Twice the resolution per axis: about four times the RoI points of the same view.
    ratio = fine.roi.counts[seen].float() / coarse.roi.counts[seen].float()
    assert bool(((ratio > 2.5) & (ratio < 5.5)).all()), ratio


@pytest.mark.parametrize("size", [[128], [0, 64]])
def test_a_bad_render_size_is_named_in_the_error(env_and_cfg, size):
    env, cfg = env_and_cfg
    perception = cfg.perception.copy()
    perception.render_size = size
    with pytest.raises(ValueError, match=r"perception.render_size=.*\[width, height\]"):
        PerceptionPipeline.from_config(env, perception, cfg.grasp)
