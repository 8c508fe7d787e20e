"""Time train.py's PPO update (rsl-rl's ``PPO.update``) at a run's observation shapes, under variants
of the training config, one after the other on the same device.

    python tools/bench_update.py                    # train.py's world count (4096 on CUDA)
    python tools/bench_update.py env.num_envs=4096 "+bench_update.variants.mb2=['train.runner.algorithm.num_mini_batches=2']" \
        bench_update.only=[tf32,mb2]
    python tools/bench_update.py device=cpu env.num_envs=4 train.runner.num_steps_per_env=3   # the CPU test

The update is the real one: the actor and critic of ``train.runner`` (GammaModel: PointNet on S_grasp,
CNN on depth, MLP), rsl-rl's rollout storage of ``env.num_envs x num_steps_per_env`` transitions,
``num_learning_epochs x num_mini_batches`` optimizer steps. Only the transitions are not the env's:
they are random observations of the shapes in ``bench_update.policy_meta`` (written by train.py
beside its checkpoints), stored through ``PPO.act`` and ``PPO.process_env_step`` as in collection,
because the update's cost depends on the shapes, not on the values. No simulator is built, so a
variant costs seconds. Prints a table; writes ``DIR/bench_update.json`` (card, worlds, per variant
seconds per update and per optimizer step, torch's peak memory, commit). A variant that fails is
reported with its error and the others still run. ``bench_update.profile=true`` adds each variant's
operator table from ``torch.profiler`` (``DIR/profile_<variant>.txt``). ``bench_update.count_flops``
(on) counts one eager update's matmul and convolution FLOPs per variant (a count of the model, the
same on every device) and reports the TFLOP/s its timed updates reach.
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import hydra  # noqa: E402
import yaml  # noqa: E402
from omegaconf import MISSING, DictConfig, OmegaConf, open_dict  # noqa: E402

from gamma_newton.config import check_section, register_configs  # noqa: E402

register_configs()


@dataclass
class BenchUpdateCfg:
    policy_meta: str = MISSING
    """policy_meta.json of a run (observation_groups, action_layout)."""
    warmup: int = MISSING
    """Untimed updates per variant."""
    iterations: int = MISSING
    """Timed updates per variant."""
    variants: dict[str, list[str]] = field(default_factory=dict)
    """name -> ``key=value`` overrides of this config (train.*, env.num_envs, ...); add one on the
    command line with ``+bench_update.variants.NAME=['k=v',...]``."""
    only: list[str] | None = None
    """Names of the variants to time, in this order (null = all)."""
    count_flops: bool = MISSING
    """Before a variant's timed updates, count one eager update's floating-point operations
    (``torch.utils.flop_counter``: matmuls and convolutions, forward and backward) and report them
    with the rate the timed updates reach (TFLOP/s), to compare with the card's peak."""
    profile: bool = MISSING
    """After a variant's timed updates, run one more under ``torch.profiler`` and write its operators'
    table, by self time on the device, to ``DIR/profile_<variant>.txt`` (the top ones also into the JSON)."""
    out: str | None = None
    """Folder of bench_update.json; null = the Hydra run folder."""


_ABSENT = object()


def _synchronize(device: str) -> None:
    import torch

    if device.startswith("cuda"):
        torch.cuda.synchronize(device)


class _Shapes:
    """What rsl-rl's ``PPO.construct_algorithm`` reads of an env: worlds, actions, the first observation."""

    def __init__(self, obs, num_actions: int) -> None:
        self.num_envs = obs.batch_size[0]
        self.num_actions = num_actions
        self._obs = obs

    def get_observations(self):
        return self._obs


def _random_obs(shapes: dict, n: int, device: str, generator):
    import torch
    from tensordict import TensorDict

    return TensorDict({k: torch.rand((n, *v), generator=generator, device=device) for k, v in shapes.items()},
                      batch_size=[n], device=device)


PROFILE_TOP_IN_JSON = 15
"""Operators of a profiled update listed in bench_update.json (the text table has them all)."""


def _profile_update(alg, collect, device: str, table_path: Path) -> list[dict]:
    """One collection plus update under ``torch.profiler``; writes the operator table sorted by self
    GPU kernel time (CPU time on a CPU) to ``table_path`` and returns the top operators of the
    update (name, calls, ms)."""
    import torch
    from torch.autograd import DeviceType
    from torch.profiler import ProfilerActivity, profile

    cuda = device.startswith("cuda")
    collect()
    _synchronize(device)
    activities = [ProfilerActivity.CPU] + ([ProfilerActivity.CUDA] if cuda else [])
    with profile(activities=activities) as prof:
        alg.update()
        _synchronize(device)
    sort_by = "self_cuda_time_total" if cuda else "self_cpu_time_total"
    averages = prof.key_averages()
    table_path.write_text(averages.table(sort_by=sort_by, row_limit=60, max_name_column_width=90))

    def self_us(event) -> float:
        return float(event.self_device_time_total) if cuda else float(event.self_cpu_time_total)

    # the operators as launched (aten ops, compiled kernels' launches); their device kernels are listed
    # again on their own in the table, and would count twice here
    launched = [e for e in averages if e.device_type == DeviceType.CPU]
    ranked = sorted(launched, key=self_us, reverse=True)[:PROFILE_TOP_IN_JSON]
    return [{"name": e.key, "calls": int(e.count), "self_ms": self_us(e) / 1e3} for e in ranked]


def _count_update_flops(alg, collect) -> dict:
    """Floating-point operations of one eager update (after one collection): the total and per operator."""
    from torch.utils.flop_counter import FlopCounterMode

    collect()
    with FlopCounterMode(display=False) as counter:
        alg.update()
    by_operator = {str(op): int(n) for op, n in counter.get_flop_counts().get("Global", {}).items()}
    return {"update_flops": int(counter.get_total_flops()),
            "update_flops_by_operator": dict(sorted(by_operator.items(), key=lambda kv: -kv[1]))}


def time_update(cfg: DictConfig, meta: dict, device: str, warmup: int, iterations: int,
                profile_path: Path | None = None, count_flops: bool = False) -> dict:
    """Seconds per PPO update (mean of ``iterations`` after ``warmup``) of ``cfg.train`` at ``meta``'s shapes;
    with ``profile_path``, also one profiled update (:func:`_profile_update`); with ``count_flops``, the
    operations of one eager update before them (:func:`_count_update_flops`) and the rate reached."""
    import torch
    from rsl_rl.algorithms import PPO

    from gamma_newton.rl.train import compile_encoders, dedupe_optimizer_params, set_backends

    set_backends(cfg.train)
    runner = OmegaConf.to_container(cfg.train.runner, resolve=True)
    runner.setdefault("multi_gpu", None)
    n, steps = int(cfg.env.num_envs), int(runner["num_steps_per_env"])
    shapes = {k: tuple(v) for k, v in meta["observation_groups"].items()}
    generator = torch.Generator(device=device).manual_seed(int(cfg.seed))
    torch.manual_seed(int(cfg.seed))
    obs = _random_obs(shapes, n, device, generator)
    with contextlib.redirect_stdout(io.StringIO()):  # rsl-rl prints both models
        alg = PPO.construct_algorithm(obs, _Shapes(obs, len(meta["action_layout"])), runner, device)
    dedupe_optimizer_params(alg.optimizer)

    def collect():
        alg.eval_mode()
        with torch.inference_mode():
            for _ in range(steps):
                o = _random_obs(shapes, n, device, generator)
                alg.act(o)
                rewards = torch.rand(n, generator=generator, device=device)
                dones = torch.rand(n, generator=generator, device=device) < 0.02
                alg.process_env_step(o, rewards, dones, {})
            alg.compute_returns(o)
        alg.train_mode()

    flops = None
    if count_flops:  # eager, before any compile: the count is of the model, not of a compiled kernel
        try:
            flops = _count_update_flops(alg, collect)
        except Exception as error:  # noqa: BLE001 - e.g. out of memory in the eager update: still time it
            flops = {"update_flops_error": f"{type(error).__name__}: {error}"}
            alg.storage.clear()  # the failed update left its transitions; the timed ones collect afresh
            if device.startswith("cuda"):
                torch.cuda.empty_cache()
    compiled = 0
    if cfg.train.compile_encoders and device.startswith("cuda"):  # as train.py: CUDA only
        # Every variant's encoders share one code object and so one compile cache, whose entry limit
        # (8) a run of variants would pass, silently falling back to eager: each variant starts afresh,
        # and a fallback fails the variant instead.
        torch._dynamo.reset()
        torch._dynamo.config.fail_on_recompile_limit_hit = True
        compiled = compile_encoders(alg)
    if device.startswith("cuda"):
        torch.cuda.reset_peak_memory_stats(device)

    times = []
    for i in range(warmup + iterations):
        collect()
        _synchronize(device)
        t0 = time.perf_counter()
        alg.update()
        _synchronize(device)
        if i >= warmup:
            times.append(time.perf_counter() - t0)
    algorithm = runner["algorithm"]
    optimizer_steps = int(algorithm["num_learning_epochs"]) * int(algorithm["num_mini_batches"])
    update_s = sum(times) / len(times)
    peak_gib = torch.cuda.max_memory_allocated(device) / 2**30 if device.startswith("cuda") else None
    top_ops = _profile_update(alg, collect, device, profile_path) if profile_path is not None else None
    return {"update_s": update_s, "optimizer_step_ms": 1e3 * update_s / optimizer_steps,
            "optimizer_steps": optimizer_steps, "samples": n * steps,
            "mini_batch": n * steps // int(algorithm["num_mini_batches"]),
            "tf32": bool(cfg.train.tf32), "cudnn_benchmark": bool(cfg.train.cudnn_benchmark), "mixed_precision": bool(algorithm.get("use_mixed_precision", False)),
            "compile_encoders": compiled > 0, "torch_peak_gib": peak_gib,
            **({**flops, "achieved_tflops": flops["update_flops"] / update_s / 1e12} if flops and "update_flops" in flops
               else flops or {}),
            **({"profile_top": top_ops} if top_ops is not None else {})}


@hydra.main(version_base=None, config_path="../conf", config_name="bench_update")
def main(cfg: DictConfig) -> None:
    import torch

    from gamma_newton.utils.git import commit_id
    from gamma_newton.utils.runs import resolve_device, run_dir, select_variants

    check_section(cfg, "bench_update", BenchUpdateCfg)
    bench = cfg.bench_update
    if int(bench.iterations) < 1 or int(bench.warmup) < 0:
        raise ValueError(f"bench_update: iterations >= 1 and warmup >= 0 needed, got {bench.iterations}, {bench.warmup}")
    names = select_variants("bench_update", bench.variants, bench.only, "+bench_update.variants.NAME=['k=v',...]")
    meta_path = Path(hydra.utils.to_absolute_path(str(bench.policy_meta)))
    if not meta_path.is_file():
        raise FileNotFoundError(f"bench_update.policy_meta={bench.policy_meta}: no such file (train.py writes "
                                f"policy_meta.json beside its checkpoints)")
    meta = json.loads(meta_path.read_text())
    device = resolve_device(str(cfg.device))
    if cfg.env.num_envs is None:  # train.py's own default: 4 worlds on CPU, 4096 on CUDA
        from gamma_newton.envs.mm_env import resolve_num_envs

        cfg.env.num_envs = resolve_num_envs(cfg, device)
    out = run_dir(bench.out)
    results = {}
    for name in names:
        overrides = bench.variants[name]
        variant = copy.deepcopy(cfg)
        for override in overrides:
            key, _, value = str(override).partition("=")
            key = key.strip()
            # train.runner is rsl-rl's own dict (it rejects an unknown key); elsewhere the key must exist
            if not key.startswith("train.runner.") and OmegaConf.select(cfg, key, default=_ABSENT) is _ABSENT:
                raise ValueError(f"bench_update.variants.{name}: {key} is not a config key (check it against conf/)")
            with open_dict(variant):
                OmegaConf.update(variant, key, yaml.safe_load(value) if value.strip() else None, force_add=True)
        profile_path = out / f"profile_{name}.txt" if bench.profile else None
        try:
            results[name] = time_update(variant, meta, device, int(bench.warmup), int(bench.iterations), profile_path,
                                        count_flops=bool(bench.count_flops))
        except Exception as error:  # one variant's failure (e.g. no compiler for torch.compile) leaves the others timed
            results[name] = {"error": f"{type(error).__name__}: {error}"}
            print(f"{name:>20} | failed: {results[name]['error']}", flush=True)
            continue
        r = results[name]
        print(f"{name:>20} | {r['update_s']:7.3f} s per update | {r['optimizer_step_ms']:7.1f} ms per optimizer step "
              f"({r['optimizer_steps']} of {r['mini_batch']} samples)"
              + (f" | peak {r['torch_peak_gib']:.1f} GiB" if r["torch_peak_gib"] is not None else "")
              + (f" | {r['update_flops'] / 1e12:.2f} TFLOP, {r['achieved_tflops']:.1f} TFLOP/s" if "update_flops" in r else ""),
              flush=True)
    card = torch.cuda.get_device_name(device) if device.startswith("cuda") else "cpu"
    (out / "bench_update.json").write_text(json.dumps({"card": card, "num_envs": int(cfg.env.num_envs),
                                                        "num_steps_per_env": int(cfg.train.runner.num_steps_per_env),
                                                        "commit": commit_id(), "variants": results}, indent=1))
    print(f"wrote {out / 'bench_update.json'}", flush=True)
    if all("error" in r for r in results.values()):
        raise SystemExit("bench_update: every variant failed (their errors are above and in bench_update.json)")


if __name__ == "__main__":
    main()
