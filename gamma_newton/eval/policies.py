"""What evaluation and rendering play: a trained checkpoint (with its run's task config) or a
scripted policy, and the name it goes by in the results table."""

from __future__ import annotations

from pathlib import Path

import yaml
from omegaconf import DictConfig, OmegaConf, open_dict

__all__ = ["SCRIPTED_POLICIES", "grasp_predictor_config", "load_policy_checkpoint", "make_policy", "method_name",
           "task_config"]

SCRIPTED_POLICIES = ("oracle",)
_ABSENT = object()
_TOOL_KEYS = ("device", "seed", "eval", "episodes", "render", "oracle")  # the tool's own, never the run's


def method_name(cfg) -> str:
    """Results-table name of the run that ``cfg`` trained (with the predictor it plays with, where
    ``eval.grasp_predictor`` replaced the run's own)."""
    if cfg.reward.grasp_observation == "reach":  # reward=reach or reach_paper
        name = "ReachMM"
    else:
        name = "GAMMA" if cfg.fusion.enabled else "GAMMA w/o fusion"
    replaced = (cfg.get("eval") or {}).get("grasp_predictor")
    return f"{name} (grasp={replaced})" if replaced else name


def grasp_predictor_config(name: str) -> DictConfig:
    """``conf/grasp/<name>.yaml``'s values (its schema default dropped), or ValueError listing the
    predictors there."""
    from gamma_newton.config import CONF_DIR, conf_file

    path = conf_file("grasp", name)
    if not path.is_file():
        known = sorted(p.stem for p in (CONF_DIR / "grasp").glob("*.yaml"))
        raise ValueError(f"eval.grasp_predictor={name!r} is not a predictor; available: {', '.join(known)} "
                         f"(or null: the run's own)")
    values = OmegaConf.load(path)
    with open_dict(values):
        values.pop("defaults", None)
    return values


def task_config(cfg: DictConfig, checkpoint: str | None, policy: str | None) -> DictConfig:
    """The config the env is built with: the run config of ``checkpoint`` (its robot, reward,
    fusion, perception and predictor) with this config's device, seed, tool sections,
    ``task.lift`` and ``task.call_diagnosis``, the predictor ``eval.grasp_predictor`` names (where
    set), then ``eval.run_overrides``; or ``cfg`` itself for a scripted ``policy``."""
    if (checkpoint is None) == (policy is None):
        raise ValueError("give exactly one of checkpoint=PATH (a trained model_<it>.pt) or policy=oracle")
    if policy is not None and policy not in SCRIPTED_POLICIES:
        raise ValueError(f"policy={policy!r} is not a scripted policy; available: {', '.join(SCRIPTED_POLICIES)} "
                         f"(or give checkpoint=PATH)")
    if checkpoint is None:
        if (cfg.get("eval") or {}).get("grasp_predictor"):
            raise ValueError(f"eval.grasp_predictor={cfg.eval.grasp_predictor!r} replaces a trained checkpoint's predictor; "
                             f"policy={policy} plans on the ground truth itself: drop eval.grasp_predictor")
        return cfg
    from gamma_newton.rl.policy import load_run_config

    run_cfg, _ = load_run_config(Path(checkpoint).parent)
    with open_dict(run_cfg):
        for key in _TOOL_KEYS:
            if key in cfg:
                run_cfg[key] = cfg[key]
        run_cfg.checkpoint, run_cfg.policy = checkpoint, None
        run_cfg.task.lift = cfg.task.lift
        run_cfg.task.call_diagnosis = bool(cfg.task.get("call_diagnosis", False))
        run_cfg.task.privileged = []  # the critic's simulator knowledge: a played actor never reads it
        predictor = (cfg.get("eval") or {}).get("grasp_predictor")
        if predictor:
            run_cfg.grasp = grasp_predictor_config(str(predictor))
        for override in (cfg.get("eval") or {}).get("run_overrides") or []:
            key, sep, value = str(override).partition("=")
            key = key.strip()
            if not sep or not key:
                raise ValueError(f"eval.run_overrides entry {override!r} is not key=value "
                                 f"(e.g. 'eval.run_overrides=[\"perception.roi_max_range=0.7\"]')")
            if key.split(".")[0] in (*_TOOL_KEYS, "checkpoint", "policy"):
                raise ValueError(f"eval.run_overrides entry {override!r}: set {key} on the command line directly")
            if OmegaConf.select(cfg, key, default=_ABSENT) is _ABSENT:
                raise ValueError(f"eval.run_overrides entry {override!r}: {key} is not a config key "
                                 f"(check the spelling against conf/)")
            OmegaConf.update(run_cfg, key, yaml.safe_load(value) if value.strip() else None, force_add=True)
    return run_cfg


def load_policy_checkpoint(checkpoint: str | None) -> dict | None:
    """The checkpoint's tensors (``weights_only``), read before any env is built so a bad path fails fast."""
    if checkpoint is None:
        return None
    from gamma_newton.rl.train import load_checkpoint

    return load_checkpoint(checkpoint)


def make_policy(cfg: DictConfig, env, checkpoint_data: dict | None):
    """``(policy, method)`` for ``env``: ``policy(obs, env) -> actions (N, A)``, deterministic."""
    if checkpoint_data is not None:
        from gamma_newton.rl.policy import build_actor

        actor, _ = build_actor(Path(cfg.checkpoint).parent, checkpoint_data, env.device)
        return (lambda obs, _env: actor(obs)), method_name(cfg)
    from omegaconf import OmegaConf

    from gamma_newton.config import check_section
    from gamma_newton.eval.oracle_policy import OracleArmPolicy, OraclePolicyCfg

    check_section(cfg, "oracle", OraclePolicyCfg)
    return OracleArmPolicy(env, OmegaConf.to_object(cfg.oracle), seed=int(cfg.seed)), "Scripted oracle (IK)"
