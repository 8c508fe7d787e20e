"""tools/summarize_run.py: a run folder of several resumed jobs becomes the summary record that
tools/plot_training.py chains; the Perf medians leave each job's first iteration out."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
import plot_training  # noqa: E402
import summarize_run  # noqa: E402

CONFIG = """seed: 3
env: {num_envs: null, num_envs_cpu: 4, num_envs_cuda: 4096}
fusion: {enabled: true}
reward: {name: reach}
train:
  resume: checkpoints/b1z1/reachmm/model_402.pt
  runner: {num_steps_per_env: 24}
"""


def _job(run: Path, iterations: range, collection_s: float, update_s: float) -> None:
    from torch.utils.tensorboard import SummaryWriter

    writer = SummaryWriter(log_dir=str(run))
    for k, i in enumerate(iterations):
        slow = 10.0 if k == 0 else 1.0  # the job's first iteration pays its warm-up
        writer.add_scalar("Perf/collection_time", collection_s * slow, i)
        writer.add_scalar("Perf/learning_time", update_s * slow, i)
        writer.add_scalar("Perf/total_fps", 8 * 24 / ((collection_s + update_s) * slow), i)
        writer.add_scalar("Episode/grasp_sr", 0.01 * i, i)
        writer.add_scalar("Train/mean_reward/time", 1.0, 5 + k)  # wall-time seconds, not iterations
    writer.close()


def test_resumed_jobs_become_one_record_that_plot_training_chains(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "train_config.yaml").write_text(CONFIG)
    _job(run, range(403, 410), collection_s=2.0, update_s=1.0)
    _job(run, range(410, 420), collection_s=1.0, update_s=1.0)
    record = summarize_run.summarize(run, card="test card", tree="abc1234", previous_env_steps=1000, date="2026-01-01")

    # env.num_envs null: the worlds are read off rsl-rl's rates (8 here, not num_envs_cuda's 4096)
    assert record["method"] == "ReachMM" and record["num_envs"] == 8 and record["seed"] == 3
    assert record["iterations"] == [402, 419]
    assert record["env_steps_this_run"] == 17 * 8 * 24 and record["env_steps_total"] == 1000 + 17 * 8 * 24
    # the config is the last job's: its train.resume is not the first job's
    assert record["resumed_from"] == "model_402.pt" and record["superseded_iterations"] == 0
    assert "Train/mean_reward/time" not in record["scalars_by_iteration"]
    first, second = record["parts"]
    assert first["logged_iterations"] == [403, 409] and second["logged_iterations"] == [410, 419]
    assert first["median_collection_s"] == pytest.approx(2.0) and first["median_update_s"] == pytest.approx(1.0)
    assert first["median_env_steps_per_s"] == pytest.approx(8 * 24 / 3.0, rel=1e-5)
    assert second["median_collection_env_steps_per_s"] == pytest.approx(8 * 24 / 1.0, rel=1e-5)

    out = tmp_path / "summary.json"
    assert summarize_run.main([str(run), "--out", str(out), "--card", "test card", "--tree", "abc1234"]) == 0
    scalars, per_iteration = plot_training.load_summary(out)
    assert per_iteration == 8 * 24 and [i for i, _ in scalars["Episode/grasp_sr"]] == list(range(403, 420))
    assert json.loads(out.read_text())["card"] == "test card"


def test_a_folder_without_its_config_is_refused_with_the_fix(tmp_path):
    with pytest.raises(FileNotFoundError, match="train_config.yaml: no such file .*give the run's log folder"):
        summarize_run.summarize(tmp_path, card="c", tree="t")


def test_wall_time_tags_do_not_move_a_chained_parts_start(tmp_path):
    path = tmp_path / "part.json"
    path.write_text(json.dumps({"num_envs": 4, "num_steps_per_env": 24, "scalars_by_iteration": {
        "Episode/grasp_sr": [[100, 0.5], [101, 0.6]], "Train/mean_reward/time": [[7, 1.0]]}}))
    scalars, _ = plot_training.load_summary(path)
    assert list(scalars) == ["Episode/grasp_sr"]


def test_a_job_resumed_from_an_earlier_checkpoint_supersedes_what_it_logs_again(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "train_config.yaml").write_text(CONFIG.replace("num_envs: null", "num_envs: 8"))
    _job(run, range(0, 10), collection_s=1.0, update_s=1.0)   # saved model_5.pt, then stopped after 9
    _job(run, range(6, 13), collection_s=1.0, update_s=1.0)   # resumed from model_5.pt
    record = summarize_run.summarize(run, card="c", tree="t")
    assert record["iterations"] == [0, 12] and record["superseded_iterations"] == 4
    assert record["env_steps_this_run"] == 13 * 8 * 24
    grasp = record["scalars_by_iteration"]["Episode/grasp_sr"]
    assert [i for i, _ in grasp] == list(range(13))  # each iteration once, the later job's value
    assert [job["logged_iterations"] for job in record["parts"]] == [[0, 9], [6, 12]]
