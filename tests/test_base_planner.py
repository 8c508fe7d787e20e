"""The oracle's base planner (gamma_newton/eval/base_planner.py) against float64 numpy references on
random inputs: segment-to-box distances by dense sampling, and paths that keep the disc clear, end
at the goal and are never longer than a straight line that is free."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from gamma_newton.eval.base_planner import box_distance, plan_paths, segment_box_distance


def _np_point_box(points: np.ndarray, box: np.ndarray) -> np.ndarray:
    """float64 distance of points (..., 2) from one oriented box [cx, cy, hx, hy, yaw], 0 inside."""
    c, s = math.cos(box[4]), math.sin(box[4])
    rel = points - box[:2]
    local = np.stack([c * rel[..., 0] + s * rel[..., 1], -s * rel[..., 0] + c * rel[..., 1]], -1)
    return np.linalg.norm(np.clip(np.abs(local) - box[2:4], 0.0, None), axis=-1)


def _random_boxes(rng: np.random.Generator, count: int) -> np.ndarray:
    return np.stack([rng.uniform(-2, 2, count), rng.uniform(-2, 2, count), rng.uniform(0.05, 0.6, count),
                     rng.uniform(0.05, 0.6, count), rng.uniform(-math.pi, math.pi, count)], -1)


def test_segment_box_distance_matches_dense_sampling():
    rng = np.random.default_rng(0)
    n = 400
    boxes = _random_boxes(rng, n)
    a, b = rng.uniform(-3, 3, (n, 2)), rng.uniform(-3, 3, (n, 2))
    b[:20] = a[:20]  # points
    b[20:40, 1] = a[20:40, 1]  # axis-parallel segments in the world frame
    got = segment_box_distance(torch.tensor(a), torch.tensor(b), torch.tensor(boxes)).numpy()
    t = np.linspace(0.0, 1.0, 20001)[:, None]
    expected = np.array([_np_point_box(a[i] + t * (b[i] - a[i]), boxes[i]).min() for i in range(n)])
    # Sampling every 1/20000 of a segment (at most 8.5 m) overestimates by at most half a step.
    assert np.all(got <= expected + 1e-9)
    assert np.all(got >= expected - 2.2e-4)
    assert (got == 0).any() and (got > 0.5).any()  # both crossing and distant segments occur
    assert np.allclose(box_distance(torch.tensor(a), torch.tensor(boxes)).numpy(),
                       np.array([_np_point_box(a[i], boxes[i]) for i in range(n)]), atol=1e-12)


def test_padding_boxes_are_infinitely_far():
    box = torch.tensor([[0.0, 0.0, -1.0, -1.0, 0.0]])
    assert torch.isinf(segment_box_distance(torch.zeros(1, 2), torch.ones(1, 2), box)).all()
    assert torch.isinf(box_distance(torch.zeros(1, 2), box)).all()


def _path_clearance(start, waypoints, count, boxes) -> float:
    """Least distance of the path (sampled every 5 mm) from the boxes, float64 numpy."""
    points = np.concatenate([start[None], waypoints[:count]])
    least = math.inf
    for p, q in zip(points[:-1], points[1:]):
        t = np.linspace(0.0, 1.0, max(2, int(np.linalg.norm(q - p) / 0.005) + 2))[:, None]
        samples = p + t * (q - p)
        for box in boxes:
            if box[2] >= 0:
                least = min(least, float(_np_point_box(samples, box).min()))
    return least


@pytest.mark.parametrize("seed", range(4))
def test_random_paths_keep_the_disc_clear_and_end_at_the_goal(seed):
    rng = np.random.default_rng(seed)
    worlds, k, radius = 64, 4, 0.8
    boxes = _random_boxes(rng, worlds * k).reshape(worlds, k, 5) * np.array([1.5, 1.5, 1, 1, 1])
    boxes[: worlds // 4, -1, 2:4] = -1.0  # padding in some worlds
    angle = rng.uniform(-math.pi, math.pi, (worlds, 2))
    start = 4.5 * np.stack([np.cos(angle[:, 0]), np.sin(angle[:, 0])], -1)
    goal = 4.5 * np.stack([np.cos(angle[:, 1]), np.sin(angle[:, 1])], -1)
    waypoints, count, found, start_clear = (x.numpy() for x in plan_paths(
        torch.tensor(start), torch.tensor(goal), torch.tensor(boxes), radius, 0.05))
    assert found.mean() > 0.9
    straight = segment_box_distance(torch.tensor(start)[:, None], torch.tensor(goal)[:, None], torch.tensor(boxes)).min(-1).values.numpy()
    for w in np.nonzero(found)[0]:
        n = int(count[w])
        assert np.allclose(waypoints[w, n - 1], goal[w]) and np.allclose(waypoints[w, n:], goal[w])
        end_clearance = min(float(_np_point_box(p, b)) for p in (start[w], goal[w]) for b in boxes[w] if b[2] >= 0)
        assert _path_clearance(start[w], waypoints[w], n, boxes[w]) >= min(radius, end_clearance) - 2e-3
        length = np.linalg.norm(np.diff(np.concatenate([start[w][None], waypoints[w, :n]]), axis=0), axis=-1).sum()
        if straight[w] >= min(radius, end_clearance - 1e-3):  # the straight line is free: it is the path
            assert n == 1 and math.isclose(length, np.linalg.norm(goal[w] - start[w]), rel_tol=1e-6)
        else:
            assert n >= 2 and length > np.linalg.norm(goal[w] - start[w])
    assert (count[found] >= 2).any() and (count[found] == 1).any()


def test_a_wall_between_start_and_goal_is_driven_around_on_its_short_side():
    # A 4 m wall along y from y = -1.5 to 2.5: around its lower end is shorter.
    boxes = torch.tensor([[[0.0, 0.5, 0.1, 2.0, 0.0]]], dtype=torch.float64)
    start, goal = torch.tensor([[-2.0, 0.0]], dtype=torch.float64), torch.tensor([[2.0, 0.0]], dtype=torch.float64)
    waypoints, count, found, start_clear = plan_paths(start, goal, boxes, 0.8, 0.05)
    n = count.item()
    assert found.item() and start_clear.item() and n >= 3
    assert (waypoints[0, : n - 1, 1] < -1.5).all()  # every corner below the wall's lower end
    assert (waypoints[0, : n - 1, 1] < -1.5 - 0.8).any()  # and the path passes its grown end
    ring = torch.tensor([[[2.0, 1.5, 1.6, 0.1, 0.0], [2.0, -1.5, 1.6, 0.1, 0.0],
                          [0.5, 0.0, 0.1, 1.6, 0.0], [3.5, 0.0, 0.1, 1.6, 0.0]]], dtype=torch.float64)
    _, count, found, _ = plan_paths(start, goal, ring, 0.8, 0.05)  # the goal walled in
    assert not found.item() and count.item() == 1


def test_a_start_close_to_a_box_leaves_it_without_getting_closer():
    boxes = torch.tensor([[[0.0, 0.0, 0.2, 0.2, 0.0]]], dtype=torch.float64)
    start = torch.tensor([[0.6, 0.0]], dtype=torch.float64)  # 0.4 m off the box: inside the 0.8 m disc
    goal = torch.tensor([[-3.0, 0.0]], dtype=torch.float64)
    waypoints, count, found, start_clear = plan_paths(start, goal, boxes, 0.8, 0.05)
    assert found.item() and not start_clear.item()
    first = waypoints[0, 0].numpy()
    t = np.linspace(0.0, 1.0, 500)[:, None]
    leg = start[0].numpy() + t * (first - start[0].numpy())
    assert _np_point_box(leg, boxes[0, 0].numpy()).min() >= 0.4 - 1e-3 - 1e-9
    assert _path_clearance(start[0].numpy(), waypoints[0].numpy(), int(count), boxes[0].numpy()) >= 0.4 - 2e-3
