"""Throughput of the vectorized world: env-steps/s with and without the depth cameras.

    python tools/bench_env.py env.num_envs=4096 bench.steps=100 bench.out=DIR

One model is built; the same worlds are timed stepping physics only (cameras off) and with both
cameras rendered every policy step. Actions are uniform random, drawn before timing. Prints a
table and writes ``DIR/bench_env.json``.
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
from omegaconf import MISSING, DictConfig  # noqa: E402

from gamma_newton.config import check_section, register_configs  # noqa: E402
from gamma_newton.utils.runs import run_dir, synchronize  # noqa: E402

register_configs()


@dataclass
class BenchCfg:
    steps: int = MISSING
    """Timed policy steps per mode."""
    warmup: int = MISSING
    """Untimed steps before each mode (graph warm-up)."""
    out: str | None = None


@hydra.main(version_base=None, config_path="../conf", config_name="bench")
def main(cfg: DictConfig) -> None:
    check_section(cfg, "bench", BenchCfg)
    from gamma_newton.envs.mm_env import MobileManipEnv

    out = run_dir(cfg.bench.out)
    t0 = time.perf_counter()
    env = MobileManipEnv(cfg)
    synchronize(env.device)
    build_s = time.perf_counter() - t0
    print(f"built {env.num_envs} worlds on {env.device} in {build_s:.1f} s (incl. settling and any kernel compile)", flush=True)
    generator = torch.Generator().manual_seed(int(cfg.seed))
    steps = int(cfg.bench.steps)
    actions = (torch.rand((steps, env.num_envs, env.num_actions), generator=generator) * 2 - 1).to(env.device)
    results = {"num_envs": env.num_envs, "device": env.device, "solver": cfg.sim.solver, "scene": cfg.scene.name,
               "physics_hz": float(cfg.sim.physics_hz), "decimation": env.decimation, "build_s": build_s,
               "cuda_graph": bool(cfg.sim.cuda_graph), "image_hw": [env.cameras.height, env.cameras.width] if env.cameras else None,
               "gpu": torch.cuda.get_device_name() if env.device.startswith("cuda") else None, "runs": {}}
    modes = [("physics", False)] + ([("physics+cameras", True)] if env.cameras is not None else [])
    for name, render in modes:
        env.render_cameras = render
        for i in range(int(cfg.bench.warmup)):
            env.step(actions[i % steps])
        synchronize(env.device)
        start = time.perf_counter()
        for i in range(steps):
            env.step(actions[i])
        synchronize(env.device)
        wall = time.perf_counter() - start
        results["runs"][name] = {"steps": steps, "wall_s": wall, "env_steps_per_s": steps * env.num_envs / wall,
                                 "ms_per_step": 1e3 * wall / steps}
        print(f"{name:>16}: {steps * env.num_envs / wall:12.0f} env-steps/s  ({1e3 * wall / steps:.2f} ms per step)", flush=True)
    results["uses_cuda_graph"] = env.uses_cuda_graph
    results["nan_resets"] = env.nan_reset_count()
    results["finite"] = bool(torch.isfinite(env.joint_q).all().item())
    path = out / f"bench_env_{env.num_envs}.json"
    path.write_text(json.dumps(results, indent=2))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
