"""Evaluate a policy on a fixed episode set: GazeSR, GraspSR (paper, Sec. VI) and LiftSR.

    python tools/eval.py checkpoint=outputs/.../model_1499.pt episodes=cluttered
    python tools/eval.py policy=oracle episodes=non_cluttered eval.num_episodes=100 eval.out=DIR
    python tools/eval.py policy=oracle eval.first_episode=100 eval.num_episodes=100   # a shard: episodes 100-199
    python tools/eval.py checkpoint=CKPT 'eval.targets=[teddy]'   # only the episodes whose target is the teddy

Writes ``DIR/eval_<robot>_<set>_<method>.json`` (``..._from<K>`` for a shard from episode K,
``..._<target>-<target>`` for some targets only; the rates, ``episodes``, per-episode values, timing,
seed, commit) and ``DIR/eval_<robot>_<set>_<method>.md``, one markdown row of the results table
(robot, episode set, method, GazeSR, GraspSR, LiftSR, episodes, seed, commit), and prints the row.
"""

from __future__ import annotations

import json
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import hydra  # noqa: E402
import numpy as np  # noqa: E402
from omegaconf import DictConfig, OmegaConf, open_dict  # noqa: E402

from gamma_newton.config import check_section, register_configs  # noqa: E402

register_configs()


@dataclass
class EvalCfg:
    """``tools/eval.py``: a policy on a fixed episode set."""

    num_episodes: int | None = None
    """Evaluate N episodes of the set from ``first_episode`` on (null = to the end)."""
    first_episode: int = 0
    """Index of the first episode played: with ``num_episodes`` a shard of the set, for jobs that
    split it (their JSON files hold ``per_episode.episode_id``)."""
    targets: list[str] | None = None
    """Play only the episodes (of those chosen above) whose target is one of these objects, e.g.
    ``'eval.targets=[teddy]'`` (null = every target)."""
    out: str | None = None
    """Folder of the JSON result and the markdown row (null = the Hydra run folder)."""
    method: str | None = None
    """Name in the results row (null = from the run: gamma, reachmm, gamma_no_fusion, or oracle)."""
    max_steps: int | None = None
    """Stop after this many policy steps even if episodes remain (null = until all are done)."""
    max_wall_s: float | None = None
    """Stop after this many seconds of play even if episodes remain, and write what finished
    (``complete: false`` in the JSON; null = until all are done)."""
    one_world_per_episode: bool | None = None
    """Give every episode a world of its own (N worlds, one round) instead of one world per scene
    playing its rounds in turn: the same episodes and results, in a quarter of the steps for a full
    set. null = on a CUDA device only (on a CPU the extra worlds cost as much as the steps saved)."""
    grasp_predictor: str | None = None
    """A checkpoint played with this predictor (``conf/grasp/<name>.yaml``) instead of its run's own,
    e.g. ``oracle``: ground-truth grasps of the target; a policy meets them as a change of its
    observations' statistics, not only of their precision (null = the run's)."""
    run_overrides: list[str] = field(default_factory=list)
    """``key=value`` changes to a checkpoint's own run config for this evaluation, e.g.
    ``'eval.run_overrides=["perception.roi_max_range=0.7"]'`` on the command line: the trained policy under another perception or task setting.
    Each key must exist in this tool's config (a typo fails before the build)."""


def oracle_misses(results) -> dict:
    """Where the oracle's GraspSR misses come from: counts by the first phase that timed out (or
    none), and whether their plan was feasible."""
    done = results["finished"]
    miss = done & (results["grasp_sr"] < 0.5)
    timeouts = results["oracle_timeouts"].astype(int)
    first = {"none": int((miss & (timeouts == 0)).sum())}
    for bit, phase in enumerate(("drive", "transit", "pregrasp", "approach")):
        lower = (1 << bit) - 1
        first[phase] = int((miss & ((timeouts & (1 << bit)) != 0) & ((timeouts & lower) == 0)).sum())
    infeasible = done & (results["oracle_feasible"] < 0.5)
    # Per check, the median share of the candidates that passed it, over the infeasible plans.
    checks = {key.removeprefix("oracle_plan_"): float(np.median(values[infeasible])) if infeasible.any() else None
              for key, values in results.items() if key.startswith("oracle_plan_")}
    replanned = done & (results.get("oracle_replans", np.zeros_like(timeouts)) > 0)
    return {"misses": int(miss.sum()), "first_timed_out_phase": first,
            "replanned": int(replanned.sum()), "grasped_after_replan": int((replanned & (results["grasp_sr"] >= 0.5)).sum()),
            "infeasible_plan": int((miss & infeasible).sum()), "infeasible_plans": int(infeasible.sum()),
            "infeasible_plans_median_share_passing": checks}


@hydra.main(version_base=None, config_path="../conf", config_name="eval")
def main(cfg: DictConfig) -> None:

    from gamma_newton.envs.gamma_env import GammaEnv
    from gamma_newton.utils.runs import resolve_device
    from gamma_newton.eval.episodes import load_episode_set
    from gamma_newton.eval.policies import load_policy_checkpoint, make_policy, task_config
    from gamma_newton.eval.runner import (RESULTS_TABLE_HEADER, grasp_call_diagnosis, results_by_target, results_row,
                                          run_episodes)
    from gamma_newton.utils.git import commit_id
    from gamma_newton.utils.runs import run_dir

    check_section(cfg, "eval", EvalCfg)
    for key in ("max_steps", "max_wall_s"):
        if cfg.eval[key] is not None and cfg.eval[key] <= 0:
            raise ValueError(f"eval.{key}={cfg.eval[key]} must be > 0, or null to play every episode to its end")
    commit = commit_id()  # the code that runs, not what the tree holds when a long run ends
    cfg = task_config(cfg, cfg.checkpoint, cfg.policy)
    checkpoint = load_policy_checkpoint(cfg.checkpoint)
    episode_set = load_episode_set(cfg.robot.name, cfg.episodes)
    one_world_per_episode = cfg.eval.one_world_per_episode
    if one_world_per_episode is None:
        one_world_per_episode = resolve_device(cfg.device).startswith("cuda")
    targets = None if cfg.eval.targets is None else sorted(set(cfg.eval.targets))
    scenes, episodes, rounds = episode_set.subset(cfg.eval.num_episodes, one_world_per_episode=bool(one_world_per_episode),
                                                  first_episode=cfg.eval.first_episode, targets=targets)
    with open_dict(cfg):
        cfg.scene = OmegaConf.merge(cfg.scene, episode_set.meta["scene"])
    out = run_dir(cfg.eval.out)
    env = GammaEnv(cfg, episodes=(scenes, episodes))
    policy, method = make_policy(cfg, env, checkpoint)
    method = cfg.eval.method or method
    print(f"{episode_set.name}: {int(rounds.sum())} episodes on {env.num_envs} worlds ({env.device}); method {method}",
          flush=True)
    results, timing = run_episodes(env, policy, episode_set, rounds, world_episodes=episodes, max_steps=cfg.eval.max_steps,
                                    max_wall_s=cfg.eval.max_wall_s)
    summary = results.summary()
    # "GAMMA w/o fusion" -> gamma_wo_fusion, "GAMMA (grasp=oracle)" -> gamma_grasp_oracle
    slug = re.sub(r"[^a-z0-9]+", "_", method.lower().replace("/", "")).strip("_")
    stem = f"eval_{cfg.robot.name}_{episode_set.name}_{slug}"
    if cfg.eval.first_episode:  # shards of one set written to one folder keep apart
        stem += f"_from{int(cfg.eval.first_episode)}"
    if targets is not None:
        stem += "_" + "-".join(targets)
    record = {**summary, "robot": cfg.robot.name, "episode_set": episode_set.name, "episode_set_digest": episode_set.digest,
              "method": method,
              "checkpoint": cfg.checkpoint, "first_episode": int(cfg.eval.first_episode),
              "targets": targets, "seed": int(cfg.seed), "commit": commit, "device": env.device,
              "num_envs": env.num_envs, "one_world_per_episode": bool(one_world_per_episode), **timing, "blow_up_resets": env.sim.nan_reset_count(),
              "per_episode": {k: v.tolist() for k, v in results.items()}}
    tol_d, tol_a = (float(v) for v in cfg.task.grasp_sr_tolerance)
    record["grasp_call_diagnosis"] = grasp_call_diagnosis(results, tol_d, tol_a)
    record["by_target"] = results_by_target(results, episode_set)
    if cfg.policy == "oracle":
        record["oracle_feasible_plans"] = float(policy.feasible.float().mean())
        record["oracle_misses"] = oracle_misses(results)
        ik = policy.arm_ik
        record["oracle_ik_kernel"] = bool(cfg.oracle.ik_kernel)
        record["oracle_ik_cuda_graph"] = ("off (ik_kernel)" if cfg.oracle.ik_kernel else
                                          "captured" if ik.captured else (ik.failure or "off (eager)"))
    (out / f"{stem}.json").write_text(json.dumps(record, indent=1))
    row = results_row(record)
    (out / f"{stem}.md").write_text(RESULTS_TABLE_HEADER + "\n" + row + "\n")
    print(RESULTS_TABLE_HEADER + "\n" + row)
    diagnosis = record["grasp_call_diagnosis"]
    if diagnosis:
        gt, fused = diagnosis["gt"], diagnosis["fused"]
        print(f"grasp calls {diagnosis['calls']} (time-outs {diagnosis['time_outs']}): GraspSR misses {gt['misses']}; "
              f"to the ground truth: distance {gt['min_distance_m']} m, angle {gt['angle_within_deg']} deg (quartiles); "
              f"to the valid fused grasps: distance {fused['min_distance_m']} m, angle {fused['angle_within_deg']} deg, "
              f"matched {fused['matched']}, none valid {fused['no_valid_fused_grasp']}, precision of the fused set "
              f"{fused['precision']['mean'] if fused['precision'] else 'n/a'}")
    for name, row in record["by_target"].items():
        precision = "n/a" if row["fused_precision"] is None else f"{row['fused_precision']:.2f}"
        print(f"  target {name:>10}: {row['episodes']:4d} episodes, GraspSR {row['grasp_sr']:.2f}, success "
              f"{row['success']:.2f}, fused set's precision at the call {precision}")
    if "oracle_ik_cuda_graph" in record:
        how = "one Warp kernel launch per solve" if record["oracle_ik_kernel"] else record["oracle_ik_cuda_graph"]
        print(f"oracle IK on {env.device}: {how}")
    if not timing["complete"]:
        print(f"stopped early (eval.max_steps / eval.max_wall_s): {summary['episodes']} of {int(rounds.sum())} "
              "episodes finished; the quicker ones finish first, so the rates are biased", flush=True)
    print(f"{timing['steps']} steps in {timing['wall_s']:.1f} s ({timing['env_steps_per_s']:.0f} env-steps/s); "
          f"blow-ups {summary['blow_ups']}; wrote {out / (stem + '.json')}")


if __name__ == "__main__":
    main()
