"""gamma_newton.assets.support_margin: whether an object rests in the pose it is spawned in."""

import numpy as np
import pytest

from gamma_newton.assets import support_margin


def _yawed_box(rng, half, yaw):
    corners = np.array([[sx * half[0], sy * half[1], sz * half[2]] for sx in (-1, 1) for sy in (-1, 1) for sz in (0, 2)])
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    interior = rng.uniform(-1, 1, (50, 3)) * half * np.array([1, 1, 0]) + np.array([0, 0, 1]) * rng.uniform(0.01, 2 * half[2], (50, 1))
    return np.concatenate([corners, interior]) @ rot.T, rot


def _rectangle_distance(p, half):
    """Signed distance of p (x, y, in the box frame) to the rectangle's edge, positive inside."""
    q = np.abs(p) - half
    outside = np.linalg.norm(np.maximum(q, 0.0))
    return -outside if outside > 0 else float(-q.max())


def test_a_yawed_box_matches_the_rectangle_distance_inside_and_outside():
    rng = np.random.default_rng(0)
    for _ in range(200):
        half = rng.uniform(0.01, 0.1, 3)
        yaw = rng.uniform(-np.pi, np.pi)
        vertices, rot = _yawed_box(rng, half, yaw)
        com_local = np.append(rng.uniform(-1.5, 1.5, 2) * half[:2], rng.uniform(0, 2 * half[2]))
        expected = _rectangle_distance(com_local[:2], half[:2])
        assert support_margin(vertices, rot @ com_local) == pytest.approx(expected, abs=1e-9)


def test_a_body_on_one_point_or_edge_has_no_area_to_rest_on():
    tip = np.array([[0.0, 0.0, 0.0], [0.05, 0.0, 0.1], [-0.05, 0.04, 0.1], [0.0, -0.05, 0.1]])
    assert support_margin(tip, [0.03, 0.04, 0.05]) == pytest.approx(-0.05)
    assert support_margin(tip, [0.0, 0.0, 0.05]) == pytest.approx(0.0)
    edge = np.array([[-0.05, 0.0, 0.0], [0.05, 0.0, 0.0], [0.0, 0.05, 0.1], [0.0, -0.05, 0.1]])
    assert support_margin(edge, [0.02, 0.03, 0.05]) == pytest.approx(-0.03)
    assert support_margin(edge, [0.08, 0.04, 0.05]) == pytest.approx(-0.05)


def test_the_tolerance_decides_which_vertices_touch():
    # A slab whose far corner sits 2 mm up: with 1 mm it stands on three corners, with 3 mm on four.
    slab = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.1, 0.1, 0.002], [0.05, 0.05, 0.05]], dtype=float)
    com = [0.08, 0.08, 0.02]
    assert support_margin(slab, com, tolerance=1e-3) < 0.0
    assert support_margin(slab, com, tolerance=3e-3) == pytest.approx(0.02)


def test_bad_vertices_are_refused():
    with pytest.raises(ValueError, match=r"\(V, 3\)"):
        support_margin(np.zeros((4, 2)), [0, 0, 0])
