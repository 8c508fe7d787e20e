"""train.py and tools/export_onnx.py end to end on the CPU, plus the task env's state switching."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from conftest import compose

REPO = Path(__file__).resolve().parent.parent

pytestmark = pytest.mark.slow


def _run(script: str, *overrides: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(REPO / script), *overrides], cwd=REPO, capture_output=True, text=True,
                          timeout=900)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("train")
    proc = _run("train.py", "robot=b1z1", "reward=o2g", "device=cpu", "env.num_envs=8", "train.max_iterations=2",
                "train.runner.num_steps_per_env=8", f"train.log_dir={out}")
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    return out, proc.stdout


def test_train_runs_logs_one_line_per_iteration_and_checkpoints(trained):
    out, stdout = trained
    lines = [line for line in stdout.splitlines() if line.startswith("it ")]
    assert len(lines) == 2 and "env-steps/s" in lines[0] and "GraspSR" in lines[0] and "| level " in lines[0]
    assert "| action std " in lines[0]
    assert (out / "model_1.pt").is_file()
    ckpt = torch.load(out / "model_1.pt", weights_only=True)
    assert ckpt["iter"] == 1 and "actor_state_dict" in ckpt
    meta = json.loads((out / "policy_meta.json").read_text())
    assert meta["observation_groups"]["grasp"] == [128, 19] and meta["robot"] == "b1z1"
    assert list(out.glob("events.out.tfevents.*")), "no TensorBoard log"


def test_export_onnx_matches_torch(trained):
    out, _ = trained
    proc = _run("tools/export_onnx.py", f"checkpoint={out / 'model_1.pt'}", f"out={out / 'policy.onnx'}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    error = float(proc.stdout.split("largest |onnxruntime - torch| = ")[1].split()[0])
    assert error < 1e-4
    import onnx

    model = onnx.load(out / "policy.onnx")
    props = {p.key: p.value for p in model.metadata_props}
    assert json.loads(props["arm_joints"]) and props["robot"] == "b1z1" and "action_layout" in props
    # The file alone (its layout, limits and training config) builds the deployment runtime.
    from gamma_newton.deploy import Runtime

    lower, upper = json.loads(props["arm_joint_limits"])
    assert len(lower) == len(upper) == 6 and all(lo < hi for lo, hi in zip(lower, upper))
    runtime = Runtime.from_files(out / "policy.onnx")
    assert runtime.observations.layout == json.loads(props["state_layout"])


def test_run_configs_from_before_fused_score_and_cluster_kernel_read_as_then(trained, tmp_path):
    from omegaconf import OmegaConf

    from gamma_newton.rl.policy import load_run_config

    out, _ = trained
    assert load_run_config(out)[0].reward.fused_score == "mean"  # conf/reward/o2g.yaml
    old = OmegaConf.load(out / "train_config.yaml")
    del old.reward["fused_score"]
    del old.fusion["cluster_kernel"]
    OmegaConf.save(old, tmp_path / "train_config.yaml")
    (tmp_path / "policy_meta.json").write_text((out / "policy_meta.json").read_text())
    cfg = load_run_config(tmp_path)[0]
    assert cfg.reward.fused_score == "sum"
    assert cfg.fusion.cluster_kernel == "auto"  # a speed choice only: older runs take the default


def test_resume_continues_and_bad_checkpoints_fail_clearly(trained, tmp_path):
    out, _ = trained
    # 50 iterations asked, but a 1 s wall budget (the env build alone takes longer) stops after the first.
    # A narrower std_range than the checkpoint's std: the std is moved into it (else it would sit at
    # the bound with no gradient).
    proc = _run("train.py", "device=cpu", "env.num_envs=8", "train.max_iterations=50", "train.max_wall_s=1",
                "train.runner.num_steps_per_env=8",
                f"train.resume={out / 'model_1.pt'}", f"train.log_dir={tmp_path / 'resumed'}",
                "train.runner.actor.distribution_cfg.std_range=[0.01,0.5]")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "resumed from" in proc.stdout and "stopped at iteration 2: train.max_wall_s=1 s reached" in proc.stdout
    assert "action std: 10 of 10 moved into std_range [0.01, 0.5]" in proc.stdout
    assert "| action std 0.50" in proc.stdout
    # The curriculum levels travel in the checkpoint's infos and come back on resume.
    assert "curriculum: restored the levels of 8 worlds" in proc.stdout
    assert sorted(p.name for p in (tmp_path / "resumed").glob("model_*.pt")) == ["model_2.pt"]
    resumed = torch.load(tmp_path / "resumed" / "model_2.pt", weights_only=True)
    assert resumed["iter"] == 2
    level = resumed["infos"]["curriculum_level"]
    assert level.shape == (8,) and level.dtype == torch.int32 and 0 <= int(level.min()) <= int(level.max()) <= 4
    assert len([line for line in proc.stdout.splitlines() if line.startswith("it ")]) == 1
    proc = _run("train.py", "device=cpu", f"train.resume={tmp_path / 'nope.pt'}")
    assert proc.returncode != 0 and "does not exist" in proc.stderr
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes((out / "model_1.pt").read_bytes()[:1000])
    proc = _run("train.py", "device=cpu", f"train.resume={corrupt}")
    assert proc.returncode != 0 and "corrupt or not an rsl-rl checkpoint" in proc.stderr


def test_resume_into_a_critic_with_the_privileged_group_widens_it_and_the_actor_still_exports(trained, tmp_path):
    """A run trained without task.privileged resumes into a critic that also reads the privileged group
    (train.resume_widen_inputs: the critic's head gains 4 zero columns); the actor is unchanged and
    still exports to ONNX; the run's metadata names the group for evaluation and benches."""
    out, _ = trained
    run = tmp_path / "privileged"
    proc = _run("train.py", "device=cpu", "env.num_envs=8", "train.max_iterations=50", "train.max_wall_s=1",
                "train.runner.num_steps_per_env=8", "reward=o2g", f"train.resume={out / 'model_1.pt'}",
                f"train.log_dir={run}", "task.privileged=[gt_grasp_errors]",
                "train.runner.obs_groups.critic=[state,grasp,depth,privileged]", "train.resume_widen_inputs=true")
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    assert "critic mlp.0.weight:" in proc.stdout and "(new weights 0)" in proc.stdout
    assert "actor " not in proc.stdout.split("train.resume_widen_inputs:")[1].split("\n\n")[0]
    saved, resumed = (torch.load(p, weights_only=True) for p in (out / "model_1.pt", run / "model_2.pt"))
    assert resumed["critic_state_dict"]["mlp.0.weight"].shape[1] == saved["critic_state_dict"]["mlp.0.weight"].shape[1] + 4
    assert resumed["actor_state_dict"]["mlp.0.weight"].shape == saved["actor_state_dict"]["mlp.0.weight"].shape
    assert json.loads((run / "policy_meta.json").read_text())["observation_groups"]["privileged"] == [4]
    proc = _run("tools/export_onnx.py", f"checkpoint={run / 'model_2.pt'}", f"out={tmp_path / 'policy.onnx'}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert float(proc.stdout.split("largest |onnxruntime - torch| = ")[1].split()[0]) < 1e-4


def test_the_actor_may_not_read_the_privileged_group():
    proc = _run("train.py", "device=cpu", "env.num_envs=2", "train.max_iterations=1", "task.privileged=[gt_grasp_errors]",
                "train.runner.obs_groups.actor=[state,grasp,depth,privileged]")
    assert proc.returncode != 0
    assert "train.runner.obs_groups.actor lists 'privileged'" in proc.stderr + proc.stdout


@pytest.mark.parametrize("override, listed", [("robot=foo", "b1z1"), ("reward=foo", "o2g")])
def test_unknown_robot_or_reward_lists_the_options(override, listed):
    proc = _run("train.py", "device=cpu", override)
    assert proc.returncode != 0
    assert "foo" in proc.stderr and listed in proc.stderr


@pytest.mark.parametrize("override, options", [("reward.fused_score=max", "[sum, mean]"),
                                               ("reward.grasp_observation=both", "[fused, reach]"),
                                               ("task.grasp_frame=trunk", "[base, world, gripper]")])
def test_a_choice_setting_outside_its_options_fails_at_composition_naming_them(override, options):
    with pytest.raises(Exception) as info:
        compose(["device=cpu", override], config_name="train")
    value = override.split("=")[1]
    assert f"Invalid value '{value}', expected one of {options}" in f"{info.value} {info.value.__cause__}"


def test_a_plain_config_with_an_unknown_fused_score_fails_before_the_build_with_the_options():
    """A config without the schema (a run folder's train_config.yaml, loaded as it is) is checked by the env."""
    from omegaconf import OmegaConf

    from gamma_newton.envs.gamma_env import GammaEnv

    plain = OmegaConf.create(OmegaConf.to_yaml(compose(["device=cpu"], config_name="train")))
    plain.reward.fused_score = "max"
    with pytest.raises(ValueError, match=r"reward.fused_score='max'; available: sum, mean"):
        GammaEnv(plain)


def test_reach_state_is_used_exactly_where_no_fused_grasp_is_valid():
    """S_grasp is the fused sample in worlds with valid grasps and S_reach (p_goal, the fixed
    uniform orientations, score 0.1) elsewhere."""

    from gamma_newton.envs.gamma_env import GammaEnv
    from gamma_newton.perception.grasps import GraspBatch

    cfg = compose(["device=cpu", "env.num_envs=2", "scene=non_cluttered", "env.settle_steps=0"], config_name="train")
    env = GammaEnv(cfg)
    reach = env.get_observations()["grasp"]
    assert torch.all(reach[..., 9] == 0.1)
    # Position of S_reach: p_goal in the trunk frame, the same for all 128 entries.
    assert torch.allclose(reach[:, :1, :3].expand_as(reach[..., :3]), reach[..., :3])
    # A valid cluster near world 0's goal only: three grasps in three adjacent 3 cm cells.
    batch = GraspBatch.allocate(2, 3, env.device)
    goal = env.sim.p_goal.clone()
    batch.views()["position"][0] = goal[0] + torch.tensor([[0.015, 0.015, 0.015], [0.045, 0.015, 0.015], [0.075, 0.015, 0.015]])
    batch.views()["quat_xyzw"][0] = torch.tensor([0.0, 0.0, 0.0, 1.0])
    batch.views()["score"][0] = 0.8
    env.fusion.insert(batch)
    assert env.fusion.num_valid.tolist() == [3, 0]
    obs = env.observations(env.gripper.pose, env.prev_actions)["grasp"]
    assert torch.all(obs[0, :, 9] > 0.1) and torch.all(obs[1, :, 9] == 0.1)
    np.testing.assert_allclose(obs[1].numpy(), reach[1].numpy(), atol=1e-6)
    # World 0 sees its fused grasps: orientation identity in the world -> base-frame rotation of the trunk.
    assert not torch.allclose(obs[0], reach[0])


def test_curriculum_starts_near_moves_up_on_success_and_down_on_failure():
    """Worlds start at level 0's spawn; a call that succeeds raises the world's level, which its next
    episode spawns at; a failed call lowers it, never below 0; stored episode sets have one level."""
    from gamma_newton.envs.gamma_env import GammaEnv

    base = ["device=cpu", "env.num_envs=2", "scene=non_cluttered", "env.settle_steps=0", "task.curriculum.levels=3"]
    env = GammaEnv(compose(base, config_name="train"))
    sim = env.sim
    assert sim.curriculum_levels == 3 and sim.curriculum_level.tolist() == [0, 0]
    bank = sim._bank_robot.numpy()  # (N, E, L, 3)
    np.testing.assert_allclose(sim.base_pose().numpy(), bank[:, 0, 0], atol=1e-4)
    actions = torch.zeros((2, env.num_actions))
    actions[:, -1] = 1.0  # both call the grasp
    env.metrics.success_radius = 100.0  # every call succeeds
    env.step(actions)
    assert sim.curriculum_level.tolist() == [1, 1]
    np.testing.assert_allclose(sim.base_pose().numpy(), bank[:, 1, 1], atol=1e-4)  # episode 1 at level 1
    env.step(actions)
    env.step(actions)
    assert sim.curriculum_level.tolist() == [2, 2]  # clamped at the top level
    assert float(env.extras["log"]["Curriculum/mean_level"]) == 2.0
    log = env.extras["log"]  # o2g's two halves are logged apart, and add up to the term
    assert float(log["Reward/o2g.r_go"] + log["Reward/o2g.r_gg"]) == pytest.approx(float(log["Reward/o2g"]), abs=1e-6)
    env.metrics.success_radius = 0.0  # every call fails
    for expected in (1, 0, 0):
        env.step(actions)
        assert sim.curriculum_level.tolist() == [expected, expected]
    # A world that does not end its episode keeps its level.
    actions[1, -1] = -1.0
    env.metrics.success_radius = 100.0
    env.step(actions)
    assert sim.curriculum_level.tolist() == [1, 0]
    # Off: one level, the episodes' own spawns.
    off = GammaEnv(compose(base + ["task.curriculum.enabled=false"], config_name="train"))
    assert off.sim.curriculum_levels == 1 and "Curriculum/mean_level" not in off.extras.get("log", {})
    np.testing.assert_allclose(off.sim.base_pose().numpy(), [ep[0].robot_pose for ep in off.sim.world.episodes], atol=1e-4)
    with pytest.raises(ValueError, match="task.curriculum.levels must be >= 2"):
        GammaEnv(compose(base[:-1] + ["task.curriculum.levels=1"], config_name="train"))


def test_rank_settings_for_torchrun():
    from omegaconf import OmegaConf

    from gamma_newton.rl.distributed import apply_rank, rank_info

    assert rank_info({}) == rank_info({"WORLD_SIZE": "1", "RANK": "0", "LOCAL_RANK": "0"})
    assert not rank_info({}).distributed and rank_info({}).is_main
    info = rank_info({"WORLD_SIZE": "4", "RANK": "3", "LOCAL_RANK": "1"})  # second GPU of the second host
    assert info.distributed and not info.is_main
    cfg = OmegaConf.create({"device": "auto", "seed": 7})
    apply_rank(cfg, info, cuda_devices=2)
    assert cfg.device == "cuda:1" and cfg.seed == 10
    single = OmegaConf.create({"device": "cpu", "seed": 7})
    apply_rank(single, rank_info({}), cuda_devices=0)
    assert single.device == "cpu" and single.seed == 7  # WORLD_SIZE=1: unchanged
    with pytest.raises(ValueError, match="device=cpu; leave device=auto"):
        apply_rank(OmegaConf.create({"device": "cpu", "seed": 0}), info, cuda_devices=2)
    with pytest.raises(ValueError, match="has 1 CUDA device"):
        apply_rank(OmegaConf.create({"device": "auto", "seed": 0}), info, cuda_devices=1)
    with pytest.raises(ValueError, match="inconsistent torchrun ranks"):
        rank_info({"WORLD_SIZE": "2", "RANK": "2", "LOCAL_RANK": "0"})


def test_train_under_torchrun_with_one_process(tmp_path):
    """The torchrun launch path (rendezvous, rank variables) end to end; WORLD_SIZE=1 runs on the CPU.
    ReachMM's reward (``reward=reach``) here; GAMMA's trains in ``trained`` and for every robot in
    tests/test_robots.py (a multirun, each job in its own folder)."""
    proc = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=1",
                           str(REPO / "train.py"), "device=cpu", "reward=reach", "env.num_envs=4", "train.max_iterations=1",
                           "seed=3", f"train.log_dir={tmp_path}"], cwd=REPO, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    assert "built 4 worlds on cpu" in proc.stdout and "seed=3" in proc.stdout
    assert (tmp_path / "model_0.pt").is_file() and (tmp_path / "policy_meta.json").is_file()
    assert "name: reach" in (tmp_path / "train_config.yaml").read_text()


def test_grasp_sr_counts_at_a_grasp_call_and_never_at_a_time_out():
    """Two worlds end their episode with the gripper exactly on a ground-truth grasp of the target
    (the target is placed there after the physics step): world 0 calls the grasp, world 1 times out.
    GraspSR is 1 for the call and 0 for the time-out; the call's diagnosis reads zero errors and the
    time-out's reads +inf. The ground_truth_grasp reward term pays exactly GraspSR's hits."""
    import warp as wp

    from gamma_newton.envs.gamma_env import GammaEnv
    from gamma_newton.utils.quaternions import quat_conjugate, quat_multiply, quat_rotate

    cfg = compose(["device=cpu", "env.num_envs=2", "scene=non_cluttered", "env.settle_steps=0",
                   "task.curriculum.enabled=false"], config_name="train")
    assert cfg.reward.terms.ground_truth_grasp.weight == 10.0  # reward=o2g's
    env = GammaEnv(cfg)
    sim, gt = env.sim, env.ground_truth.torch_views()
    slots = sim.target_slot.long()
    bodies = wp.to_torch(sim._obj_body_idx)[torch.arange(2), slots].long()
    types = gt["slot_type"][torch.arange(2), slots].long()
    starts = gt["type_start"].long()
    gt_p, gt_q = gt["position"], gt["quat_xyzw"]
    step = sim.step

    def step_then_place_target(*args, **kw):
        step(*args, **kw)
        body_q = wp.to_torch(sim.state_0.body_q)
        env.gripper.update()
        for w in range(2):
            g = int(starts[types[w]])  # the target type's first ground-truth grasp, in the object frame
            grip_p, grip_q = env.gripper.pose[w, :3], env.gripper.pose[w, 3:]
            obj_q = quat_multiply(grip_q[None], quat_conjugate(gt_q[g][None]))[0]
            body_q[bodies[w], 3:] = obj_q
            body_q[bodies[w], :3] = grip_p - quat_rotate(obj_q[None], gt_p[g][None])[0]

    sim.step = step_then_place_target
    sim.episode_length_buf[:] = env.max_episode_length - 1  # this step ends both episodes
    actions = torch.zeros((2, env.num_actions))
    actions[0, -1], actions[1, -1] = 1.0, -1.0  # world 0 calls the grasp; world 1 does not
    _, _, dones, extras = env.step(actions)
    end = extras["episode_end"]
    assert dones.tolist() == [1.0, 1.0] and extras["time_outs"].tolist() == [False, True]
    assert end["grasp_sr"].tolist() == [1.0, 0.0]
    assert float(extras["log"]["Reward/ground_truth_grasp"]) == pytest.approx(10.0 / 2)  # the call's +10, mean of 2
    assert end["gt_min_distance"][0] < 1e-3 and end["gt_angle_within"][0] < 2e-3
    assert torch.isinf(end["gt_min_distance"][1]) and torch.isinf(end["fused_min_distance"][1])


def test_gamma_without_fusion_predicts_every_frame_and_gamma_every_tenth():
    """The paper's ablation uses each frame's own predictions (fusion=no_fusion: fusion.predict_every
    1); GAMMA predicts every task.grasp_every (10) steps."""
    from gamma_newton.envs.gamma_env import GammaEnv

    for fusion, expected in (("no_fusion", [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11]), ("gamma", [0, 10])):
        cfg = compose(["device=cpu", "env.num_envs=2", "scene=non_cluttered", "env.settle_steps=0", f"fusion={fusion}"],
                      config_name="train")
        env = GammaEnv(cfg)
        seen = []
        perceive = env.perception.perceive
        env.perception.perceive = lambda sim: (seen.append(env.common_step), perceive(sim))
        for _ in range(12):
            env.step(torch.zeros((2, env.num_actions)) - 1.0)
        assert seen == expected, fusion


def test_bench_train_times_the_real_iteration_and_every_phase(tmp_path):
    """tools/bench_train.py on the CPU: a timed iteration of OnPolicyRunner.learn and one with the
    phase timer; every env phase and the policy are timed, and the rates are consistent."""
    run = _run("tools/bench_train.py", "device=cpu", "env.num_envs=2", "bench_train.warmup=0", "bench_train.iterations=1",
               "train.runner.num_steps_per_env=11", f"bench_train.out={tmp_path}")
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-3000:]
    result = json.loads((tmp_path / "bench_train.json").read_text())
    from gamma_newton.rl.bench import ENV_PHASES, ENV_SUBPHASES

    phases = result["phase_ms_per_step"]
    assert set(ENV_PHASES) | set(ENV_SUBPHASES) | {"policy", "ppo_update"} == set(phases)
    assert all(v > 0 for v in phases.values())
    assert phases["rewards.ground_truth"] + phases["rewards.contacts"] < phases["rewards"]  # parts of it
    # The phase pass plays steps 11-21 after the timed iteration's 0-10: perception and fusion run at
    # step 20 only (grasp_every 10), physics every step
    assert result["phase_calls"]["perception"] == result["phase_calls"]["fusion"] == 1
    assert result["phase_calls"]["physics"] == 11
    assert result["steps_per_iteration"] == 22 and result["iterations"] == 1
    assert 0 < result["env_steps_per_s"] < result["env_steps_per_s_collection"]
    assert result["simulated_s_per_s"] == pytest.approx(result["env_steps_per_s"] * 0.02)
    assert result["commit"] and result["gpu_memory"] is None  # CPU: no card
    assert "collection + update" in run.stdout


def test_bench_train_refuses_a_capture_comparison_it_cannot_make():
    """bench_train.compare_capture needs a CUDA device: on the CPU it stops before building, naming the fix."""
    run = _run("tools/bench_train.py", "device=cpu", "env.num_envs=2", "bench_train.compare_capture=true")
    assert run.returncode != 0
    assert "needs device=cuda:N and sim.capture_step=false" in run.stdout + run.stderr


def test_resumed_curriculum_levels_keep_the_saved_distribution_at_another_world_count():
    """A checkpoint's levels carry over as they are for the same world count; for another count
    each world draws a saved level (the mix of levels stays); nothing valid gives None (level 0)."""
    from gamma_newton.mdp.curriculum import resume_curriculum_levels

    gen = torch.Generator().manual_seed(0)
    saved = torch.tensor([0, 4, 4, 4], dtype=torch.int32)
    same = resume_curriculum_levels(saved, 4, 5, gen)
    assert same.tolist() == [0, 4, 4, 4] and same.data_ptr() != saved.data_ptr()
    more = resume_curriculum_levels(saved, 4000, 5, gen)
    assert more.shape == (4000,) and more.dtype == torch.int32
    assert set(more.tolist()) == {0, 4} and abs(float((more == 4).float().mean()) - 0.75) < 0.03
    assert resume_curriculum_levels(None, 8, 5, gen) is None
    assert resume_curriculum_levels(torch.tensor([1, 5]), 8, 5, gen) is None  # level 5 of 0..4
    assert resume_curriculum_levels(torch.tensor([-1, 2]), 8, 5, gen) is None


def test_bench_update_times_each_variant_of_the_real_update(tmp_path):
    """tools/bench_update.py on the CPU: every variant's overrides reach the PPO update it times (its
    optimizer steps and mini-batch follow the runner config, its counted FLOPs its epochs), and a
    misspelt key fails by name."""
    common = ("tools/bench_update.py", "device=cpu", "env.num_envs=4", "train.runner.num_steps_per_env=3",
              "bench_update.warmup=0", "bench_update.iterations=1")
    run = _run(*common, "+bench_update.variants.mb1=['train.runner.algorithm.num_mini_batches=1',"
               "'train.runner.algorithm.num_learning_epochs=2','train.tf32=false']",
               "+bench_update.variants.broken=['train.runner.algorithm.num_mini_batches=0']",
               "bench_update.only=[tf32,broken,mb1]", "bench_update.profile=true", f"bench_update.out={tmp_path}")
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-3000:]
    result = json.loads((tmp_path / "bench_update.json").read_text())
    tf32, mb1 = result["variants"]["tf32"], result["variants"]["mb1"]
    assert (tf32["optimizer_steps"], tf32["mini_batch"], tf32["tf32"]) == (20, 3, True)
    assert (mb1["optimizer_steps"], mb1["mini_batch"], mb1["tf32"]) == (2, 12, False)
    assert all(v["update_s"] > 0 for v in (tf32, mb1)) and result["num_envs"] == 4
    assert list(result["variants"]) == ["tf32", "broken", "mb1"]
    # the counted operations: per transition and epoch, whatever the mini-batches (5 epochs against 2)
    assert tf32["update_flops"] > 0 and 2 * tf32["update_flops"] == 5 * mb1["update_flops"]
    assert tf32["achieved_tflops"] == pytest.approx(tf32["update_flops"] / tf32["update_s"] / 1e12)
    assert {"aten.convolution", "aten.convolution_backward", "aten.mm"} <= set(tf32["update_flops_by_operator"])
    assert sum(tf32["update_flops_by_operator"].values()) == tf32["update_flops"]
    # a variant that fails is reported and the ones after it still run
    assert "ZeroDivisionError" in result["variants"]["broken"]["error"] and "broken | failed" in run.stdout
    # the profiled update: its table and top operators, the update's own (Adam's step among them)
    for name, variant in (("tf32", tf32), ("mb1", mb1)):
        table = (tmp_path / f"profile_{name}.txt").read_text()
        assert "Self CPU" in table and "aten::" in table
        top = variant["profile_top"]
        assert len(top) > 5 and all(op["self_ms"] >= 0 and op["calls"] >= 1 for op in top)
        assert len({op["name"] for op in top}) == len(top)  # each operator once
    failed = _run(*common, "+bench_update.variants.broken=['train.runner.algorithm.num_mini_batches=0']",
                  "bench_update.only=[broken]", f"bench_update.out={tmp_path}")
    assert failed.returncode != 0 and "every variant failed" in failed.stderr
    bad = _run(*common, "+bench_update.variants.x=['train.tf33=false']", "bench_update.only=[x]",
               f"bench_update.out={tmp_path}")
    assert bad.returncode != 0 and "train.tf33 is not a config key" in bad.stderr


def test_channels_last_encoders_are_refused_under_torchrun(monkeypatch, tmp_path):
    """rsl-rl's all-reduce flattens gradients as NCHW: a channels-last encoder fails by name, before the build."""
    from gamma_newton.rl.train import train

    for name, value in (("WORLD_SIZE", "2"), ("RANK", "0"), ("LOCAL_RANK", "0")):
        monkeypatch.setenv(name, value)
    cfg = compose(["train.runner.critic.cnn_channels_last=true"], config_name="train")
    with pytest.raises(ValueError, match="critic.cnn_channels_last=true does not train on several GPUs"):
        train(cfg, tmp_path)


def test_set_backends_sets_torch_math_from_the_train_section():
    """train.tf32 and train.cudnn_benchmark reach torch's process-wide switches, both ways."""
    import torch
    from omegaconf import OmegaConf

    from gamma_newton.rl.train import set_backends

    before = (torch.backends.cuda.matmul.allow_tf32, torch.backends.cudnn.allow_tf32, torch.backends.cudnn.benchmark)
    try:
        for tf32, bench in ((True, False), (False, True)):
            set_backends(OmegaConf.create({"tf32": tf32, "cudnn_benchmark": bench}))
            assert torch.backends.cuda.matmul.allow_tf32 is tf32 and torch.backends.cudnn.allow_tf32 is tf32
            assert torch.backends.cudnn.benchmark is bench
    finally:
        torch.backends.cuda.matmul.allow_tf32, torch.backends.cudnn.allow_tf32, torch.backends.cudnn.benchmark = before
    assert OmegaConf.load(REPO / "conf" / "train" / "ppo.yaml").cudnn_benchmark is False
