"""Random actions through the vectorized world; writes a summary and depth images.

    python tools/rollout.py robot=b1z1 env.num_envs=4 rollout.steps=50 rollout.out=DIR

Writes ``DIR/summary.json`` (num_envs, steps, wall_s, env_steps_per_s, nan_resets, images, ...)
and ``DIR/depth_<camera>_w<world>_s<step>.png`` for the first ``rollout.image_worlds`` worlds.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import hydra  # noqa: E402
import torch  # noqa: E402
from omegaconf import MISSING, DictConfig, OmegaConf  # noqa: E402
from tqdm import tqdm  # noqa: E402

from gamma_newton.config import check_section, register_configs  # noqa: E402
from gamma_newton.utils.images import save_depth_png  # noqa: E402
from gamma_newton.utils.runs import run_dir, synchronize  # noqa: E402

register_configs()


@dataclass
class RolloutCfg:
    steps: int = MISSING
    """Policy steps of random actions."""
    out: str | None = None
    """Output folder; null uses the Hydra run folder."""
    image_worlds: int = MISSING
    """Worlds whose gripper and head depth are written as PNG."""
    image_every: int = MISSING
    """Write images every this many steps (and at the last one)."""
    policy: str = MISSING
    """``random`` (uniform actions) or ``approach`` (scripted: face and drive up to the target)."""
    image_max_depth: float = MISSING
    """Depth drawn as the far end of the colour ramp in PNGs [m] (capped at each sensor's range)."""


@hydra.main(version_base=None, config_path="../conf", config_name="rollout")
def main(cfg: DictConfig) -> None:
    check_section(cfg, "rollout", RolloutCfg)
    from gamma_newton.envs.mm_env import MobileManipEnv

    out = run_dir(cfg.rollout.out)
    build_start = time.perf_counter()
    env = MobileManipEnv(cfg)
    build_s = time.perf_counter() - build_start
    print(f"built {env.num_envs} worlds on {env.device} in {build_s:.1f} s "
          f"({env.model.body_count} bodies, {env.model.shape_count} shapes, cameras: "
          f"{env.cameras.names if env.cameras else 'off'})")

    generator = torch.Generator(device="cpu").manual_seed(int(cfg.seed))
    # Draw every action up front so the timed loop measures the simulator, not the RNG.
    actions = (torch.rand((cfg.rollout.steps, env.num_envs, env.num_actions), generator=generator) * 2 - 1).to(env.device)
    images: list[str] = []

    def snapshot(step: int) -> None:
        if env.cameras is None:
            return
        depth = env.depth.cpu().numpy()
        for c, name in enumerate(env.cameras.names):
            for w in range(min(cfg.rollout.image_worlds, env.num_envs)):
                path = out / f"depth_{name}_w{w}_s{step:04d}.png"
                shown = min(float(cfg.robot.cameras[name].max_range), float(cfg.rollout.image_max_depth))
                save_depth_png(depth[c, w], path, max_range=shown)
                images.append(str(path))

    if cfg.rollout.policy == "approach":
        from gamma_newton.envs.scripted import approach_actions

        next_actions = lambda step: approach_actions(env)  # noqa: E731
    elif cfg.rollout.policy == "random":
        next_actions = lambda step: actions[step]  # noqa: E731
    else:
        raise ValueError(f"unknown rollout.policy {cfg.rollout.policy!r}; available: random, approach")
    # One untimed step absorbs first-call costs (kernel loads, graph warm-up).
    env.step(next_actions(0))
    synchronize(env.device)
    start = time.perf_counter()
    timed = 0
    with tqdm(total=cfg.rollout.steps - 1, unit="step", desc="rollout", mininterval=1.0) as bar:
        for step in range(1, cfg.rollout.steps):
            env.step(next_actions(step))
            timed += 1
            if step % cfg.rollout.image_every == 0 or step == cfg.rollout.steps - 1:
                synchronize(env.device)
                pause = time.perf_counter()
                snapshot(step)
                start += time.perf_counter() - pause  # image writing is not simulator time
            bar.update(1)
            bar.set_postfix(env_steps_per_s=f"{timed * env.num_envs / max(time.perf_counter() - start, 1e-9):.0f}", refresh=False)
    synchronize(env.device)
    wall = time.perf_counter() - start
    finite = bool(torch.isfinite(env.joint_q).all().item() and torch.isfinite(env.body_q).all().item())
    summary = {
        "num_envs": env.num_envs,
        "steps": int(cfg.rollout.steps),
        "timed_steps": timed,
        "wall_s": wall,
        "env_steps_per_s": timed * env.num_envs / wall if wall > 0 else 0.0,
        "physics_hz": float(cfg.sim.physics_hz),
        "decimation": env.decimation,
        "cameras": env.cameras.names if env.cameras else [],
        "image_size": [env.cameras.height, env.cameras.width] if env.cameras else None,
        "nan_resets": env.nan_reset_count(),
        "state_finite": finite,
        "device": env.device,
        "solver": cfg.sim.solver,
        "scene": cfg.scene.name,
        "policy": cfg.rollout.policy,
        "build_s": build_s,
        "images": images,
        "config": OmegaConf.to_container(cfg, resolve=True),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(f"{summary['env_steps_per_s']:.1f} env-steps/s over {timed} steps x {env.num_envs} worlds; "
          f"nan_resets={summary['nan_resets']}; wrote {out / 'summary.json'} and {len(images)} images")


if __name__ == "__main__":
    main()
