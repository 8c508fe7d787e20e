"""Fused-score scale and D_gg along the scripted oracle's approaches, as r_go and D_gg read them.

    python tools/trace_fused_scores.py device=cpu eval.num_episodes=4 trace.steps=400
    python tools/trace_fused_scores.py reward.fused_score=sum     # the paper's summed fused scores

Plays ``eval.num_episodes`` episodes of ``episodes=`` from ``eval.first_episode`` on (one world
each) with the oracle for ``trace.steps`` policy steps (or until the first episode ends) and
records, every ``trace.every`` steps and per world: the largest valid fused score, the mean score per merged prediction over the
valid grasps, and D_gg as the env computes it under ``reward.fused_score``. Prints the trace and
writes it as JSON to ``trace.out`` (docs/RESULTS.md reads one such file).
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import hydra  # noqa: E402
import torch  # noqa: E402
from omegaconf import MISSING, DictConfig, OmegaConf, open_dict  # noqa: E402

from gamma_newton.config import check_section, register_configs  # noqa: E402

register_configs()


@dataclass
class TraceCfg:
    """``tools/trace_fused_scores.py``: fused-score scale and D_gg along the oracle's approaches."""

    steps: int = MISSING
    """Policy steps to play (the trace stops earlier when the first episode ends)."""
    every: int = MISSING
    """Record every this many steps."""
    out: str = MISSING
    """JSON file of the trace."""


@hydra.main(version_base=None, config_path="../conf", config_name="trace_fused_scores")
def main(cfg: DictConfig) -> None:
    from gamma_newton.envs.gamma_env import GammaEnv
    from gamma_newton.eval.episodes import load_episode_set
    from gamma_newton.eval.policies import make_policy
    from gamma_newton.utils.git import commit_id

    check_section(cfg, "trace", TraceCfg)
    steps, every = int(cfg.trace.steps), int(cfg.trace.every)
    if steps < 1 or every < 1:
        raise ValueError(f"trace.steps={steps} and trace.every={every} must both be >= 1")
    commit = commit_id()
    episode_set = load_episode_set(cfg.robot.name, cfg.episodes)
    scenes, episodes, _ = episode_set.subset(cfg.eval.num_episodes, first_episode=int(cfg.eval.first_episode))
    with open_dict(cfg):
        cfg.policy, cfg.checkpoint = "oracle", None
        cfg.scene = OmegaConf.merge(cfg.scene, episode_set.meta["scene"])
    env = GammaEnv(cfg, episodes=(scenes, episodes))
    policy, _ = make_policy(cfg, env, None)
    policy.reset(torch.ones(env.num_envs, dtype=torch.bool, device=env.device))  # the oracle plans here
    obs = env.get_observations()
    trace = {"step": [], "max_fused_score": [], "mean_score_per_prediction": [], "dgg": []}
    for t in range(1, steps + 1):
        obs, _, done, _ = env.step(policy(obs, env))
        if t % every == 0 or done.any():
            fusion = env.fusion
            valid = fusion.valid.bool()
            zero = torch.zeros_like(fusion.score)
            per_prediction = torch.where(valid, fusion.score / fusion.observations.clamp(min=1).float(), zero)
            trace["step"].append(t)
            trace["max_fused_score"].append(torch.where(valid, fusion.score, zero).amax(dim=1).tolist())
            trace["mean_score_per_prediction"].append((per_prediction.sum(1) / valid.sum(1).clamp(min=1)).tolist())
            trace["dgg"].append(fusion.distance.tolist())
            print(f"t={t:4d}  max s " + " ".join(f"{v:6.2f}" for v in trace["max_fused_score"][-1])
                  + "  | s per prediction " + " ".join(f"{v:5.2f}" for v in trace["mean_score_per_prediction"][-1])
                  + "  | D_gg " + " ".join(f"{v:9.3g}" for v in trace["dgg"][-1]), flush=True)
        if done.any():
            break
    record = {"reward.fused_score": cfg.reward.fused_score, "episodes": cfg.episodes,
              "first_episode": int(cfg.eval.first_episode), "worlds": env.num_envs,
              "device": env.device, "seed": int(cfg.seed), "commit": commit, **trace}
    out = Path(cfg.trace.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(record, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
