"""Grasp matching at the tolerance boundaries (hand-made poses)."""

from __future__ import annotations

import math

import pytest
import torch

from gamma_newton.perception.metrics import coverage, match_matrix, precision, rotation_angle


def _quat_about_z(deg: float) -> torch.Tensor:
    half = math.radians(deg) / 2
    return torch.tensor([0.0, 0.0, math.sin(half), math.cos(half)])


@pytest.mark.parametrize("deg, inside", [(9.9, True), (10.1, False), (0.0, True), (180.0, False)])
def test_angle_boundary_at_10_degrees(deg, inside):
    gt_q = torch.tensor([[0.0, 0.0, 0.0, 1.0]])
    pred_q = _quat_about_z(deg)[None]
    m = match_matrix(torch.zeros(1, 3), pred_q, torch.zeros(1, 3), gt_q, max_distance=0.10, max_angle_deg=10.0)
    assert bool(m[0, 0]) is inside


@pytest.mark.parametrize("cm, inside", [(9.9, True), (10.1, False)])
def test_distance_boundary_at_10_cm(cm, inside):
    q = torch.tensor([[0.0, 0.0, 0.0, 1.0]])
    m = match_matrix(torch.tensor([[cm / 100, 0.0, 0.0]]), q, torch.zeros(1, 3), q, max_distance=0.10, max_angle_deg=10.0)
    assert bool(m[0, 0]) is inside


def test_q_and_minus_q_are_the_same_rotation():
    q = torch.nn.functional.normalize(torch.tensor([[0.3, -0.2, 0.5, 0.7]]), dim=-1)
    assert float(rotation_angle(q, -q)) == pytest.approx(0.0, abs=1e-7)
    m = match_matrix(torch.zeros(1, 3), -q, torch.zeros(1, 3), q, max_distance=0.02, max_angle_deg=1.0)
    assert bool(m[0, 0])
    # Small angles are resolved accurately (acos alone loses them in float32).
    assert float(rotation_angle(_quat_about_z(0.01)[None], torch.tensor([[0.0, 0.0, 0.0, 1.0]]))) == pytest.approx(
        math.radians(0.01), rel=1e-4)


def test_precision_and_coverage():
    q = torch.tensor([0.0, 0.0, 0.0, 1.0]).expand(3, 4)
    pred = torch.tensor([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.005, 0.0, 0.0]])
    gt = torch.tensor([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 2.0]])
    m = match_matrix(pred, q, gt, q[:1].expand(4, 4), max_distance=0.02, max_angle_deg=20.0)
    assert precision(m) == pytest.approx(2 / 3)
    assert coverage(m) == pytest.approx(1 / 4)
    assert math.isnan(precision(m[:0]))


def test_half_turn_about_the_approach_axis_matches_only_when_symmetric():
    gt_q = torch.tensor([[0.0, 0.0, 0.0, 1.0]])
    flipped = torch.tensor([[1.0, 0.0, 0.0, 0.0]])  # 180 deg about x: fingers swapped
    args = dict(max_distance=0.1, max_angle_deg=10.0)
    assert bool(match_matrix(torch.zeros(1, 3), flipped, torch.zeros(1, 3), gt_q, **args)[0, 0])
    assert not bool(match_matrix(torch.zeros(1, 3), flipped, torch.zeros(1, 3), gt_q, symmetric=False, **args)[0, 0])
    # A half turn about another axis is a different grasp either way.
    about_z = torch.tensor([[0.0, 0.0, 1.0, 0.0]])
    assert not bool(match_matrix(torch.zeros(1, 3), about_z, torch.zeros(1, 3), gt_q, **args)[0, 0])


def test_nearest_ground_truth_gives_distance_angle_and_index():
    from gamma_newton.perception.metrics import nearest_ground_truth

    ident = torch.tensor([0.0, 0.0, 0.0, 1.0])
    turned = torch.tensor([0.0, 0.0, math.sin(math.radians(7.5)), math.cos(math.radians(7.5))])  # 15 deg about z
    gt_p = torch.tensor([[0.0, 0.0, 0.0], [0.05, 0.0, 0.0], [1.0, 0.0, 0.0]])
    gt_q = torch.stack([turned, ident, ident])
    pred_p = torch.tensor([[0.0, 0.0, 0.0], [0.92, 0.0, 0.0], [5.0, 0.0, 0.0]])
    pred_q = torch.stack([ident, ident, ident])
    dist, angle, index = nearest_ground_truth(pred_p, pred_q, gt_p, gt_q, max_distance=0.1)
    torch.testing.assert_close(dist, torch.tensor([0.0, 0.08, 4.0], dtype=torch.float64), atol=1e-6, rtol=0)
    # The first prediction's nearest position is GT 0 (15 deg away); its best angle is GT 1's (0 deg, 5 cm).
    assert index.tolist() == [1, 2, -1]
    assert abs(float(angle[0])) < 1e-6 and abs(float(angle[1])) < 1e-6 and math.isnan(float(angle[2]))
