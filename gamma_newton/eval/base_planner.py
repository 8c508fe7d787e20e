"""Shortest collision-free drives for a round robot among oriented boxes on the floor, batched over
worlds in torch (no host loop, no sync): the scripted oracle's base planner.

The robot is the disc of radius ``radius`` around its base origin: the b1z1 turning on the spot
sweeps the disc of its footprint's farthest point, so a disc path lets the base turn anywhere along
it. The obstacles are oriented rectangles (the receptacle top, floor obstacles). The planner is a
visibility graph: the nodes are the vertices of the octagon that circumscribes each box grown by
``radius + node_margin`` (its sides tangent to the rounded grown box), plus the start and the
goal; an edge exists where the segment stays ``radius`` from every box; Bellman-Ford gives the
shortest path (a few dozen nodes per world).

A start (or goal) that is already closer than ``radius`` to a box (the spawn keeps a smaller disc
clear, ``scene.robot_clearance``) uses its own clearance instead on the edges that leave it: the
base may move away from the box, never towards it, and should not turn on that first leg.
"""

from __future__ import annotations

import math

import torch

__all__ = ["box_distance", "plan_paths", "segment_box_distance", "segment_hits_box"]


def _to_box_frame(points: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
    """Points (..., 2) in the frames of boxes (..., 5) [centre x, y, half x, half y, yaw]."""
    c, s = torch.cos(boxes[..., 4]), torch.sin(boxes[..., 4])
    rel = points - boxes[..., :2]
    return torch.stack([c * rel[..., 0] + s * rel[..., 1], -s * rel[..., 0] + c * rel[..., 1]], -1)


def _point_box(local: torch.Tensor, half: torch.Tensor) -> torch.Tensor:
    return (local.abs() - half).clamp(min=0.0).norm(dim=-1)


def box_distance(points: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
    """(...) distance [m] of points (..., 2) from oriented boxes (..., 5) (broadcast), 0 inside; a box
    with a negative half size (padding) is infinitely far."""
    d = _point_box(_to_box_frame(points, boxes), boxes[..., 2:4])
    return torch.where((boxes[..., 2:4] < 0).any(-1), torch.full_like(d, math.inf), d)


def segment_box_distance(a: torch.Tensor, b: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
    """(...) least distance [m] between segments a -> b (..., 2) and oriented boxes (..., 5)
    (broadcast), 0 where they meet; padding boxes (negative half size) are infinitely far.

    In the plane, two disjoint convex sets are closest at a vertex of one of them, so the distance
    is the least of: the segment's two ends to the box, and the box's four corners to the segment."""
    la, lb = _to_box_frame(a, boxes), _to_box_frame(b, boxes)
    half = boxes[..., 2:4]
    la, lb = torch.broadcast_tensors(la, lb)
    half = half.expand_as(la)
    d = lb - la
    meets = segment_hits_box(la, lb, half)
    ends = torch.minimum(_point_box(la, half), _point_box(lb, half))
    signs = torch.tensor([[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]], device=a.device, dtype=a.dtype)
    corners = half[..., None, :] * signs  # (..., 4, 2)
    length2 = (d * d).sum(-1).clamp_min(1e-12)[..., None, None]  # (..., 1, 1)
    t = (((corners - la[..., None, :]) * d[..., None, :]).sum(-1, keepdim=True) / length2).clamp(0.0, 1.0)
    nearest = la[..., None, :] + t * d[..., None, :]
    to_corners = (corners - nearest).norm(dim=-1).min(-1).values
    dist = torch.where(meets, torch.zeros_like(ends), torch.minimum(ends, to_corners))
    return torch.where((boxes[..., 2:4] < 0).any(-1).expand_as(dist), torch.full_like(dist, math.inf), dist)


def segment_hits_box(a: torch.Tensor, b: torch.Tensor, half: torch.Tensor) -> torch.Tensor:
    """Whether segments a -> b (..., 2) meet the origin-centred box of half sizes ``half`` (..., 2)
    (slab test)."""
    d = b - a
    safe = torch.where(d.abs() > 1e-9, d, torch.full_like(d, 1e-9))
    t1, t2 = (-half - a) / safe, (half - a) / safe
    t_near = torch.minimum(t1, t2).max(-1).values
    t_far = torch.maximum(t1, t2).min(-1).values
    return (t_near <= t_far) & (t_far >= 0.0) & (t_near <= 1.0)


def _octagon_nodes(boxes: torch.Tensor, offset: float) -> torch.Tensor:
    """(W, K * 8, 2) vertices of the octagon around each box (W, K, 5) grown by ``offset``: its
    sides lie on the grown box's straight sides and on the tangents at 45 degrees to its rounded corners."""
    hx, hy = boxes[..., 2], boxes[..., 3]
    cut = offset * (math.sqrt(2.0) - 1.0)
    x_out, y_out = hx + offset, hy + offset
    x_in, y_in = hx + cut, hy + cut
    local = torch.stack([torch.stack([x_out, y_in], -1), torch.stack([x_in, y_out], -1),
                         torch.stack([-x_in, y_out], -1), torch.stack([-x_out, y_in], -1),
                         torch.stack([-x_out, -y_in], -1), torch.stack([-x_in, -y_out], -1),
                         torch.stack([x_in, -y_out], -1), torch.stack([x_out, -y_in], -1)], -2)  # (W, K, 8, 2)
    c, s = torch.cos(boxes[..., 4])[..., None], torch.sin(boxes[..., 4])[..., None]
    world = torch.stack([c * local[..., 0] - s * local[..., 1], s * local[..., 0] + c * local[..., 1]], -1)
    world = world + boxes[..., None, :2]
    return world.flatten(1, 2)


def plan_paths(start: torch.Tensor, goal: torch.Tensor, boxes: torch.Tensor, radius: float, node_margin: float
               ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Shortest paths of a disc of ``radius`` [m] from ``start`` to ``goal`` (W, 2) among ``boxes``
    (W, K, 5) [centre x, y, half x, half y, yaw]; padding boxes have negative half sizes.

    Returns ``(waypoints, count, found, start_clear)``: waypoints (W, P, 2) after the start, ending
    at the goal (rows padded with the goal), how many (W,), whether a path exists (W,) (else the
    single waypoint is the goal), and whether the disc at the start is clear of every box (W,)
    (where it is not, the first leg only moves away from the boxes it is near)."""
    w, k = boxes.shape[:2]
    dev, dtype = start.device, start.dtype
    nodes = torch.cat([start[:, None], goal[:, None], _octagon_nodes(boxes, radius + node_margin)], 1)  # (W, M, 2)
    m = nodes.shape[1]
    node_box = box_distance(nodes[:, :, None], boxes[:, None])  # (W, M, K)
    clearance = node_box.min(-1).values  # (W, M)
    # Each node's own radius: the disc's for the octagon vertices (dropped where they fall into
    # another box's grown disc region), the clearance it has for the start and goal.
    allowed = torch.full((w, m), float(radius), device=dev, dtype=dtype)
    ends = torch.clamp(clearance[:, :2] - 1e-3, min=0.0, max=float(radius))
    allowed[:, :2] = ends
    octagon_ok = clearance[:, 2:] >= radius
    box_valid = (boxes[..., 2:4] >= 0).all(-1)  # (W, K)
    octagon_ok &= box_valid.repeat_interleave(8, dim=1)
    node_ok = torch.cat([torch.ones((w, 2), dtype=torch.bool, device=dev), octagon_ok], 1)
    edge_radius = torch.minimum(allowed[:, :, None], allowed[:, None, :])  # (W, M, M)
    seg = segment_box_distance(nodes[:, :, None, None], nodes[:, None, :, None], boxes[:, None, None])  # (W, M, M, K)
    free = (seg.min(-1).values >= edge_radius - 1e-6) & node_ok[:, :, None] & node_ok[:, None, :]
    length = (nodes[:, :, None] - nodes[:, None, :]).norm(dim=-1)
    weight = torch.where(free, length, torch.full_like(length, math.inf))
    weight.diagonal(dim1=1, dim2=2).fill_(math.inf)
    dist = torch.full((w, m), math.inf, device=dev, dtype=dtype)
    dist[:, 0] = 0.0
    pred = torch.zeros((w, m), dtype=torch.long, device=dev)
    for _ in range(m - 1):  # Bellman-Ford: paths of up to m - 1 edges
        cand, via = (dist[:, :, None] + weight).min(1)
        better = cand < dist
        dist = torch.where(better, cand, dist)
        pred = torch.where(better, via, pred)
    found = torch.isfinite(dist[:, 1])
    # Walk back from the goal (node 1) to the start (node 0); fixed length, no host sync.
    chain = torch.empty((w, m), dtype=torch.long, device=dev)
    node = torch.ones(w, dtype=torch.long, device=dev)
    rows = torch.arange(w, device=dev)
    steps = torch.zeros(w, dtype=torch.long, device=dev)
    for i in range(m):
        chain[:, i] = node
        at_start = node == 0
        steps = steps + (~at_start).long()
        node = torch.where(at_start, node, pred[rows, node])
    # chain holds goal, ..., first waypoint, start, start, ...: reverse the first ``steps`` entries.
    index = (steps[:, None] - 1 - torch.arange(m, device=dev)[None]).clamp(min=0)
    waypoints = nodes[rows[:, None], chain[rows[:, None], index]]  # (W, M, 2): first waypoint .. goal, then goal
    beyond = torch.arange(m, device=dev)[None] >= steps[:, None]
    waypoints = torch.where(beyond[..., None], goal[:, None], waypoints)
    count = torch.where(found, steps, torch.ones_like(steps))
    waypoints = torch.where(found[:, None, None], waypoints, goal[:, None].expand_as(waypoints))
    start_clear = clearance[:, 0] >= radius
    return waypoints, count, found, start_clear
