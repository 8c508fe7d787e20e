"""tools/bench_render.py end to end on the CPU, as a user runs it (subprocess, Hydra overrides)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def _run(*overrides: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(REPO / "tools" / "bench_render.py"), "device=cpu", "env.num_envs=2",
                           "bench_render.steps=2", "bench_render.renders=1", *overrides], cwd=REPO,
                          capture_output=True, text=True, timeout=900)


def test_bench_render_times_each_order_on_the_same_images(tmp_path):
    proc = _run("+bench_render.variants.tiled={order: tiled, tile: [4, 4], block_dim: 32}",
                "bench_render.only=[pixel_priority,tiled]", f"bench_render.out={tmp_path}", f"hydra.run.dir={tmp_path}/h")
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    result = json.loads((tmp_path / "bench_render.json").read_text())
    assert result["num_envs"] == 2 and result["views"] == 4 and result["image_hw"] == [64, 64]
    assert list(result["variants"]) == ["pixel_priority", "tiled"]
    tiled = result["variants"]["tiled"]
    assert tiled["render"] == {"order": "tiled", "tile": [4, 4], "block_dim": 32}
    assert tiled["same_depths"] and tiled["max_abs_diff_m"] == 0.0
    assert tiled["ms_per_render"] > 0 and tiled["rays_per_s"] > 0
    assert 0.05 < tiled["valid_pixel_share"] <= 1.0, "the cameras should see the scene"
    assert "ms per render" in proc.stdout


def test_bench_render_names_an_unknown_order(tmp_path):
    proc = _run("+bench_render.variants.x={order: rows, tile: [8, 8], block_dim: 64}", "bench_render.only=[x]",
                f"bench_render.out={tmp_path}", f"hydra.run.dir={tmp_path}/h")
    assert proc.returncode != 0
    assert "sim.render.order='rows'" in proc.stderr + proc.stdout
