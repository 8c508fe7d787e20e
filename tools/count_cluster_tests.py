"""Pair tests per world of the cluster passes, counted on the fusion bench's grasp streams.

    python tools/count_cluster_tests.py [INSERTS=20] [WORLDS=64]

Fills the table on the CPU with ``INSERTS`` of tools/bench_fusion.py's batches (64 grasps per
world), then replays the loops of both cluster passes over it in numpy: the union-find passes test
every pair within a cell and every pair of adjacent cells once; ``cluster_kernel=local`` tests a
grasp's own cell, then its 26 neighbour cells in order, and stops at ``cluster_min_count - 1``
neighbours. A count of work, not a timing (docs/FUSION.md).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
import warp as wp  # noqa: E402

from bench_fusion import synthetic_batches  # noqa: E402
from gamma_newton.perception.fusion import GraspFusion, fusion_defaults  # noqa: E402
from gamma_newton.perception.grasps import GraspBatch  # noqa: E402


def main(inserts: int = 20, worlds: int = 64, grasps: int = 64) -> None:
    batches, centers = synthetic_batches(worlds, grasps, inserts, "cpu", 0)
    fusion = GraspFusion(worlds, "cpu", **{**fusion_defaults(), "seed": 0, "reward_score": "sum", "cluster_kernel": "local"})
    fusion.reset(wp.from_torch(centers.contiguous(), dtype=wp.vec3))
    batch = GraspBatch.allocate(worlds, grasps, "cpu")
    for p, q, s in batches:
        batch.views()["position"].copy_(p)
        batch.views()["quat_xyzw"].copy_(q)
        batch.views()["score"].copy_(s)
        fusion.insert(batch)
    keys, counts, quat = fusion._cell_keys.numpy(), fusion._cell_count.numpy(), fusion._quat.numpy()
    per_cell, grid, cap = fusion.grasps_per_cell, fusion.grid_size, fusion.cluster_min_count - 1
    cos_half = math.cos(0.5 * fusion.cluster_angle)

    def within(a, b):
        flip = np.array([b[3], b[2], -b[1], -b[0]])  # b turned half about the approach axis
        d = abs(float(a @ b))
        return (max(d, abs(float(a @ flip))) if fusion.symmetric else d) > cos_half

    union_tests = local_tests = stored = 0
    for w in range(worlds):
        entry = {int(k): e for e, k in enumerate(keys[w]) if k >= 0}
        for e, key in enumerate(keys[w]):
            if key < 0:
                continue
            n = int(counts[w, e])
            i0, j0, k0 = key // grid**2, (key // grid) % grid, key % grid
            neighbours = []
            for u in range(27):  # cluster_local_neighbours' order; u > 13 are the forward ones
                if u == 13:
                    continue
                i, j, k = i0 + u // 9 - 1, j0 + (u // 3) % 3 - 1, k0 + u % 3 - 1
                inside = min(i, j, k) >= 0 and max(i, j, k) < grid
                neighbours.append(entry.get((i * grid + j) * grid + k, -1) if inside else -1)
            union_tests += n * (n - 1) // 2 + n * sum(int(counts[w, x]) for x in neighbours[13:] if x >= 0)
            for a in range(n):
                stored += 1
                qa, found = quat[w, e * per_cell + a], 0
                for x in [e] + neighbours:
                    if x < 0 or found >= cap:
                        continue
                    for b in range(int(counts[w, x])):
                        if found < cap and not (x == e and b == a):
                            local_tests += 1
                            found += within(qa, quat[w, x * per_cell + b])
    print(f"{inserts} inserts of {grasps} grasps, {worlds} worlds: {stored / worlds:.0f} grasps and "
          f"{(keys >= 0).sum() / worlds:.0f} cells per world; pair tests per world: union-find passes "
          f"{union_tests / worlds:.0f}, local {local_tests / worlds:.0f} ({union_tests / max(local_tests, 1):.1f}x fewer)")


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:3]))
