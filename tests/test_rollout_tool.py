"""tools/rollout.py end to end, as a user runs it (subprocess, Hydra overrides, tiny budget)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

REPO = Path(__file__).resolve().parent.parent

pytestmark = pytest.mark.slow


def _run(*overrides: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(REPO / "tools" / "rollout.py"), *overrides], cwd=REPO,
                          capture_output=True, text=True, timeout=900)


def test_rollout_writes_summary_and_depth_images(tmp_path):
    out = tmp_path / "rollout"
    proc = _run("robot=b1z1", "device=cpu", "env.num_envs=2", "rollout.steps=8", "rollout.image_every=5",
                f"rollout.out={out}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    for key in ("num_envs", "steps", "wall_s", "env_steps_per_s", "nan_resets", "images"):
        assert key in summary
    assert summary["num_envs"] == 2 and summary["steps"] == 8
    assert summary["env_steps_per_s"] > 0 and summary["nan_resets"] == 0 and summary["state_finite"]
    images = [Path(p) for p in summary["images"]]
    assert {p.name.split("_")[1] for p in images} == {"gripper", "head"}
    assert len(images) == 2 * 2 * 2  # two cameras x two worlds x steps 5 and the last
    for path in images:
        pixels = np.asarray(Image.open(path))
        assert pixels.ndim == 3 and pixels.shape[0] == pixels.shape[1] == 64 * 4
        assert pixels.std() > 0, f"{path.name} is blank"
    assert "env_steps_per_s" in proc.stdout + proc.stderr


def test_rollout_rejects_unknown_robot_and_bad_world_count(tmp_path):
    proc = _run("robot=no_such_robot", f"rollout.out={tmp_path}")
    assert proc.returncode != 0 and "b1z1" in proc.stderr, proc.stderr[-2000:]
    proc = _run("device=cpu", "env.num_envs=0", f"rollout.out={tmp_path}")
    assert proc.returncode != 0 and "num_envs" in proc.stderr, proc.stderr[-2000:]
