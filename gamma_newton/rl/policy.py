"""A trained actor rebuilt from its run folder (``train_config.yaml``, ``policy_meta.json``) and a
checkpoint, for export and evaluation."""

from __future__ import annotations

import json
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf

from gamma_newton.config import conf_file

__all__ = ["build_actor", "load_run_config"]


def load_run_config(run: Path) -> tuple[DictConfig, dict]:
    """(resolved training config, policy metadata) of the run folder ``run``."""
    cfg_path, meta_path = run / "train_config.yaml", run / "policy_meta.json"
    for path in (cfg_path, meta_path):
        if not path.is_file():
            raise FileNotFoundError(f"{path} is missing: a policy needs the run folder that train.py wrote "
                                    f"(train_config.yaml and policy_meta.json beside the checkpoint)")
    cfg = OmegaConf.load(cfg_path)
    if "reward" in cfg and "fused_score" not in cfg.reward:
        # Runs from before reward.fused_score existed trained on the paper's fused scores.
        cfg.reward.fused_score = "sum"
    if "fusion" in cfg and cfg.fusion.get("cluster_kernel") in (None, "local"):
        # Runs from before fusion.cluster_kernel existed, or from when it had a 'local' pass: the choice
        # changes no result, only the speed.
        cfg.fusion.cluster_kernel = "auto"
    if "robot" in cfg:
        _add_robot_keys(cfg.robot)
    if cfg.get("grasp") is not None and cfg.grasp.get("name") == "antipodal" and "crease_angle_deg" not in cfg.grasp:
        # Runs from before the antipodal predictor's crease test had none (its two sizes matter only with it).
        current = OmegaConf.load(conf_file("grasp", "antipodal"))
        cfg.grasp.crease_angle_deg = None
        cfg.grasp.face_radius = current.face_radius
        cfg.grasp.planar_angle_deg = current.planar_angle_deg
    if cfg.get("grasp") is not None and cfg.grasp.get("name") == "antipodal" and "silhouette_inset" not in cfg.grasp:
        # Runs from before the antipodal predictor's silhouette inset took a pair by its width alone.
        cfg.grasp.silhouette_inset = 0.0
    if "sim" in cfg and "print_iteration_limits" not in cfg.sim:
        # Runs from before the solver's iteration limits were counted (only a logging choice).
        cfg.sim.print_iteration_limits = OmegaConf.load(conf_file("sim", "mujoco")).print_iteration_limits
    if "sim" in cfg and "render" not in cfg.sim:
        # Runs from before sim.render: the ray tracer's launch changes the speed only, not the images.
        cfg.sim.render = OmegaConf.load(conf_file("sim", "mujoco")).render
    if "task" in cfg and "privileged" not in cfg.task:
        # Runs from before task.privileged had no privileged observation group.
        cfg.task.privileged = []
    if "task" in cfg and "terminations" not in cfg.task:
        # Runs from before task.terminations ended their episodes at the grasp call and at t_max.
        cfg.task.terminations = ["grasp_call", "time_out"]
    if "task" in cfg and "grasp_relative_features" not in cfg.task:
        # Runs from before task.grasp_relative_features held S_grasp in one frame only.
        cfg.task.grasp_relative_features = False
    meta = json.loads(meta_path.read_text())
    if "task" in cfg and "state" not in cfg.task:
        # Runs from before task.state: their state terms, in order, are those of their policy_meta.json.
        cfg.task.state = [entry.split("[")[0] for entry in meta["state_layout"]]
    return cfg, meta


# Robot keys that describe the robot, not a training choice: a run saved before one existed reads
# it from the robot's current conf/robot/<name>.yaml.
_LATER_ROBOT_KEYS = ("gripper_name", "planner", "base_max_lat_vel", "gripper_mimic_joints")


def _add_robot_keys(robot: DictConfig) -> None:
    missing = [key for key in _LATER_ROBOT_KEYS if key not in robot]
    if not missing:
        return
    path = conf_file("robot", robot.name)
    if not path.is_file():
        raise FileNotFoundError(f"the run config's robot {robot.name!r} lacks {missing} and {path} is missing; "
                                f"add them under robot: in its train_config.yaml")
    current = OmegaConf.load(path)
    for key in missing:
        robot[key] = current[key]


def build_actor(run: Path, checkpoint: dict, device: str = "cpu"):
    """The actor of the run in ``run`` with the checkpoint's weights, in eval mode on ``device``.

    Returns ``(actor, meta)``; ``actor(obs)`` gives the deterministic actions (B, A) of a TensorDict
    of the observation groups."""
    from rsl_rl.utils import resolve_callable
    from tensordict import TensorDict

    cfg, meta = load_run_config(run)
    runner = OmegaConf.to_container(cfg.train.runner, resolve=True)
    shapes = meta["observation_groups"]
    obs = TensorDict({k: torch.zeros((1, *v)) for k, v in shapes.items()}, batch_size=[1])
    actor_cfg = dict(runner["actor"])
    cls = resolve_callable(actor_cfg.pop("class_name"))
    num_actions = len(meta["action_layout"])
    actor = cls(obs, runner["obs_groups"], "actor", num_actions, **actor_cfg)
    actor.load_state_dict(checkpoint["actor_state_dict"])
    actor.eval()
    return actor.to(device), meta
