"""Evaluation: the episode runner's bookkeeping (fake env), the eval and render tools end to end on
CPU with the scripted oracle, and bad input."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import torch

from conftest import REPO, compose
from gamma_newton.eval.episodes import load_episode_set
from gamma_newton.eval.runner import EpisodeResults, results_by_target, run_episodes


# The run folder (train_config.yaml, policy_meta.json) of ReachMM's model_270, saved before
# robot.gripper_name, robot.planner and perception.roi_max_range existed.
OLD_REACHMM_RUN = REPO / "tests" / "data" / "reachmm_run_before_robot_keys"


class _FakeEnv:
    """Worlds whose episodes end after fixed lengths; metric values encode (world, episode)."""

    def __init__(self, lengths: list[list[int]]):
        self.lengths = lengths
        self.num_envs = len(lengths)
        self.device = "cpu"
        self.t = torch.zeros(self.num_envs, dtype=torch.long)
        self.k = torch.zeros(self.num_envs, dtype=torch.long)

    def get_observations(self):
        return None

    def step(self, actions):
        self.t += 1
        limit = torch.tensor([row[min(int(k), len(row) - 1)] for row, k in zip(self.lengths, self.k)])
        done = self.t >= limit
        code = torch.arange(self.num_envs) * 10 + self.k
        end = {"done": done, "blown_up": done & (code == 21), "grasp_sr": code.float(), "gaze_sr": (code % 2).float(),
               "lift_sr": torch.zeros(self.num_envs), "success": torch.ones(self.num_envs),
               "episode_steps": self.t.float()}
        self.t = torch.where(done, torch.zeros_like(self.t), self.t)
        self.k += done.long()
        return None, None, None, {"episode_end": end}


def test_runner_maps_worlds_and_rounds_to_episode_ids():
    episode_set = load_episode_set("b1z1", "non_cluttered")
    s = episode_set.num_scenes
    # Three worlds playing 2, 2 and 1 rounds (the first 5 episodes of a set of 3 scenes would do this).
    env = _FakeEnv([[3, 5, 7], [4, 2, 9], [6, 1, 1]])
    reset_calls = []

    class Policy:
        def __call__(self, obs, env):
            return torch.zeros((env.num_envs, 1))

        def reset(self, mask):
            reset_calls.append(mask.clone())

    results, timing = run_episodes(env, Policy(), episode_set, np.array([2, 2, 1]), sync_every=1, progress=False)
    # World w, round r is episode r * S + w; values come back in episode order.
    assert results["episode_id"].tolist() == [0, 1, 2, s, s + 1]
    assert results["grasp_sr"].tolist() == [0, 10, 20, 1, 11]
    assert results["episode_steps"].tolist() == [3, 4, 6, 5, 2]
    assert results["blown_up"].tolist() == [0, 0, 0, 0, 0]  # world 2's second episode (code 21) is past its rounds
    assert results["finished"].all()
    summary = results.summary()
    assert summary["episodes"] == 5 and summary["grasp_sr"] == pytest.approx(np.mean([0, 10, 20, 1, 11]))
    assert reset_calls[0].all() and timing["steps"] == 8  # the last episode (world 0, round 1) ends at step 3 + 5


def test_runner_maps_one_world_per_episode_back_to_the_sets_order():
    """With a world per episode (the GPU layout), world i plays episode i from its own rotated list:
    the ids come from the episodes the worlds hold, not from the world index."""
    episode_set = load_episode_set("b1z1", "non_cluttered")
    s = episode_set.num_scenes
    n = s + 3
    scenes, episodes, rounds = episode_set.subset(n, one_world_per_episode=True)
    assert rounds.tolist() == [1] * n
    env = _FakeEnv([[2 + w % 5, 1] for w in range(n)])
    results, timing = run_episodes(env, lambda obs, env: torch.zeros((env.num_envs, 1)), episode_set, rounds,
                                   world_episodes=episodes, sync_every=1, progress=False)
    assert results["episode_id"].tolist() == list(range(n))
    # grasp_sr encodes world * 10 + round played: every world counts only its first episode.
    assert results["grasp_sr"].tolist() == [10.0 * w for w in range(n)]
    assert timing["steps"] == 6 and timing["complete"]
    # Without the world lists the runner would read world s as scene s: the lists are what maps.
    assert episodes[s][0] is episode_set.episodes[0][1] and episodes[s + 2][0] is episode_set.episodes[2][1]


def test_runner_records_the_policys_episode_info_and_stops_on_its_wall_budget():
    episode_set = load_episode_set("b1z1", "non_cluttered")
    env = _FakeEnv([[3, 5], [4, 2]])

    class Policy:
        """Reports, per world, the step count of the episode in progress as its diagnostics."""

        def __init__(self):
            self.steps = torch.zeros(2)

        def __call__(self, obs, env):
            self.steps += 1
            return torch.zeros((env.num_envs, 1))

        def reset(self, mask):
            self.steps[mask] = 0

        def episode_info(self):
            return {"steps_seen": self.steps}

    results, timing = run_episodes(env, Policy(), episode_set, np.array([2, 2]), sync_every=1, progress=False)
    # Recorded as each episode ends, before the policy's reset for the next one.
    assert results["steps_seen"].tolist() == results["episode_steps"].tolist() == [3, 4, 5, 2]
    assert timing["complete"]
    # Episodes that never end: play stops on the wall budget and says it is incomplete.
    endless = _FakeEnv([[10**9], [10**9]])
    results, timing = run_episodes(endless, Policy(), episode_set, np.array([1, 1]), max_wall_s=0.0, sync_every=5,
                                   progress=False)
    assert not timing["complete"] and timing["steps"] == 5 and results.summary()["episodes"] == 0


def _run(tool: str, *args: str, timeout: int = 900) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(REPO / "tools" / tool), "device=cpu", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=REPO)


def test_eval_tool_rejects_bad_input(tmp_path):
    """What the tool checks itself, through the tool; what it asks the package, in process."""
    from gamma_newton.eval.policies import task_config

    typo = _run("eval.py", "policy=oracle", "+eval.num_episode=3")
    assert typo.returncode != 0 and "num_episode" in typo.stderr and "known keys of eval" in typo.stderr
    no_time = _run("eval.py", "policy=oracle", "eval.max_wall_s=-5")
    assert no_time.returncode != 0 and "eval.max_wall_s=-5" in no_time.stderr and "must be > 0" in no_time.stderr
    cfg = compose(["device=cpu"], config_name="eval")
    with pytest.raises(ValueError, match="exactly one of checkpoint=PATH"):
        task_config(cfg, str(tmp_path / "model_1.pt"), "oracle")
    with pytest.raises(ValueError, match="available: oracle"):
        task_config(cfg, None, "human")
    with pytest.raises(FileNotFoundError, match="train_config.yaml"):
        task_config(cfg, str(tmp_path / "model_1.pt"), None)
    with pytest.raises(ValueError, match="available: non_cluttered, cluttered"):
        load_episode_set("b1z1", "kitchen")
    with pytest.raises(ValueError, match="has 1000 episodes"):
        load_episode_set("b1z1", "non_cluttered").subset(5000, one_world_per_episode=False)


@pytest.mark.slow
def test_eval_tool_with_the_oracle_writes_json_and_row(tmp_path):
    out = tmp_path / "eval"
    run = _run("eval.py", "policy=oracle", "episodes=non_cluttered", "eval.num_episodes=2", f"eval.out={out}")
    assert run.returncode == 0, run.stderr[-3000:]
    record = json.loads((out / "eval_b1z1_non_cluttered_scripted_oracle_ik.json").read_text())
    for key in ("gaze_sr", "grasp_sr", "lift_sr", "success", "episodes", "seed", "commit"):
        assert key in record
    assert record["episodes"] == 2 and record["per_episode"]["episode_id"] == [0, 1]
    # The scripted oracle matches a ground-truth grasp in both episodes and lifts the target in one
    # (CPU, seed 0, measured): the task, the ground truth, the GraspSR check and the lift test agree.
    # GraspSR's bound leaves one episode of slack for contact-order differences between machines.
    assert record["grasp_sr"] >= 0.5 and record["lift_sr"] >= 0.5
    # The oracle's diagnostics are recorded per episode and account for every miss.
    timeouts = record["per_episode"]["oracle_timeouts"]
    assert len(timeouts) == 2 and all(0 <= t <= 15 and t == int(t) for t in timeouts)
    misses = record["oracle_misses"]
    assert misses["misses"] == round(2 * (1 - record["grasp_sr"])) == sum(misses["first_timed_out_phase"].values())
    shares = [record["per_episode"][f"oracle_plan_{name}"] for name in ("clear_of_top", "ik_converged", "pregrasp_reached",
                                                                        "off_receptacle", "footprint_off_obstacles", "entry_found",
                                                                        "arm_off_receptacle")]
    assert all(0.0 <= v <= 1.0 for share in shares for v in share)
    # A feasible plan has at least one candidate passing every check.
    feasible = np.asarray(record["per_episode"]["oracle_feasible"]) > 0.5
    assert (np.min(np.asarray(shares), axis=0)[feasible] > 0).all()
    assert set(record["per_episode"]["oracle_path_found"]) <= {0.0, 1.0}  # the drive's planner: a path or none
    row = (out / "eval_b1z1_non_cluttered_scripted_oracle_ik.md").read_text()
    assert "| b1z1 | non_cluttered | Scripted oracle (IK) |" in row and "GraspSR" in row
    assert record["first_episode"] == 0 and record["oracle_ik_kernel"] is True
    assert record["oracle_ik_cuda_graph"] == "off (ik_kernel)"  # the kernel needs no graphs
    # The grasp-call diagnosis accounts for every call: its ground-truth matches are GraspSR's hits,
    # and each miss has one cause.
    diagnosis = record["grasp_call_diagnosis"]
    assert diagnosis["calls"] + diagnosis["time_outs"] == 2
    gt = diagnosis["gt"]
    assert gt["matched"] == round(2 * record["grasp_sr"])
    assert gt["misses"]["total"] == diagnosis["calls"] - gt["matched"]
    assert gt["misses"]["total"] == sum(v for k, v in gt["misses"].items() if k != "total")
    if gt["matched"]:
        assert gt["angle_within_deg"][0] <= 10.0 and gt["min_distance_m"][0] <= 0.10
    # eval.yaml turns on the fused set's precision at the call: a share per call with valid grasps
    precision = record["per_episode"]["fused_precision"]
    fused = diagnosis["fused"]
    assert fused["precision"] is None or fused["precision"]["calls"] == sum(p == p for p in precision)
    assert all(0.0 <= p <= 1.0 for p in precision if p == p)
    # By target: the episodes split over their targets' object types, GraspSR weighted back is the total.
    by_target = record["by_target"]
    names = [load_episode_set("b1z1", "non_cluttered").target_name(i) for i in range(2)]
    assert {k: v["episodes"] for k, v in by_target.items()} == {n: names.count(n) for n in set(names)}
    assert sum(v["grasp_sr"] * v["episodes"] for v in by_target.values()) == pytest.approx(2 * record["grasp_sr"])


@pytest.mark.slow
def test_render_tool_writes_figure_and_gif(tmp_path):
    from PIL import Image

    run = _run("render.py", "policy=oracle", "render.episode=1", "render.max_steps=30", "render.frame_every=10",
               f"render.out={tmp_path}")
    assert run.returncode == 0, run.stderr[-3000:]
    assert (tmp_path / "fused_grasps_dgg.png").stat().st_size > 10_000
    with Image.open(tmp_path / "rollout.gif") as gif:
        assert gif.n_frames >= 2  # 3 recorded; the GIF writer may merge identical frames
    bad = _run("render.py", "policy=oracle", "render.episode=1000", f"render.out={tmp_path}")
    assert bad.returncode != 0 and "episodes 0..999" in bad.stderr


@pytest.mark.slow
def test_trace_tool_records_per_prediction_scores_and_dgg(tmp_path):
    out = tmp_path / "trace.json"
    run = _run("trace_fused_scores.py", "eval.first_episode=1", "eval.num_episodes=1", "trace.steps=250",
               "trace.every=125", f"trace.out={out}")
    assert run.returncode == 0, run.stderr[-3000:]
    trace = json.loads(out.read_text())
    assert trace["reward.fused_score"] == "mean" and trace["step"] == [125, 250] and trace["worlds"] == 1
    assert trace["first_episode"] == 1
    # The oracle's gripper camera sees episode 1's target by step 250 (measured): a valid fused grasp,
    # a finite D_gg, and a score per merged prediction on the antipodal predictor's scale (0.025-1),
    # below the summed score.
    last = {k: np.asarray(trace[k][-1]) for k in ("max_fused_score", "mean_score_per_prediction", "dgg")}
    seen = np.isfinite(last["dgg"])
    assert seen.any()
    assert np.all((last["mean_score_per_prediction"][seen] > 0.025) & (last["mean_score_per_prediction"][seen] <= 1.0))
    assert np.all(last["max_fused_score"][seen] >= last["mean_score_per_prediction"][seen])
    bad = _run("trace_fused_scores.py", "trace.steps=0")
    assert bad.returncode != 0 and "trace.steps=0" in bad.stderr


@pytest.mark.slow
def _oracle_env(num_episodes: int):
    """(cfg, env, policy): the oracle on the first ``num_episodes`` non-cluttered episodes (CPU, 64 candidates)."""
    from conftest import compose
    from omegaconf import OmegaConf, open_dict

    from gamma_newton.envs.gamma_env import GammaEnv
    from gamma_newton.eval.policies import make_policy

    cfg = compose(["device=cpu", "policy=oracle", "episodes=non_cluttered", "oracle.num_candidates=64"],
                  config_name="eval")
    episode_set = load_episode_set("b1z1", "non_cluttered")
    scenes, episodes, _ = episode_set.subset(num_episodes)
    with open_dict(cfg):
        cfg.scene = OmegaConf.merge(cfg.scene, episode_set.meta["scene"])
    env = GammaEnv(cfg, episodes=(scenes, episodes))
    policy, _ = make_policy(cfg, env, None)
    return cfg, env, policy


def test_oracle_draws_its_candidates_among_the_grasps_clear_of_the_top():
    """Every candidate is one of the target's ground-truth grasps, raised by at most ``max_lift``,
    and all of them keep the fingers above the receptacle top where the target has such grasps at
    all (raised ones included)."""
    cfg, env, policy = _oracle_env(3)
    worlds = torch.arange(env.num_envs)
    local, world = policy._candidates(worlds)
    assert local.shape == (3, 64, 7)
    t = policy._slot_type[worlds, env.sim.target_slot.long()]
    checked = 0
    for w in range(3):
        start, end = int(policy._gt_start[t[w]]), int(policy._gt_start[t[w] + 1])
        gt = policy._gt_position[start:end]
        # each candidate is one of this target's ground-truth grasps, raised (world z) by at most max_lift
        every = torch.cat([gt, policy._gt_quat[start:end]], -1)[None]
        stored = policy._to_world(worlds[w:w + 1], every)[0]  # (M, 7)
        rise = world[w, :, None, 2] - stored[None, :, 2]
        same = ((world[w, :, None, :2] - stored[None, :, :2]).norm(dim=-1) < 1e-5) & (rise > -1e-5) & (
            rise < cfg.oracle.max_lift + 1e-3) & ((world[w, :, None, 3:] * stored[None, :, 3:]).sum(-1).abs() > 1 - 1e-6)
        assert same.any(dim=1).all()
        back = policy._to_world(worlds[w:w + 1], local[w:w + 1])[0]  # the object-frame copy says the same
        assert (back - world[w]).abs().max() < 1e-5
        from gamma_newton.utils.quaternions import matrix_from_quat

        upward = matrix_from_quat(stored[:, 3:])[:, 2, 0]
        raisable = (policy._finger_deficit(worlds[w:w + 1], stored[None])[0] <= cfg.oracle.max_lift) & (
            upward <= cfg.oracle.max_upward)
        if raisable.any():
            assert policy._clear_of_top(worlds[w:w + 1], world[w:w + 1]).all()
            checked += 1
    assert checked >= 1


def _shard(first: int, grasp: list[float], method: str = "GAMMA") -> dict:
    n = len(grasp)
    per = {"gaze_sr": [0.0] * n, "grasp_sr": grasp, "lift_sr": [0.0] * n, "success": grasp,
           "episode_steps": [100.0] * n, "blown_up": [0.0] * n, "finished": [True] * n,
           "episode_id": list(range(first, first + n))}
    return {"robot": "b1z1", "episode_set": "cluttered", "method": method, "checkpoint": "run/model_9.pt", "seed": 0,
            "commit": f"c{first}", "device": "cpu", "first_episode": first, "episodes": n, "complete": True,
            "grasp_sr": float(np.mean(grasp)), "per_episode": per}


def test_merge_evals_joins_shards_and_rejects_mismatches(tmp_path):
    paths = []
    for name, record in (("b.json", _shard(3, [0.0, 1.0, 1.0])), ("a.json", _shard(0, [1.0, 0.0, 0.0]))):
        paths.append(tmp_path / name)
        paths[-1].write_text(json.dumps(record))
    run = subprocess.run([sys.executable, str(REPO / "tools" / "merge_evals.py"), str(tmp_path / "all.json"), *map(str, paths)],
                         capture_output=True, text=True, timeout=120, cwd=REPO)
    assert run.returncode == 0, run.stderr
    merged = json.loads((tmp_path / "all.json").read_text())
    assert merged["episodes"] == 6 and merged["grasp_sr"] == pytest.approx(0.5)
    assert merged["per_episode"]["episode_id"] == [0, 1, 2, 3, 4, 5]
    assert merged["per_episode"]["grasp_sr"] == [1.0, 0.0, 0.0, 0.0, 1.0, 1.0]
    assert merged["commit"] == "c0+c3" and [s["first_episode"] for s in merged["shards"]] == [3, 0]
    assert "| b1z1 | cluttered | GAMMA | 0.000 | 0.500 |" in (tmp_path / "all.md").read_text()
    assert sum(row["episodes"] for row in merged["by_target"].values()) == 6
    for bad, message in ((_shard(2, [1.0, 1.0]), "appear in more than one shard"),
                         (_shard(6, [1.0], method="ReachMM"), "differ in 'method'"),
                         ({**_shard(6, [1.0]), "episode_set_digest": "1dfba4b42c17"}, "differ in 'episode_set_digest'"),
                         ({**_shard(6, [1.0]), "targets": ["teddy"]}, "differ in 'targets'")):
        (tmp_path / "bad.json").write_text(json.dumps(bad))
        run = subprocess.run([sys.executable, str(REPO / "tools" / "merge_evals.py"), str(tmp_path / "x.json"),
                              *map(str, paths), str(tmp_path / "bad.json")], capture_output=True, text=True, timeout=120, cwd=REPO)
        assert run.returncode != 0 and message in run.stderr, run.stderr


def test_oracle_plans_again_away_from_a_stalled_grasp():
    """A world whose arm stopped coming closer in the pre-grasp plans again at the next step: the
    stalled grasp is remembered, the new grasp lies beyond ``replan_exclusion`` of it, the drive
    starts over with the base held until the arm is folded; a world making progress is left alone."""
    from gamma_newton.eval.oracle_policy import DRIVE, PREGRASP

    cfg, env, policy = _oracle_env(2)
    policy.reset(torch.ones(2, dtype=torch.bool))
    first_grasp = policy.grasp_local.clone()
    # Both worlds in the pre-grasp, far from it (the arm is at its start pose); world 0 has not come
    # closer for stall_steps - 1 steps, world 1 only just started.
    policy.phase[:] = PREGRASP
    policy.phase_steps[:] = 5
    policy._closest[:] = 0.0
    policy._since_progress[:] = torch.tensor([cfg.oracle.stall_steps - 1, 0])
    policy(None, env)
    assert policy._stalled.tolist() == [True, False]
    actions = policy(None, env)  # world 0 plans again before acting
    assert policy.replans.tolist() == [1, 0]
    assert policy.phase.tolist() == [DRIVE, PREGRASP]
    torch.testing.assert_close(policy._stalled_grasps[0, 0], first_grasp[0, :3])
    assert float((policy.grasp_local[0, :3] - first_grasp[0, :3]).norm()) >= cfg.oracle.replan_exclusion
    torch.testing.assert_close(policy.grasp_local[1], first_grasp[1])
    assert actions[0, :3].abs().max() == 0.0  # the arm is not folded yet: the base waits
    assert policy.episode_info()["oracle_replans"].tolist() == [1, 0]
    policy.reset(torch.tensor([True, False]))  # a new episode forgets the stalls
    assert policy.replans.tolist() == [0, 0] and bool((policy._stalled_grasps[0] > 100).all())


def test_run_overrides_change_the_checkpoints_run_config_and_reject_unknown_keys():
    """eval.run_overrides sets keys of the checkpoint's own config (a key its saved config lacks
    too); a misspelt key, a tool section or an entry without '=' fails with the fix named."""
    from gamma_newton.eval.policies import task_config

    checkpoint = str(OLD_REACHMM_RUN / "model_270.pt")  # only its run folder is read
    cfg = compose(["device=cpu", 'eval.run_overrides=["perception.roi_max_range=0.7","task.grasp_every=5"]'], config_name="eval")
    run_cfg = task_config(cfg, checkpoint, None)
    assert run_cfg.perception.roi_max_range == 0.7 and run_cfg.task.grasp_every == 5
    assert run_cfg.reward.name == "reach"  # the rest is the run's own
    plain = task_config(compose(["device=cpu"], config_name="eval"), checkpoint, None)
    assert plain.perception.get("roi_max_range") is None and plain.task.grasp_every == 10
    assert plain.task.privileged == []  # the critic's simulator knowledge: never built for a played actor
    for bad, message in (("perception.roi_max_rang=0.7", "is not a config key"),
                         ("seed=3", "on the command line directly"), ("perception.roi_max_range", "is not key=value")):
        with pytest.raises(ValueError, match=message):
            task_config(compose(["device=cpu", f'eval.run_overrides=["{bad}"]'], config_name="eval"), checkpoint, None)


def test_grasp_predictor_replaces_the_runs_predictor_and_names_the_row():
    """eval.grasp_predictor=oracle plays the released GAMMA run on ground-truth grasps: the run's
    grasp section becomes conf/grasp/oracle.yaml, the row says so, the rest stays the run's; a
    predictor that does not exist, or one given to the scripted oracle, fails with the fix named."""
    from omegaconf import OmegaConf

    from gamma_newton.config import conf_file
    from gamma_newton.eval.policies import method_name, task_config

    checkpoint = str(REPO / "checkpoints" / "b1z1" / "gamma" / "model_961.pt")
    run_cfg = task_config(compose(["device=cpu", "eval.grasp_predictor=oracle"], config_name="eval"), checkpoint, None)
    oracle = OmegaConf.load(conf_file("grasp", "oracle"))
    assert run_cfg.grasp.name == "oracle" and run_cfg.grasp.facing_angle_deg == oracle.facing_angle_deg
    assert "crease_angle_deg" not in run_cfg.grasp
    assert method_name(run_cfg) == "GAMMA (grasp=oracle)"
    assert run_cfg.reward.name == "o2g" and run_cfg.perception.roi_max_range == 0.7  # the run's own
    own = task_config(compose(["device=cpu"], config_name="eval"), checkpoint, None)
    assert own.grasp.name == "antipodal" and method_name(own) == "GAMMA"
    with pytest.raises(ValueError, match="available: antipodal, oracle"):
        task_config(compose(["device=cpu", "eval.grasp_predictor=gsnet"], config_name="eval"), checkpoint, None)
    with pytest.raises(ValueError, match="drop eval.grasp_predictor"):
        task_config(compose(["device=cpu", "eval.grasp_predictor=oracle"], config_name="eval"), None, "oracle")


def test_a_run_config_saved_before_the_robots_gripper_name_and_planner_reads_them_from_the_robot_yaml(tmp_path):
    """robot.gripper_name and robot.planner describe the robot, not a training choice: a stored run
    config without them (ReachMM's model_270 run, kept in tests/data) takes them from conf/robot/<name>.yaml; a robot
    without a YAML fails with the fix named."""
    import shutil

    from omegaconf import OmegaConf

    from gamma_newton.rl.policy import load_run_config

    run = OLD_REACHMM_RUN
    stored = OmegaConf.load(run / "train_config.yaml").robot
    assert "gripper_name" not in stored and "planner" not in stored
    cfg, _ = load_run_config(run)
    assert cfg.robot.gripper_name == "z1"
    assert list(cfg.robot.planner.footprint) == [0.45, 0.70, 0.30] and len(cfg.robot.planner.robot_boxes) == 2
    assert cfg.robot.arm_init == stored.arm_init  # the stored keys stay the run's own

    for name in ("train_config.yaml", "policy_meta.json"):
        shutil.copy(run / name, tmp_path / name)
    renamed = OmegaConf.load(tmp_path / "train_config.yaml")
    renamed.robot.name = "nobody"
    OmegaConf.save(renamed, tmp_path / "train_config.yaml")
    with pytest.raises(FileNotFoundError, match=r"robot 'nobody' lacks \['gripper_name', 'planner', 'base_max_lat_vel', 'gripper_mimic_joints'\]"):
        load_run_config(tmp_path)


def test_a_run_config_saved_before_the_crease_test_plays_without_it():
    """The committed no-fusion run trained without the antipodal predictor's crease test: its stored
    grasp section lacks the keys, and it plays as trained (no crease test) unless overridden; the
    committed GAMMA run trained with it and plays with it."""
    from omegaconf import OmegaConf

    from gamma_newton.rl.policy import load_run_config

    run = REPO / "checkpoints" / "b1z1" / "nofusion"
    assert "crease_angle_deg" not in OmegaConf.load(run / "train_config.yaml").grasp
    cfg, _ = load_run_config(run)
    assert cfg.grasp.crease_angle_deg is None
    current = OmegaConf.load(REPO / "conf" / "grasp" / "antipodal.yaml")
    assert cfg.grasp.face_radius == current.face_radius and cfg.grasp.planar_angle_deg == current.planar_angle_deg
    assert load_run_config(REPO / "checkpoints" / "b1z1" / "gamma")[0].grasp.crease_angle_deg == 20.0


def test_a_run_config_saved_before_the_silhouette_inset_plays_without_it():
    """The committed runs trained with the antipodal predictor taking a pair by its width alone: their
    stored grasp sections lack grasp.silhouette_inset, and they play as trained (0) unless overridden."""
    from omegaconf import OmegaConf

    from gamma_newton.rl.policy import load_run_config

    for name in ("gamma", "nofusion"):
        run = REPO / "checkpoints" / "b1z1" / name
        assert "silhouette_inset" not in OmegaConf.load(run / "train_config.yaml").grasp
        assert load_run_config(run)[0].grasp.silhouette_inset == 0.0
    assert OmegaConf.load(REPO / "conf" / "grasp" / "antipodal.yaml").silhouette_inset == 1.0


def test_a_run_config_saved_before_sim_render_renders_with_the_present_launch():
    """The ray tracer's launch changes no image: runs saved before sim.render existed render with the
    present conf/sim/mujoco.yaml's."""
    from omegaconf import OmegaConf

    from gamma_newton.rl.policy import load_run_config

    run = REPO / "checkpoints" / "b1z1" / "gamma"
    assert "render" not in OmegaConf.load(run / "train_config.yaml").sim
    assert load_run_config(run)[0].sim.render == OmegaConf.load(REPO / "conf" / "sim" / "mujoco.yaml").render


def test_the_lift_test_rejects_a_lift_without_lift_steps_or_with_negative_phases():
    from omegaconf import OmegaConf

    from gamma_newton.envs.lift_test import LiftTest

    base = {"close_steps": 10, "lift_steps": 30, "hold_steps": 20, "height": 0.1, "min_rise": 0.05}
    for bad in ({"lift_steps": 0}, {"close_steps": -1}, {"hold_steps": -5}):
        with pytest.raises(ValueError, match="task.lift: lift_steps must be >= 1 and close_steps, hold_steps >= 0"):
            LiftTest(None, OmegaConf.create({**base, **bad}), 1.0, 10)


def test_results_by_target_groups_finished_episodes_by_their_targets_object_type():
    episode_set = load_episode_set("b1z1", "cluttered")
    ids = np.arange(40)
    names = np.array([episode_set.target_name(int(i)) for i in ids])
    first = names[0]
    finished = np.ones(40, dtype=bool)
    finished[-1] = False  # an unfinished episode counts nowhere
    precision = np.where(names == first, 0.5, np.nan)
    results = EpisodeResults(episode_id=ids, finished=finished, blown_up=np.zeros(40),
                             grasp_sr=(names == first).astype(float), success=np.ones(40), gaze_sr=np.zeros(40),
                             lift_sr=np.zeros(40), episode_steps=np.full(40, 80.0), fused_precision=precision)
    table = results_by_target(results, episode_set)
    assert list(table) == sorted(set(names[:-1].tolist()))
    assert sum(row["episodes"] for row in table.values()) == 39
    assert table[first]["grasp_sr"] == 1.0 and table[first]["fused_precision"] == 0.5
    for name, row in table.items():
        assert row["episodes"] == int(((names == name) & finished).sum())
        if name != first:
            assert row["grasp_sr"] == 0.0 and row["fused_precision"] is None
    # The set's own bookkeeping: episode i plays round i // S of scene i % S.
    s = episode_set.num_scenes
    assert episode_set.target_name(s + 3) == episode_set.scenes[3].object_names[episode_set.episodes[3][1].target_slot]
