"""Time training iterations of the real path (rsl-rl's ``OnPolicyRunner.learn`` on the GAMMA env)
and the phases of one, for ``tools/bench_train.py``.

Throughput comes from whole iterations timed as rsl-rl times them (collection, then the PPO
update), with no extra synchronisation on the step path. The phase breakdown comes from separate
iterations with the env's :class:`~gamma_newton.utils.timing.PhaseTimer` on: each phase then waits
for the device at its ends, so the phases are device time plus launch overhead, and their sum can
exceed the unsynchronised collection time.
"""

from __future__ import annotations

import time

import torch

from gamma_newton.utils.runs import synchronize

__all__ = ["ENV_PHASES", "ENV_SUBPHASES", "bench_training"]

ENV_PHASES = ("physics", "cameras", "perception", "fusion", "d_gg", "rewards", "metrics", "resets", "observations")
"""The env-step phases timed (``perception``: RoI + grasp prediction and ``fusion``: insert +
cluster pass run every ``grasp_every`` steps; their per-step figure averages over all steps)."""
ENV_SUBPHASES = ("rewards.ground_truth", "rewards.contacts")
"""Parts of a phase, timed inside it (``rewards.ground_truth``: GraspSR's match of the calling worlds'
grippers with their targets' ground truth; ``rewards.contacts``: the contact sensor and the robot's
contact force): their time is also in their phase's."""


def _gpu_memory(device: str) -> dict | None:
    if not device.startswith("cuda"):
        return None
    free, total = torch.cuda.mem_get_info(device)
    return {"torch_max_allocated_gib": torch.cuda.max_memory_allocated(device) / 2**30,
            "device_used_gib": (total - free) / 2**30, "device_total_gib": total / 2**30}


def bench_training(runner, env, *, warmup: int, iterations: int, phase_iterations: int = 1) -> dict:
    """Run ``warmup`` untimed iterations, ``iterations`` timed ones and ``phase_iterations`` with the
    phase timer on; returns the figures (see ``tools/bench_train.py``). ``runner`` is an
    ``OnPolicyRunner`` on ``env`` (a GammaEnv) built without a log folder."""
    if warmup < 0 or iterations < 1 or phase_iterations < 0:
        raise ValueError(f"bench: warmup >= 0, iterations >= 1 and phase_iterations >= 0 needed; got "
                         f"{warmup}, {iterations}, {phase_iterations}")
    logger = runner.logger
    records: list[dict] = []

    def log(**kw):  # rsl-rl's own collection / update times, without its printout
        records.append({"collect_s": float(kw["collect_time"]), "update_s": float(kw["learn_time"])})
        logger.ep_extras.clear()

    original_log = logger.log
    logger.log = log
    timer = env.sim.timer
    act = runner.alg.act

    def timed_act(obs):
        with timer.phase("policy"):
            return act(obs)

    runner.alg.act = timed_act
    try:
        return _bench(runner, env, records, warmup, iterations, phase_iterations)
    finally:  # a second call on the same runner wraps the originals again, not these
        runner.alg.act, logger.log = act, original_log


def _bench(runner, env, records: list[dict], warmup: int, iterations: int, phase_iterations: int) -> dict:
    device, timer = env.device, env.sim.timer
    steps_per_iteration = int(runner.cfg["num_steps_per_env"]) * env.num_envs

    if warmup:
        runner.learn(warmup)  # kernel compiles, CUDA-graph capture, allocator warm-up
    synchronize(device)
    if device.startswith("cuda"):
        torch.cuda.reset_peak_memory_stats(device)
    records.clear()
    start = time.perf_counter()
    runner.learn(iterations)
    synchronize(device)
    wall = time.perf_counter() - start
    timed = list(records)

    phases: dict[str, float] = {}
    calls: dict[str, int] = {}
    if phase_iterations:
        records.clear()
        timer.reset()
        timer.enabled = True
        try:
            runner.learn(phase_iterations)
        finally:
            timer.enabled = False
        env_steps = phase_iterations * int(runner.cfg["num_steps_per_env"])
        for name in (*ENV_PHASES, "policy", *ENV_SUBPHASES):
            if name in timer.seconds:
                phases[name] = 1e3 * timer.seconds[name] / env_steps  # ms per env step (all worlds)
                calls[name] = timer.calls[name]
        phases["ppo_update"] = 1e3 * sum(r["update_s"] for r in records) / phase_iterations  # ms per iteration

    collect = sum(r["collect_s"] for r in timed)
    update = sum(r["update_s"] for r in timed)
    n_steps = steps_per_iteration * iterations
    algorithm = runner.cfg["algorithm"]
    return {
        "num_envs": env.num_envs,
        "device": device,
        "gpu": torch.cuda.get_device_name(device) if device.startswith("cuda") else None,
        "steps_per_iteration": steps_per_iteration,
        "num_steps_per_env": int(runner.cfg["num_steps_per_env"]),
        "num_learning_epochs": int(algorithm["num_learning_epochs"]),
        "num_mini_batches": int(algorithm["num_mini_batches"]),
        "policy_hz": 1.0 / env.sim.step_dt,
        "grasp_every": int(env.grasp_every),
        "iterations": iterations,
        "wall_s": wall,
        "collect_s_per_iteration": collect / iterations,
        "update_s_per_iteration": update / iterations,
        "env_steps_per_s_collection": n_steps / max(collect, 1e-9),
        "env_steps_per_s": n_steps / max(collect + update, 1e-9),
        "simulated_s_per_s": n_steps * env.sim.step_dt / max(collect + update, 1e-9),
        "phase_ms_per_step": phases,
        "phase_calls": calls,
        "phase_env_steps_per_s": {k: env.num_envs / (v / 1e3) for k, v in phases.items() if k != "ppo_update" and v > 0},
        "uses_cuda_graph": bool(env.sim.uses_cuda_graph),
        "uses_step_graph": bool(env.uses_step_graph),  # sim.capture_step: the timed iterations replayed whole steps
        "gpu_memory": _gpu_memory(device),
    }
