"""A training run's summary JSON (the ``docs/bench/train_*.json`` records) from its log folder.

    python tools/summarize_run.py RUN_DIR --out docs/bench/train_reachmm_h100_4096_it683.json \\
        --card "NVIDIA H100 80GB HBM3" --tree 3fc0dc6 --previous-env-steps 19636224

RUN_DIR is a ``train.py`` log folder (``train.log_dir``): its TensorBoard event files, one per job of a
run resumed across time-limited jobs into the same folder, and its ``train_config.yaml`` (worlds,
steps per iteration, reward, seed; the last job's). A null ``env.num_envs`` (train.py's default per
device) is read off rsl-rl's own rates (``--num-envs`` sets it). The summary holds:

- every iteration-indexed scalar by iteration (rsl-rl's ``.../time`` tags, indexed by wall-time
  seconds, are left out), the iterations it covers and its env-steps (``--previous-env-steps``: those
  of the checkpoint the first job resumed from, for the run's total). A job resumed from an earlier
  checkpoint than the last one logged logs some iterations again: the later values stand, and
  those iterations count once (``superseded_iterations`` says how many);
- per job (event file): its logged iterations and the medians of its env-steps/s, collection
  env-steps/s, collection and update seconds per iteration, from rsl-rl's ``Perf/`` scalars. A job's
  first iteration pays its warm-up (compiles, caches) and is left out of its medians.

``tools/plot_training.py`` reads the summary (``--chain``, ``--group``). The card, the tree and the
method are not in the log: pass them (``--card``, ``--tree``, ``--method``; the method defaults to
the reward's).
"""

from __future__ import annotations

import argparse
import datetime
import json
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from plot_training import load_event_file  # noqa: E402

METHODS = {"o2g": "GAMMA", "o2g_paper": "GAMMA", "reach": "ReachMM", "reach_paper": "ReachMM"}
"""Method of a run by its reward, where ``--method`` is not given (no fusion: GAMMA w/o fusion)."""


def _iterations(scalars: dict[str, list[tuple[int, float]]]) -> list[int]:
    return sorted({i for rows in scalars.values() for i, _ in rows})


def _perf(scalars: dict[str, list[tuple[int, float]]]) -> tuple[list[int], dict[str, dict[int, float]]]:
    """The iterations with all three ``Perf/`` scalars, less the first (the job's warm-up), and those scalars."""
    perf = {tag: dict(scalars.get(tag, [])) for tag in ("Perf/total_fps", "Perf/collection_time", "Perf/learning_time")}
    body = [i for i in _iterations(scalars)[1:] if all(i in rows for rows in perf.values())]
    return body, perf


def infer_env_steps_per_iteration(jobs: list[dict[str, list[tuple[int, float]]]]) -> int | None:
    """Env-steps per iteration from rsl-rl's own figures: total_fps x (collection + learning time), the
    median over the logged iterations (None without ``Perf/`` scalars)."""
    estimates = []
    for scalars in jobs:
        body, perf = _perf(scalars)
        estimates += [perf["Perf/total_fps"][i] * (perf["Perf/collection_time"][i] + perf["Perf/learning_time"][i])
                      for i in body]
    return round(statistics.median(estimates)) if estimates else None


def job_summary(name: str, scalars: dict[str, list[tuple[int, float]]], env_steps_per_iteration: int) -> dict:
    """One job's iterations and the medians of its ``Perf/`` scalars (its first iteration left out)."""
    iterations = _iterations(scalars)
    out = {"event_file": name, "logged_iterations": [iterations[0], iterations[-1]]}
    body, perf = _perf(scalars)
    if body:
        collection = [perf["Perf/collection_time"][i] for i in body]
        out["median_env_steps_per_s"] = statistics.median(perf["Perf/total_fps"][i] for i in body)
        out["median_collection_env_steps_per_s"] = env_steps_per_iteration / statistics.median(collection)
        out["median_collection_s"] = statistics.median(collection)
        out["median_update_s"] = statistics.median(perf["Perf/learning_time"][i] for i in body)
    return out


def summarize(run: Path, *, card: str, tree: str, method: str | None = None, previous_env_steps: int = 0,
              resumed_from: str | None = None, date: str | None = None, num_envs: int | None = None) -> dict:
    """The summary record of the run folder ``run`` (see the module docstring)."""
    from omegaconf import OmegaConf

    config_path = run / "train_config.yaml"
    if not config_path.is_file():
        raise FileNotFoundError(f"{config_path}: no such file (train.py writes it into train.log_dir); "
                                f"give the run's log folder")
    cfg = OmegaConf.load(config_path)
    files = sorted(run.glob("events.out.tfevents.*"))
    if not files:
        raise FileNotFoundError(f"no TensorBoard event file in {run}")
    jobs = [(f.name, s) for f in files if (s := load_event_file(f))]
    if not jobs:
        raise ValueError(f"{run}: the event files hold no iteration-indexed scalars")
    jobs.sort(key=lambda job: _iterations(job[1])[0])  # in the order they trained
    steps = int(cfg.train.runner.num_steps_per_env)
    if num_envs is None:
        num_envs = cfg.env.get("num_envs")
    if num_envs is None:  # train.py's default (4096 on CUDA, 4 on a CPU): read it off rsl-rl's rates
        per_iteration = infer_env_steps_per_iteration([s for _, s in jobs])
        if per_iteration is None:
            raise ValueError(f"{run}: env.num_envs is null in train_config.yaml and the log has no Perf/ scalars "
                             f"to infer it from; pass --num-envs")
        num_envs = round(per_iteration / steps)
    per_iteration = int(num_envs) * steps
    # A job resumed from an earlier checkpoint than the last iteration logged before it logs those
    # iterations again: the later job's values stand, and the earlier ones are not the run's.
    merged: dict[str, dict[int, float]] = {}
    for _, scalars in jobs:
        for tag, rows in scalars.items():
            merged.setdefault(tag, {}).update(rows)
    scalars = {tag: sorted(rows.items()) for tag, rows in merged.items()}
    iterations = _iterations(scalars)
    logged = sum(len(_iterations(s)) for _, s in jobs)
    reward = str(cfg.reward.name)
    if method is None:
        method = "GAMMA w/o fusion" if not cfg.fusion.get("enabled", True) else METHODS.get(reward, reward)
    if resumed_from is None:
        # train_config.yaml is the last job's: its train.resume is the first job's only for one job
        resumed_from = cfg.train.get("resume") if len(jobs) == 1 else (
            f"model_{iterations[0] - 1}.pt" if iterations[0] > 1 else None)
    trained = len(iterations)
    return {
        "card": card, "date": date or datetime.date.today().isoformat(), "tree": tree, "method": method,
        "reward": f"{reward} (reward={reward})", "num_envs": int(num_envs), "num_steps_per_env": steps,
        "seed": int(cfg.seed), "resumed_from": resumed_from,
        "iterations": [iterations[0] - 1 if iterations[0] > 0 else 0, iterations[-1]],
        "env_steps_this_run": trained * per_iteration, "env_steps_total": int(previous_env_steps) + trained * per_iteration,
        "superseded_iterations": logged - trained,
        "iterations_note": "TensorBoard steps; a job resumed from model_N.pt logs steps N+1 on; the last "
                           "checkpoint is saved after the last iteration; iterations a later job logged again "
                           "(superseded_iterations) count once, with the later job's values",
        "parts": [job_summary(name, s, per_iteration) for name, s in jobs],
        "scalars_by_iteration": {tag: [[i, v] for i, v in rows] for tag, rows in scalars.items()},
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", type=Path, help="the run's log folder (train.log_dir)")
    parser.add_argument("--out", type=Path, required=True, help="the summary JSON to write")
    parser.add_argument("--card", required=True, help="the GPU it ran on, e.g. 'NVIDIA H100 80GB HBM3'")
    parser.add_argument("--tree", required=True, help="the commit (or tree) it ran")
    parser.add_argument("--method", default=None, help="name in the results (default: from the reward)")
    parser.add_argument("--previous-env-steps", type=int, default=0,
                        help="env-steps of the checkpoint the first job resumed from")
    parser.add_argument("--resumed-from", default=None, help="text for the record (default: train.resume)")
    parser.add_argument("--date", default=None, help="YYYY-MM-DD (default: today)")
    parser.add_argument("--num-envs", type=int, default=None,
                        help="worlds per iteration (default: env.num_envs, else inferred from rsl-rl's rates)")
    args = parser.parse_args(argv)
    record = summarize(args.run, card=args.card, tree=args.tree, method=args.method,
                       previous_env_steps=args.previous_env_steps, resumed_from=args.resumed_from, date=args.date,
                       num_envs=args.num_envs)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, indent=1))
    first, last = record["iterations"]
    print(f"{args.run}: iterations {first}-{last}, {record['env_steps_this_run']:,} env-steps "
          f"({record['env_steps_total']:,} in all), {len(record['parts'])} jobs; wrote {args.out}")
    for job in record["parts"]:
        rate = job.get("median_env_steps_per_s")
        print(f"  {job['event_file']}: iterations {job['logged_iterations'][0]}-{job['logged_iterations'][1]}"
              + (f", {rate:,.0f} env-steps/s (collection {job['median_collection_env_steps_per_s']:,.0f}; "
                 f"{job['median_collection_s']:.2f} s + update {job['median_update_s']:.2f} s)" if rate else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
