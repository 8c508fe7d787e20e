"""Timing of the online grasp fusion module on synthetic grasp streams.

    python tools/bench_fusion.py num_envs=4096 grasps_per_env=64 device=cuda out=DIR

Every world gets ``grasps_per_env`` new grasps per insert, drawn like a predictor's output: around
a handful of true grasps near the target (position noise 1.2 cm, rotation noise 20 deg) plus 20 %
outliers in the RoI and empty slots. Episodes restart (all worlds reset) every 20 inserts, the
paper's prediction rate over a 20 s episode. Times ``insert`` (merge/add), the cluster pass,
``sample`` (128 per world) and D_gg separately, each synchronised, and the insert with its cluster
pass back to back over the same steps, synchronised once (``profile=true`` also times each
stage of the insert and of the cluster pass); prints them and writes
``DIR/bench_fusion.json`` with the ms per call, bytes per world and the table occupancy, and on
CUDA each kernel's registers, shared memory and blocks per multiprocessor (``cuda_kernels``).
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import hydra  # noqa: E402
import torch  # noqa: E402
import warp as wp  # noqa: E402
from hydra.core.config_store import ConfigStore  # noqa: E402
from omegaconf import MISSING, DictConfig, OmegaConf  # noqa: E402

from gamma_newton.config import FusionCfg, register_configs  # noqa: E402
from gamma_newton.utils.runs import run_dir, synchronize  # noqa: E402

register_configs()


@dataclass
class BenchFusionConfig:
    """``tools/bench_fusion.py``: timing of the fusion module on synthetic grasp streams."""

    device: str = MISSING
    seed: int = MISSING
    num_envs: int = MISSING
    grasps_per_env: int = MISSING
    """New grasps per world per insert."""
    steps: int = MISSING
    """Timed inserts."""
    warmup: int = MISSING
    profile: bool = MISSING
    """Also time each stage of the cluster pass (synchronised after every launch)."""
    out: str | None = None
    fusion: FusionCfg = MISSING


ConfigStore.instance().store(name="bench_fusion_schema", node=BenchFusionConfig)

EPISODE_INSERTS = 20


def synthetic_batches(num_envs: int, m: int, count: int, device: str, seed: int):
    """``count`` (position, quat, score) batches (N, M, ...) on ``device`` and the centres (N, 3)."""
    g = torch.Generator(device="cpu").manual_seed(seed)
    centers = torch.rand((num_envs, 3), generator=g) * 4 - 2
    true_p = centers[:, None] + (torch.rand((num_envs, 6, 3), generator=g) - 0.5) * 0.08
    true_q = torch.nn.functional.normalize(torch.randn((num_envs, 6, 4), generator=g), dim=-1)
    batches = []
    for _ in range(count):
        pick = torch.randint(0, 6, (num_envs, m), generator=g)
        p = torch.gather(true_p, 1, pick[..., None].expand(-1, -1, 3)) + 0.012 * torch.randn((num_envs, m, 3), generator=g)
        q = torch.gather(true_q, 1, pick[..., None].expand(-1, -1, 4))
        q = torch.nn.functional.normalize(q + 0.18 * torch.randn((num_envs, m, 4), generator=g), dim=-1)
        s = torch.rand((num_envs, m), generator=g) * 0.95 + 0.05
        outlier = torch.rand((num_envs, m), generator=g) < 0.2
        p = torch.where(outlier[..., None], centers[:, None] + (torch.rand((num_envs, m, 3), generator=g) - 0.5) * 0.2, p)
        q = torch.where(outlier[..., None], torch.nn.functional.normalize(torch.randn((num_envs, m, 4), generator=g), dim=-1), q)
        s = torch.where(torch.rand((num_envs, m), generator=g) < 0.15, torch.zeros_like(s), s)
        batches.append(tuple(t.contiguous().to(device) for t in (p, q, s)))
    return batches, centers.to(device)


def _timed(fn, steps: int, device: str) -> float:
    synchronize(device)
    start = time.perf_counter()
    for i in range(steps):
        fn(i)
    synchronize(device)
    return 1e3 * (time.perf_counter() - start) / steps


@hydra.main(version_base=None, config_path="../conf", config_name="bench_fusion")
def main(cfg: DictConfig) -> None:
    from gamma_newton.utils.runs import resolve_device
    from gamma_newton.perception.fusion import GraspFusion
    from gamma_newton.perception.grasps import GraspBatch
    from gamma_newton.utils.cuda_kernels import kernel_report

    out = run_dir(cfg.out)
    device = resolve_device(cfg.device)
    n, m, steps = int(cfg.num_envs), int(cfg.grasps_per_env), int(cfg.steps)
    # Timing only: which fused score r_go and D_gg read (reward.fused_score) costs the same.
    fusion = GraspFusion.from_config(n, device, cfg.fusion, seed=int(cfg.seed), reward_score="sum")
    raw, centers_t = synthetic_batches(n, m, EPISODE_INSERTS, device, int(cfg.seed))
    batches = []
    for p, q, s in raw:
        b = GraspBatch.allocate(n, m, device)
        b.views()["position"].copy_(p)
        b.views()["quat_xyzw"].copy_(q)
        b.views()["score"].copy_(s)
        batches.append(b)
    centers = wp.from_torch(centers_t, dtype=wp.vec3)
    grip = torch.cat([centers_t, torch.nn.functional.normalize(torch.randn((n, 4), device=device), dim=-1)], 1)
    gripper = wp.from_torch(grip.contiguous(), dtype=wp.transform)
    fusion.reset(centers)

    def insert(i):
        if i % EPISODE_INSERTS == 0:
            fusion.reset(centers)
        fusion.insert(batches[i % EPISODE_INSERTS], verify=False)

    # Warm-up (compiles the kernels), then time each stage on the same evolving tables: an insert,
    # then the cluster pass over the table it produced.
    for i in range(int(cfg.warmup) * EPISODE_INSERTS):
        insert(i)
        fusion.verify_clusters()
    med = lambda v: float(sorted(v)[len(v) // 2])  # noqa: E731
    insert_ms, cluster_ms, stored, valid = [], [], [], []
    for i in range(steps):
        insert_ms.append(_timed(lambda _: insert(i), 1, device))
        cluster_ms.append(_timed(lambda _: fusion.verify_clusters(), 1, device))
        stored.append(float(fusion.num_stored.float().mean()))
        valid.append(float(fusion.num_valid.float().mean()))
    # The same inserts and cluster passes back to back, synchronised only at the end, as a training
    # loop runs them: the device time per step, without the launch and synchronisation latency
    # that each synchronised call above also pays (``sample``, a few microseconds of device work, takes
    # 0.06 ms so on an H100).
    pipelined_ms = _timed(lambda i: (insert(i), fusion.verify_clusters()), steps, device)

    def stage_medians(label: str, run) -> dict[str, float]:
        """Median ms per stage of ``run(i)`` over ``steps`` calls, each stage synchronised."""
        fusion.stage_ms = {}
        for i in range(steps):
            run(i)
        medians = {name: med(times) for name, times in fusion.stage_ms.items()}
        fusion.stage_ms = None
        print(f"{label} stages [ms, median]: " + ", ".join(f"{k} {v:.3f}" for k, v in medians.items()))
        return medians

    stages, insert_stages = {}, {}
    if cfg.profile:
        # The inserts again (the same batches, so the tables end as the timed loop left them), then
        # the cluster pass over that last table.
        insert_stages = stage_medians("insert", insert)
        stages = stage_medians("cluster pass", lambda _: fusion.verify_clusters())
    kernels = kernel_report(fusion.cuda_kernels(), device)
    for label, k in kernels.items():
        print(f"kernel {label}: {k['registers']} registers, {k['local_bytes']} B local, {k['shared_bytes']} B shared, "
              f"{k['block_dim']} threads x {k['blocks_per_sm']} blocks per SM ({k['blocks_per_sm_source']})")
    sample_ms = _timed(lambda _: fusion.sample(), steps, device)
    dgg_ms = _timed(lambda _: fusion.gripper_distance(gripper), steps, device)
    result = {
        "num_envs": n, "grasps_per_env": m, "device": device,
        "gpu": torch.cuda.get_device_name() if device.startswith("cuda") else None,
        "ms_insert": med(insert_ms), "ms_cluster": med(cluster_ms),
        "ms_insert_plus_cluster": med([a + b for a, b in zip(insert_ms, cluster_ms)]),
        "ms_insert_plus_cluster_pipelined": pipelined_ms,
        "ms_sample": sample_ms, "ms_gripper_distance": dgg_ms,
        "bytes_per_world": fusion.bytes_per_world, "mb_total": fusion.bytes_per_world * n / 2**20,
        "mean_stored_per_world": sum(stored) / len(stored), "mean_valid_per_world": sum(valid) / len(valid),
        "dropped_overflow": int(fusion.dropped_overflow.sum()), "dropped_outside": int(fusion.dropped_outside.sum()),
        "ms_cluster_stages": stages, "ms_insert_stages": insert_stages,
        "cuda_kernels": kernels, "steps": steps, "insert_ms_all": insert_ms, "cluster_ms_all": cluster_ms,
        "config": OmegaConf.to_container(cfg, resolve=True),
    }
    path = out / f"bench_fusion_{n}x{m}.json"
    path.write_text(json.dumps(result, indent=2))
    print(f"fusion on {result['gpu'] or device}: {n} worlds x {m} grasps | insert {result['ms_insert']:.3f} ms | "
          f"cluster {result['ms_cluster']:.3f} ms | insert+cluster {result['ms_insert_plus_cluster']:.3f} ms "
          f"({pipelined_ms:.3f} ms back to back) | "
          f"sample {sample_ms:.3f} ms | D_gg {dgg_ms:.3f} ms | {result['bytes_per_world'] / 1024:.1f} KiB per world "
          f"({result['mb_total']:.0f} MiB total) | {result['mean_stored_per_world']:.0f} stored, "
          f"{result['mean_valid_per_world']:.0f} valid per world | overflow {result['dropped_overflow']}")
    print(f"wrote {path}")
    if not math.isfinite(result["ms_insert"]):
        sys.exit(1)


if __name__ == "__main__":
    main()
