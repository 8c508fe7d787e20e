"""tools/eval_predictor.py end to end: the noise-free oracle is exactly right (precision 1.0)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent

pytestmark = pytest.mark.slow


def _run(tmp_path, *overrides):
    proc = subprocess.run([sys.executable, str(REPO / "tools" / "eval_predictor.py"), "robot=b1z1", "device=cpu",
                           "env.num_envs=4", "eval.views=8", "env.settle_steps=25", f"eval.out={tmp_path}", *overrides],
                          cwd=REPO, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads((tmp_path / "predictor.json").read_text())


def test_noise_free_oracle_has_paper_precision_one(tmp_path):
    result = _run(tmp_path, "grasp=oracle")
    for key in ("precision_paper", "precision_strict", "coverage", "grasps_per_view", "ms_per_call"):
        assert key in result
    assert result["precision_paper"] == 1.0 and result["precision_strict"] == 1.0
    assert 0.0 < result["coverage"] <= 1.0 and result["grasps_per_view"] > 10


def test_noisy_oracle_loses_precision(tmp_path):
    result = _run(tmp_path, "grasp=oracle", "grasp.position_noise=0.05", "grasp.outlier_fraction=0.5")
    assert result["precision_paper"] < 0.9


def test_unknown_predictor_lists_the_available_ones(tmp_path):
    proc = subprocess.run([sys.executable, str(REPO / "tools" / "eval_predictor.py"), "grasp=no_such_predictor",
                           f"eval.out={tmp_path}"], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode != 0 and "oracle" in proc.stderr


def test_antipodal_predictor_runs_through_the_tool(tmp_path):
    result = _run(tmp_path, "grasp=antipodal", "eval.dump=true")
    assert result["predictor"] == "antipodal" and result["views"] == 8
    assert result["grasps_per_view"] >= 0.0 and result["ms_per_call"] > 0.0
    # eval.dump: one row per predicted grasp; a row matches at the paper's tolerance exactly when its
    # smallest angle to a ground truth within 0.10 m is at most 10 deg.
    import numpy as np

    rows = np.load(tmp_path / "predictions.npz")
    n = len(rows["view"])
    assert n == round(result["grasps_per_view"] * result["views"])
    if n:
        assert rows["position"].shape == (n, 3) and rows["quat_xyzw"].shape == (n, 4) and rows["camera"].shape == (n, 3)
        assert set(rows["object"]) <= set(result["per_object"]) and rows["target_pose"].shape == (n, 7)
        matched = np.nan_to_num(rows["gt_angle_deg"], nan=180.0) <= 10.0
        assert abs(matched.mean() - result["precision_paper"]) < 1e-9
        assert ((rows["gt_index"] >= 0) == np.isfinite(rows["gt_angle_deg"])).all()
