"""Play a policy on a fixed episode set and measure GazeSR, GraspSR, LiftSR and success per episode.

A world plays its rounds one after another (see ``episodes.py``); an episode
counts once, at its end: the grasp call and lift test, a time-out (a failure on every metric), or a
numeric blow-up (a failure, counted separately). Results stay on the device until the end; the host
looks at the progress every ``sync_every`` steps only.
"""

from __future__ import annotations

import time
from typing import Callable

import numpy as np
import torch
from tqdm import tqdm

from gamma_newton.eval.episodes import EpisodeSet
from gamma_newton.sim.scene import Episode

__all__ = ["METRICS", "RESULTS_TABLE_HEADER", "EpisodeResults", "grasp_call_diagnosis", "results_by_target", "results_row",
           "run_episodes"]

METRICS = ("gaze_sr", "grasp_sr", "lift_sr", "success", "episode_steps")
"""Per-episode rates; ``extras["episode_end"]`` may also carry the env's grasp-call diagnosis
(``gamma_newton.mdp.grasp_call.DIAGNOSIS``), which is recorded beside them."""


RESULTS_TABLE_HEADER = ("| robot | episodes | method | GazeSR | GraspSR | LiftSR | success | n | seed | commit |\n"
                        "|---|---|---|---:|---:|---:|---:|---:|---:|---|")
"""Header of the results table whose rows :func:`results_row` writes."""


def results_row(record: dict) -> str:
    """The markdown row of an evaluation record (the JSON that ``tools/eval.py`` writes); a record
    of some targets only (``eval.targets``) names them beside its set."""
    episodes = record["episode_set"]
    if record.get("targets"):
        episodes += f" ({', '.join(record['targets'])} only)"
    return (f"| {record['robot']} | {episodes} | {record['method']} | {record['gaze_sr']:.3f} | "
            f"{record['grasp_sr']:.3f} | {record['lift_sr']:.3f} | {record['success']:.3f} | {record['episodes']} | "
            f"{record['seed']} | {record['commit']} |")


class EpisodeResults(dict):
    """Per-episode arrays (episode order of the set): the METRICS, ``blown_up`` and ``finished``."""

    def summary(self) -> dict:
        done = self["finished"]
        out = {k: float(np.mean(self[k][done])) if done.any() else float("nan") for k in METRICS}
        out["episodes"] = int(done.sum())
        out["blow_ups"] = int(self["blown_up"][done].sum())
        return out


def _quartiles(values: np.ndarray) -> list[float] | None:
    finite = values[np.isfinite(values)]
    return [float(q) for q in np.percentile(finite, [25, 50, 75])] if finite.size else None


def grasp_call_diagnosis(results: EpisodeResults, max_distance: float, max_angle_deg: float) -> dict:
    """Where the grasp calls of an evaluation miss, from the env's per-call errors (``gt_*`` against
    the target's ground-truth grasps, ``fused_*`` against the valid fused grasps at the call).

    For each set: quartiles of ``min_distance`` [m] (the nearest grasp by position) and of
    ``angle_within_deg`` (the best angle among grasps within ``max_distance``; calls with none there
    are left out and counted in ``no_grasp_within_distance``); for the fused set also its
    ``precision`` at the call (with ``task.call_diagnosis``). For the ground truth also the GraspSR
    misses split by cause: ``angle_only`` (a grasp lies within the distance, none of them within the
    angle), ``position_only`` (a grasp lies within the angle, farther than the distance), ``both``.
    Misses are counted over the calls (time-outs are listed apart); empty when the results hold no
    diagnosis (a policy without a GammaEnv)."""
    if "gt_min_distance" not in results:
        return {}
    done = results["finished"] & (results["blown_up"] < 0.5)
    called = done & np.isfinite(results["gt_min_distance"])
    max_angle = np.radians(max_angle_deg)
    out = {"calls": int(called.sum()), "time_outs": int((done & ~called).sum()),
           "tolerance": [float(max_distance), float(max_angle_deg)]}
    for pre in ("gt", "fused"):
        dist, within = results[f"{pre}_min_distance"][called], results[f"{pre}_angle_within"][called]
        entry = {"min_distance_m": _quartiles(dist), "angle_within_deg": _quartiles(np.degrees(within)),
                 "no_grasp_within_distance": int((~np.isfinite(within)).sum()),
                 "matched": int((within <= max_angle).sum())}
        if pre == "fused":
            entry["no_valid_fused_grasp"] = int((~np.isfinite(dist)).sum())
            precision = results.get("fused_precision", np.full(done.shape, np.nan))[called]
            known = np.isfinite(precision)
            # The share of a call's valid fused grasps that match a ground-truth grasp (task.call_diagnosis).
            entry["precision"] = ({"mean": float(precision[known].mean()), "quartiles": _quartiles(precision),
                                   "calls": int(known.sum())} if known.any() else None)
        else:
            hit = within <= max_angle
            near = dist <= max_distance
            aligned = results["gt_min_angle"][called] <= max_angle
            miss = ~hit
            entry["misses"] = {"total": int(miss.sum()), "angle_only": int((miss & near).sum()),
                               "position_only": int((miss & ~near & aligned).sum()),
                               "both": int((miss & ~near & ~aligned).sum())}
        out[pre] = entry
    return out


def results_by_target(results: EpisodeResults, episode_set: EpisodeSet) -> dict[str, dict]:
    """Per target object type (sorted by name): ``episodes`` (finished ones) and the mean of each
    of the METRICS over them, and ``fused_precision`` (the mean over the calls where the env
    recorded it; None without). GraspSR follows the fused set's precision object by object, so this
    table tells which objects the predictor fails on."""
    done = results["finished"].astype(bool) & (results["blown_up"] < 0.5)
    names = np.array([episode_set.target_name(int(i)) for i in results["episode_id"]])
    precision = results.get("fused_precision")
    out = {}
    for name in sorted(set(names[done].tolist())):
        mask = done & (names == name)
        row = {"episodes": int(mask.sum()), **{k: float(np.mean(results[k][mask])) for k in METRICS}}
        known = mask & np.isfinite(precision) if precision is not None else None
        row["fused_precision"] = float(precision[known].mean()) if known is not None and known.any() else None
        out[name] = row
    return out


def run_episodes(env, policy: Callable, episode_set: EpisodeSet, rounds: np.ndarray, *,
                 world_episodes: list[list[Episode]] | None = None, max_steps: int | None = None,
                 max_wall_s: float | None = None, sync_every: int = 25, progress: bool = True) -> tuple[EpisodeResults, dict]:
    """Step ``env`` (a GammaEnv built on ``episode_set.subset(...)``) with ``policy`` until every world
    has played its ``rounds`` (worlds,) episodes, or ``max_steps`` policy steps, or ``max_wall_s``
    seconds have passed (checked every ``sync_every`` steps). ``world_episodes`` is the env's per-world
    episode list from ``episode_set.subset``; without it, world ``w`` is scene ``w`` from round 0.

    ``policy(obs, env) -> actions (N, A)``; a policy with a ``reset(mask)`` method hears which worlds
    start a new episode (before its first action there), and one with an ``episode_info()`` method
    (returning a dict of (N,) tensors) has those values recorded per episode as it ends, next to the
    metrics (diagnostics such as the oracle's timed-out phases). Returns the per-episode results and
    timing (``steps``, ``wall_s``, ``env_steps_per_s``)."""
    n, dev = env.num_envs, env.device
    rounds_t = torch.as_tensor(rounds, dtype=torch.long, device=dev)
    max_rounds = int(rounds.max())
    played = torch.zeros(n, dtype=torch.long, device=dev)
    episode_info = getattr(policy, "episode_info", None)
    info_keys = tuple(episode_info()) if episode_info is not None else ()
    obs = env.get_observations()
    diagnosis = tuple(getattr(env, "diagnosis_keys", ()))
    values = {k: torch.zeros((n, max_rounds + 1), device=dev)
              for k in (*METRICS, *diagnosis, "blown_up", *info_keys)}  # last column: discard
    finished = torch.zeros((n, max_rounds + 1), dtype=torch.bool, device=dev)
    total = int(rounds.sum())
    rows = torch.arange(n, device=dev)
    reset = getattr(policy, "reset", None)
    if reset is not None:
        reset(torch.ones(n, dtype=torch.bool, device=dev))
    bar = tqdm(total=total, desc=f"{episode_set.name}", unit="ep", disable=not progress, dynamic_ncols=True)
    steps, seen = 0, 0
    t0 = time.perf_counter()
    with torch.inference_mode():
        while True:
            obs, _, _, extras = env.step(policy(obs, env))
            steps += 1
            end = extras["episode_end"]
            counts = end["done"] & (played < rounds_t)
            column = torch.where(counts, played, torch.full_like(played, max_rounds))
            for key in (*METRICS, *diagnosis):
                value = end.get(key)
                if value is not None:
                    values[key][rows, column] = value.float()
            values["blown_up"][rows, column] = end["blown_up"].float()
            if episode_info is not None:  # before reset(), which starts the next episode's state
                for key, value in episode_info().items():
                    values[key][rows, column] = value.float()
            finished[rows, column] = True
            played += end["done"].long()
            if reset is not None:
                reset(end["done"])
            if steps % sync_every == 0 or (max_steps is not None and steps >= max_steps):
                now = int(torch.minimum(played, rounds_t).sum())
                bar.update(now - seen)
                seen = now
                out_of_time = max_wall_s is not None and time.perf_counter() - t0 >= max_wall_s
                if now >= total or (max_steps is not None and steps >= max_steps) or out_of_time:
                    break
    wall = time.perf_counter() - t0
    bar.close()
    # Back to the set's episode order.
    results = EpisodeResults()
    if world_episodes is None:
        ids = np.array([[episode_set.episode_id(w, r) for r in range(max_rounds)] for w in range(n)])
    else:
        ids = np.array([[episode_set.episode_id(e.scene_index, e.episode_index) for e in bank[:max_rounds]]
                        for bank in world_episodes])
    valid = (np.arange(max_rounds)[None, :] < rounds[:, None])
    order = np.argsort(ids[valid])
    for key, tensor in values.items():
        results[key] = tensor[:, :max_rounds].cpu().numpy()[valid][order]
    results["finished"] = finished[:, :max_rounds].cpu().numpy()[valid][order]
    results["episode_id"] = ids[valid][order]
    timing = {"steps": steps, "wall_s": wall, "env_steps_per_s": steps * n / max(wall, 1e-9),
              "complete": bool(results["finished"].all())}
    return results, timing
