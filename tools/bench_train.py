"""Throughput of one GAMMA training iteration (collection + PPO update) and of each phase of it.

    python tools/bench_train.py robot=b1z1 reward=o2g env.num_envs=4096 bench_train.iterations=5
    python tools/bench_train.py device=cpu env.num_envs=2 bench_train.iterations=1 bench_train.warmup=1   # the CPU test
    python tools/bench_train.py env.num_envs=4096 bench_train.compare_capture=true   # eager, then sim.capture_step

The real path: rsl-rl's ``OnPolicyRunner.learn`` on the GAMMA env of ``train.py`` (same config
groups and overrides). ``bench_train.warmup`` untimed iterations (kernel compiles, CUDA-graph capture),
``bench_train.iterations`` timed as rsl-rl times them, then ``bench_train.phase_iterations`` with the env's phase
timer on (each phase synchronised: device time plus launch overhead). Prints a table and writes
``DIR/bench_train.json``: card, worlds, env-steps/s of collection alone and of collection + update,
simulated seconds per second, ms per env step of each phase (physics, cameras, perception, fusion,
D_gg, rewards, metrics, resets, observations, the policy's forward pass; and two parts of the rewards
phase, also counted in it: ``rewards.ground_truth`` and ``rewards.contacts``) and of the PPO update per
iteration, GPU memory, commit.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import hydra  # noqa: E402
from omegaconf import MISSING, DictConfig  # noqa: E402

from gamma_newton.config import check_section, register_configs  # noqa: E402

register_configs()


@dataclass
class BenchTrainCfg:
    warmup: int = MISSING
    """Untimed iterations first (kernel compiles, CUDA-graph capture)."""
    iterations: int = MISSING
    """Timed iterations (throughput)."""
    phase_iterations: int = MISSING
    """Iterations with the phase timer on (breakdown); 0 = none."""
    out: str | None = None
    """Folder of bench_train.json; null = the Hydra run folder."""
    compare_capture: bool = False
    """CUDA: after the eager measurement, turn ``sim.capture_step`` on in the same env and time the
    same iterations again (``captured`` in the JSON): before and after on one card, in one process."""


@hydra.main(version_base=None, config_path="../conf", config_name="bench_train")
def main(cfg: DictConfig) -> None:
    import torch

    from gamma_newton.envs.gamma_env import GammaEnv
    from gamma_newton.rl.bench import bench_training
    from gamma_newton.rl.train import make_runner
    from gamma_newton.utils.git import commit_id
    from gamma_newton.utils.runs import resolve_device, run_dir

    check_section(cfg, "bench_train", BenchTrainCfg)
    bench = cfg.bench_train
    if bench.compare_capture and (not resolve_device(str(cfg.device)).startswith("cuda") or bool(cfg.sim.capture_step)):
        raise SystemExit("bench_train.compare_capture=true times eager steps, then captured ones (sim.capture_step) "
                         f"on one env: it needs device=cuda:N and sim.capture_step=false; got device={cfg.device}, "
                         f"sim.capture_step={cfg.sim.capture_step}")
    commit = commit_id()
    out = run_dir(bench.out)
    torch.manual_seed(int(cfg.seed))
    t0 = time.perf_counter()
    env = GammaEnv(cfg)
    runner = make_runner(cfg, env, None)
    build_s = time.perf_counter() - t0
    print(f"built {env.num_envs} worlds on {env.device} in {build_s:.1f} s; reward={cfg.reward.name}", flush=True)
    result = bench_training(runner, env, warmup=int(bench.warmup), iterations=int(bench.iterations),
                            phase_iterations=int(bench.phase_iterations))
    if bench.compare_capture:
        env.enable_step_capture()
        # Two untimed iterations at least: each step kind runs once more eagerly, then is recorded.
        captured = bench_training(runner, env, warmup=max(2, int(bench.warmup)), iterations=int(bench.iterations),
                                  phase_iterations=0)
        result["captured"] = {k: captured[k] for k in ("wall_s", "collect_s_per_iteration", "update_s_per_iteration",
                                                       "env_steps_per_s_collection", "env_steps_per_s",
                                                       "simulated_s_per_s", "uses_step_graph", "gpu_memory")}
    result.update({"build_s": build_s, "commit": commit, "reward": cfg.reward.name, "fusion": bool(cfg.fusion.enabled),
                   "scene": cfg.scene.name, "image_hw": [env.sim.cameras.height, env.sim.cameras.width]})
    (out / "bench_train.json").write_text(json.dumps(result, indent=1))
    print(f"{'phase':>20} | {'ms / step':>9} | {'env-steps/s':>12}")
    for name, ms in result["phase_ms_per_step"].items():
        if name != "ppo_update":
            print(f"{name:>20} | {ms:9.3f} | {result['phase_env_steps_per_s'].get(name, float('nan')):12.0f}")
    if "ppo_update" in result["phase_ms_per_step"]:
        print(f"{'PPO update':>20} | {result['phase_ms_per_step']['ppo_update']:9.1f} ms per iteration")
    print(f"collection {result['env_steps_per_s_collection']:.0f} env-steps/s; collection + update "
          f"{result['env_steps_per_s']:.0f} env-steps/s ({result['collect_s_per_iteration']:.2f} s + "
          f"{result['update_s_per_iteration']:.2f} s per iteration of {result['steps_per_iteration']} env-steps); "
          f"{result['simulated_s_per_s']:.0f} simulated s per s; wrote {out / 'bench_train.json'}", flush=True)
    if "captured" in result:
        c = result["captured"]
        print(f"captured step (sim.capture_step, replayed: {c['uses_step_graph']}): collection "
              f"{c['env_steps_per_s_collection']:.0f} env-steps/s ({c['env_steps_per_s_collection'] / result['env_steps_per_s_collection']:.2f}x); "
              f"collection + update {c['env_steps_per_s']:.0f} env-steps/s ({c['env_steps_per_s'] / result['env_steps_per_s']:.2f}x)",
              flush=True)


if __name__ == "__main__":
    main()
