"""Record the deployment runtime's per-frame inputs of simulated episodes (``gamma_newton.deploy``).

    python tools/record.py checkpoint=checkpoints/b1z1/gamma/model_961.pt episodes=non_cluttered record.num_episodes=4
    python tools/record.py checkpoint=... record.num_episodes=2 record.model=policy.onnx record.out=rec.npz

Plays the first ``record.num_episodes`` episodes of the stored set ``episodes`` (one world each) with the
checkpoint's actor (or the exported ONNX actor ``record.model``, so that a replay compares the
observation pipeline alone) until each episode ends or ``record.max_steps``, and writes per frame the
depth images, camera poses, joint states, base velocity, p_goal, timestamps, the fused sampling seed
and the simulator policy's actions to one ``.npz`` (format: ``gamma_newton/deploy/recording.py``).
Replay it with ``tools/replay.py``.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from dataclasses import dataclass  # noqa: E402

import hydra  # noqa: E402
import torch  # noqa: E402
from omegaconf import DictConfig, OmegaConf, open_dict  # noqa: E402

from gamma_newton.config import check_section, register_configs  # noqa: E402

register_configs()


@dataclass
class RecordCfg:
    """``tools/record.py``: simulated episodes as the deployment runtime's inputs."""

    num_episodes: int = 2
    """How many episodes of the set ``episodes`` to record, from its first (one world each)."""
    max_steps: int = 200
    """Stop recording after this many policy steps, ended or not."""
    model: str | None = None
    """An exported ONNX actor that drives the simulator (null: the checkpoint's torch actor)."""
    out: str | None = None
    """The .npz file (null: recording.npz in the Hydra run folder)."""


@hydra.main(version_base=None, config_path="../conf", config_name="record")
def main(cfg: DictConfig) -> None:
    from gamma_newton.deploy.policy_file import OnnxActor
    from gamma_newton.deploy.recording import record_env, save_recording
    from gamma_newton.envs.gamma_env import GammaEnv
    from gamma_newton.eval.episodes import load_episode_set
    from gamma_newton.eval.policies import load_policy_checkpoint, task_config
    from gamma_newton.rl.policy import build_actor, load_run_config
    from gamma_newton.utils.runs import run_dir

    check_section(cfg, "record", RecordCfg)
    count, settings = int(cfg.record.num_episodes), cfg.record
    if count < 1 or int(settings.max_steps) < 1:
        raise ValueError(f"record.num_episodes={count} and record.max_steps={settings.max_steps} must be >= 1")
    run = Path(cfg.checkpoint).parent
    checkpoint = load_policy_checkpoint(cfg.checkpoint)
    _, meta = load_run_config(run)
    env_cfg = task_config(cfg, cfg.checkpoint, None)
    episode_set = load_episode_set(env_cfg.robot.name, cfg.episodes)
    scenes, episodes, _ = episode_set.subset(count, one_world_per_episode=True)
    with open_dict(env_cfg):
        env_cfg.scene = OmegaConf.merge(env_cfg.scene, episode_set.meta["scene"])
    env = GammaEnv(env_cfg, episodes=(scenes, episodes))
    if settings.model:
        ranks = {name: len(shape) for name, shape in meta["observation_groups"].items()}
        actor = OnnxActor(Path(settings.model), list(meta["actor_groups"]), ranks)
        # One world at a time: the runtime runs the actor at batch 1, and a batch's matrix products
        # may round differently.
        policy = lambda obs: torch.cat([actor(obs[w:w + 1]) for w in range(obs.batch_size[0])])  # noqa: E731
    else:
        torch_actor, _ = build_actor(run, checkpoint, env.device)
        policy = torch_actor
    arrays = record_env(env, policy, int(settings.max_steps))
    out = Path(settings.out) if settings.out else run_dir(None) / "recording.npz"
    record_meta = {"checkpoint": str(cfg.checkpoint), "model": settings.model, "episode_set": cfg.episodes,
                   "grasp_every": env.grasp_every, "perception_phase": 1, "policy_meta": meta,
                   "device": str(env.device)}
    save_recording(out, arrays, record_meta)
    lengths = ", ".join(str(int((arrays["world"] == w).sum())) for w in range(count))
    driver = f"ONNX {settings.model}" if settings.model else "the torch actor"
    print(f"wrote {out}: {len(arrays['world'])} frames of {count} episodes ({lengths} frames each), driven by {driver}")


if __name__ == "__main__":
    main()
