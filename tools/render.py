"""Figures and a video of one evaluation episode.

    python tools/render.py checkpoint=outputs/.../model_1499.pt render.compare=outputs/reach/.../model_1499.pt
    python tools/render.py policy=oracle episodes=non_cluttered render.episode=3 render.out=docs/images

Plays episode ``render.episode`` of the set in one world with each policy (the main one, and
``render.compare`` if given) and writes to ``render.out``:

- ``fused_grasps_dgg.png``: the number of valid fused grasps and D_gg (paper, Eq. 6) over the
  episode, one line per policy (the paper's Fig. 5 compares GAMMA with ReachMM this way);
- ``rollout.gif``: the main policy's rollout: head and gripper depth beside the fused grasps
  coloured by score, with the gripper and the target (``render.frame_every`` steps per frame).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import hydra  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from omegaconf import MISSING, DictConfig, OmegaConf, open_dict  # noqa: E402

from gamma_newton.config import check_section, register_configs  # noqa: E402

register_configs()


@dataclass
class RenderCfg:
    """``tools/render.py``: figures and a video of one evaluation episode."""

    episode: int = MISSING
    """Episode index in the set."""
    compare: str | None = None
    """A second checkpoint (e.g. ReachMM) drawn beside the main policy in the figure."""
    out: str | None = None
    max_steps: int = MISSING
    """Stop the episode after this many policy steps."""
    frame_every: int = MISSING
    """Policy steps per video frame."""
    fps: int = MISSING


def record_episode(cfg: DictConfig, checkpoint: str | None, policy_name: str | None, frames: bool) -> dict:
    """Play one episode of the set with one policy; per-step series (and frames) on the host."""
    from gamma_newton.envs.gamma_env import GammaEnv
    from gamma_newton.eval.episodes import load_episode_set
    from gamma_newton.eval.policies import load_policy_checkpoint, make_policy, task_config

    cfg = task_config(cfg, checkpoint, policy_name)
    data = load_policy_checkpoint(checkpoint)
    episode_set = load_episode_set(cfg.robot.name, cfg.episodes)
    index = int(cfg.render.episode)
    if not 0 <= index < len(episode_set):
        raise ValueError(f"render.episode={index}: the {episode_set.name} set has episodes 0..{len(episode_set) - 1}")
    scene, round_ = index % episode_set.num_scenes, index // episode_set.num_scenes
    with open_dict(cfg):
        cfg.scene = OmegaConf.merge(cfg.scene, episode_set.meta["scene"])
    env = GammaEnv(cfg, episodes=([episode_set.scenes[scene]], [[episode_set.episodes[scene][round_]]]))
    policy, method = make_policy(cfg, env, data)
    if hasattr(policy, "reset"):
        policy.reset(torch.ones(1, dtype=torch.bool, device=env.device))
    series = {k: [] for k in ("valid_fused", "dgg", "ee_distance", "frames")}
    obs = env.get_observations()
    target_slot = int(env.sim.target_slot[0])
    end = {}
    with torch.inference_mode():
        for _ in range(int(cfg.render.max_steps)):
            obs, _, _, extras = env.step(policy(obs, env))
            end = {k: float(v[0]) for k, v in extras["episode_end"].items()}
            series["valid_fused"].append(int(env.fusion.num_valid[0]))
            dgg = float(env.prev_gripper_distance[0])
            series["dgg"].append(dgg if math.isfinite(dgg) else float("nan"))
            series["ee_distance"].append(float(env.prev_ee_distance[0]))
            if frames and len(series["valid_fused"]) % int(cfg.render.frame_every) == 0:
                f = env.fusion
                keep = (f.score[0] > 0).cpu().numpy()
                # Copies: on the CPU device .cpu().numpy() alone would alias the live buffers.
                series["frames"].append({
                    "depth": env.sim.depth[:, 0].cpu().numpy().copy(), "cameras": list(env.sim.cameras.names),
                    "grasps": f.position[0].cpu().numpy()[keep], "scores": f.score[0].cpu().numpy()[keep],
                    "valid": (f.valid[0] > 0).cpu().numpy()[keep], "gripper": env.gripper.pose[0, :3].cpu().numpy().copy(),
                    "target": env.sim.object_poses()[0, target_slot, :3].cpu().numpy().copy(),
                    "step": len(series["valid_fused"]), "lifting": bool(env.lift is not None and env.lift.step[0] > 0),
                })
            if end.get("done"):
                break
    series.update(method=method, dt=env.sim.step_dt, end=end,
                  target=episode_set.scenes[scene].object_names[target_slot], set=episode_set.name, episode=index)
    return series


def plot_series(path: Path, runs: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
    for run in runs:
        t = np.arange(1, len(run["valid_fused"]) + 1) * run["dt"]
        a.plot(t, run["valid_fused"], label=run["method"])
        b.plot(t, run["dgg"], label=run["method"])
    a.set(ylabel="valid fused grasps", title=f"{runs[0]['set']} episode {runs[0]['episode']} ({runs[0]['target']})")
    # D_gg weighs distances by exp(-score) of summed fused scores: it spans decades, hence log.
    b.set(ylabel="D_gg (Eq. 6, log scale)", xlabel="time [s]", yscale="log")
    for ax in (a, b):
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_video(path: Path, run: dict, fps: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter

    frames = run["frames"]
    if not frames:
        raise ValueError("no frames recorded: raise render.max_steps or lower render.frame_every")
    fig = plt.figure(figsize=(11, 3.8))
    axes = [fig.add_subplot(1, 3, 1), fig.add_subplot(1, 3, 2), fig.add_subplot(1, 3, 3, projection="3d")]
    centre = frames[0]["target"]
    vmax = max(float(np.nanmax(f["depth"])) for f in frames) or 1.0
    all_scores = np.concatenate([f["scores"][f["valid"]] for f in frames] + [np.ones(1)])
    norm = matplotlib.colors.LogNorm(vmin=max(float(all_scores.min()), 1e-3), vmax=max(float(all_scores.max()), 2e-3))

    def draw(k):
        f = frames[k]
        for ax in axes:
            ax.clear()
        for ax, image, name in zip(axes[:2], f["depth"], f["cameras"]):
            ax.imshow(np.where(image > 0, image, np.nan), cmap="magma_r", vmin=0.0, vmax=vmax)
            ax.set(title=f"{name} depth", xticks=[], yticks=[])
        ax = axes[2]
        g = f["grasps"]
        if len(g):
            ax.scatter(*g[~f["valid"]].T, s=4, c="0.7", label="not verified")
            ax.scatter(*g[f["valid"]].T, s=10, c=f["scores"][f["valid"]], cmap="viridis", norm=norm, label="fused (score)")
        ax.scatter(*f["gripper"], s=40, c="red", marker="x", label="gripper")
        ax.scatter(*f["target"], s=60, c="orange", marker="*", label="target")
        half = 0.35
        ax.set(xlim=(centre[0] - half, centre[0] + half), ylim=(centre[1] - half, centre[1] + half),
               zlim=(centre[2] - half, centre[2] + half), title=f"t = {f['step'] * run['dt']:.1f} s"
               + (" (lift test)" if f["lifting"] else ""))
        ax.legend(loc="upper left", fontsize=6)
        fig.suptitle(f"{run['method']}: {run['set']} episode {run['episode']} ({run['target']})")

    animation = FuncAnimation(fig, draw, frames=len(frames))
    animation.save(path, writer=PillowWriter(fps=fps))
    plt.close(fig)


@hydra.main(version_base=None, config_path="../conf", config_name="render")
def main(cfg: DictConfig) -> None:
    from gamma_newton.utils.runs import run_dir

    check_section(cfg, "render", RenderCfg)
    out = run_dir(cfg.render.out)
    runs = [record_episode(cfg, cfg.checkpoint, cfg.policy, frames=True)]
    if cfg.render.compare:
        runs.append(record_episode(cfg, cfg.render.compare, None, frames=False))
    plot_series(out / "fused_grasps_dgg.png", runs)
    write_video(out / "rollout.gif", runs[0], int(cfg.render.fps))
    for run in runs:
        e = run["end"]
        print(f"{run['method']}: {len(run['valid_fused'])} steps, max valid fused {max(run['valid_fused'])}, "
              f"GazeSR {e.get('gaze_sr', 0):.0f} GraspSR {e.get('grasp_sr', 0):.0f} LiftSR {e.get('lift_sr', 0):.0f}")
    print(f"wrote {out / 'fused_grasps_dgg.png'} and {out / 'rollout.gif'} ({len(runs[0]['frames'])} frames)")


if __name__ == "__main__":
    main()
