"""Procedural scenes and episodes, generated on the host from seeds.

A *scene* is everything that is geometry in the Newton model and therefore fixed once the model is
built: the receptacle (table, counter or shelf made of five boxes), the floor obstacles and which
object mesh sits in which object slot. World ``w`` holds scene ``(seed, w)``.

An *episode* is everything a reset may change without rebuilding the model: where the objects stand
on the receptacle, which of them is the target (and so ``p_goal``), and the robot's spawn pose. Each
world pre-generates ``episodes_per_world`` episodes ``(seed, w, k)`` at build time; resets cycle
through them on the device, so a reset never waits for the host. Any episode can be rebuilt
bit-exactly from ``(seed, scene_index, episode_index)`` with :func:`make_scene` and
:func:`make_episode`.

All quantities are in metres and radians, in the world frame (z up), receptacle centred at the
origin. Quaternions are (x, y, z, w), as in Warp and Newton.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gamma_newton.assets import ObjectInfo
from gamma_newton.config import SceneCfg

__all__ = [
    "RECEPTACLE_KINDS",
    "Box",
    "Scene",
    "Episode",
    "make_scene",
    "make_episode",
    "disc_hits_box",
]

RECEPTACLE_KINDS = ("table", "counter", "shelf")
RECEPTACLE_BOX_COUNT = 5
"""Every receptacle is five boxes so that all worlds share one shape layout."""
_TOP_THICKNESS = 0.04


@dataclass(frozen=True)
class Box:
    center: tuple[float, float, float]
    half_extents: tuple[float, float, float]
    yaw: float


@dataclass(frozen=True)
class Scene:
    scene_index: int
    receptacle_kind: str
    receptacle_yaw: float
    top_height: float
    """Height of the surface the objects stand on [m]."""
    top_half_extents: tuple[float, float]
    """Half length and half depth of the top, in the receptacle frame [m]."""
    receptacle_boxes: tuple[Box, ...]
    obstacles: tuple[Box, ...]
    object_names: tuple[str, ...]
    """Mesh per object slot; slot count = 1 + num_clutter."""


@dataclass(frozen=True)
class Episode:
    scene_index: int
    episode_index: int
    object_poses: np.ndarray
    """(K, 7) float64 pose of each object slot: position of the bottom centre, quaternion xyzw."""
    object_placed: np.ndarray
    """(K,) bool: False where no free spot was found and the object was parked off the receptacle."""
    target_slot: int
    p_goal: np.ndarray
    """(3,) centre of the target's bounding box at spawn [m]."""
    robot_pose: np.ndarray
    """(3,) base x, y [m] and yaw [rad]."""


def _rng(*key: int) -> np.random.Generator:
    return np.random.default_rng([int(k) for k in key])


def _uniform(rng: np.random.Generator, bounds) -> float:
    lo, hi = float(bounds[0]), float(bounds[1])
    if hi < lo:
        raise ValueError(f"range [{lo}, {hi}] has max < min")
    return float(rng.uniform(lo, hi))


def _rotate(yaw: float, x: float, y: float) -> tuple[float, float]:
    c, s = np.cos(yaw), np.sin(yaw)
    return float(c * x - s * y), float(s * x + c * y)


def _receptacle_boxes(kind: str, sx: float, sy: float, h: float, yaw: float) -> tuple[Box, ...]:
    """Five boxes in the world frame for a receptacle of top size sx x sy at height h."""
    t = _TOP_THICKNESS
    below = h - t
    local: list[tuple[tuple[float, float, float], tuple[float, float, float]]] = [
        ((0.0, 0.0, h - t / 2), (sx / 2, sy / 2, t / 2))
    ]
    if kind == "table":
        leg = 0.025
        inset = 0.04
        for ix in (-1, 1):
            for iy in (-1, 1):
                local.append(
                    ((ix * (sx / 2 - inset), iy * (sy / 2 - inset), below / 2), (leg, leg, below / 2))
                )
    elif kind == "counter":
        # A solid block under the top, in four quadrants so the box count matches the others.
        for ix in (-1, 1):
            for iy in (-1, 1):
                local.append(((ix * sx / 4, iy * sy / 4, below / 2), (sx / 4, sy / 4, below / 2)))
    elif kind == "shelf":
        side = 0.015
        local.append(((-(sx / 2 - side), 0.0, below / 2), (side, sy / 2, below / 2)))
        local.append(((+(sx / 2 - side), 0.0, below / 2), (side, sy / 2, below / 2)))
        local.append(((0.0, sy / 2 - 0.01, below / 2), (sx / 2 - 2 * side, 0.01, below / 2)))
        local.append(((0.0, 0.0, below / 2), (sx / 2 - 2 * side, sy / 2 - 0.02, 0.01)))
    else:
        raise ValueError(f"unknown receptacle kind {kind!r}; known: {', '.join(RECEPTACLE_KINDS)}")
    boxes = []
    for (cx, cy, cz), half in local:
        wx, wy = _rotate(yaw, cx, cy)
        boxes.append(Box((wx, wy, cz), half, yaw))
    return tuple(boxes)


def disc_hits_box(px: float, py: float, radius: float, box: Box) -> bool:
    """Whether a disc in the floor plane overlaps the footprint of a yawed box."""
    dx, dy = px - box.center[0], py - box.center[1]
    lx, ly = _rotate(-box.yaw, dx, dy)
    qx = max(abs(lx) - box.half_extents[0], 0.0)
    qy = max(abs(ly) - box.half_extents[1], 0.0)
    return qx * qx + qy * qy < radius * radius


def make_scene(cfg: SceneCfg, objects: dict[str, ObjectInfo], pool: list[str], seed: int, scene_index: int) -> Scene:
    """The scene of world ``scene_index``: receptacle, obstacles and object slot meshes."""
    rng = _rng(seed, scene_index, 0)
    kind = str(cfg.receptacle_kinds[int(rng.integers(len(cfg.receptacle_kinds)))])
    sx = _uniform(rng, cfg.receptacle_size_x)
    sy = _uniform(rng, cfg.receptacle_size_y)
    h = _uniform(rng, cfg.receptacle_height)
    yaw = float(rng.uniform(-np.pi, np.pi))
    boxes = _receptacle_boxes(kind, sx, sy, h, yaw)

    n_obstacles = int(rng.integers(cfg.num_obstacles[0], cfg.num_obstacles[1] + 1))
    footprint = Box((0.0, 0.0, 0.0), (sx / 2, sy / 2, 0.0), yaw)
    obstacles: list[Box] = []
    for _ in range(200):
        if len(obstacles) == n_obstacles:
            break
        half = (_uniform(rng, cfg.obstacle_size) / 2, _uniform(rng, cfg.obstacle_size) / 2)
        oh = _uniform(rng, cfg.obstacle_height)
        r = float(rng.uniform(0.6, 3.5)) + max(sx, sy) / 2
        a = float(rng.uniform(-np.pi, np.pi))
        ox, oy = r * np.cos(a), r * np.sin(a)
        oyaw = float(rng.uniform(-np.pi, np.pi))
        radius = float(np.hypot(*half))
        if disc_hits_box(ox, oy, radius + 0.3, footprint):
            continue
        if any(np.hypot(ox - o.center[0], oy - o.center[1]) < radius + np.hypot(*o.half_extents[:2]) + 0.3 for o in obstacles):
            continue
        obstacles.append(Box((float(ox), float(oy), oh / 2), (half[0], half[1], oh / 2), oyaw))

    slots = 1 + int(cfg.num_clutter)
    names = rng.choice(np.array(pool), size=slots, replace=slots > len(pool))
    return Scene(
        scene_index=scene_index,
        receptacle_kind=kind,
        receptacle_yaw=yaw,
        top_height=h,
        top_half_extents=(sx / 2, sy / 2),
        receptacle_boxes=boxes,
        obstacles=tuple(obstacles),
        object_names=tuple(str(n) for n in names),
    )


def _quat_yaw(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, float(np.sin(yaw / 2)), float(np.cos(yaw / 2)))


def spawn_is_free(cfg: SceneCfg, scene: Scene, x: float, y: float) -> bool:
    """The robot's footprint disc (``cfg.robot_clearance``) at (x, y) [m] misses the receptacle and the obstacles."""
    hx, hy = scene.top_half_extents
    footprint = Box((0.0, 0.0, 0.0), (hx, hy, 0.0), scene.receptacle_yaw)
    if disc_hits_box(x, y, cfg.robot_clearance, footprint):
        return False
    return not any(disc_hits_box(x, y, cfg.robot_clearance, o) for o in scene.obstacles)


def curriculum_spawns(cfg: SceneCfg, scene: Scene, episode: Episode, seed: int, levels: int,
                      start_distance, start_heading_deg: float) -> np.ndarray:
    """(levels, 3) robot spawn x, y [m], yaw [rad] of ``episode`` at each level of the spawn curriculum.

    The last level is the episode's own spawn (``cfg.robot_distance``, any heading). Level l < levels - 1
    draws the base-to-target distance from ``start_distance`` moved linearly toward ``cfg.robot_distance``
    by l / (levels - 1), and the heading from facing the target +- a half-width that grows from
    ``start_heading_deg`` to 180 deg the same way. A level with no free spot in 200 draws takes the
    next harder level's spawn. Draws come from their own random stream, so the episode itself (and a
    stored episode set) does not change."""
    if levels < 1:
        raise ValueError(f"task.curriculum.levels must be >= 1, got {levels}")
    lo0, hi0 = float(start_distance[0]), float(start_distance[1])
    if not 0.0 < lo0 <= hi0:
        raise ValueError(f"task.curriculum.start_distance must be [min, max] with 0 < min <= max, got {list(start_distance)}")
    spawns = np.tile(np.asarray(episode.robot_pose, dtype=np.float64), (levels, 1))
    rng = _rng(seed, scene.scene_index, episode.episode_index + 1, 0xC0C0)
    goal = episode.p_goal
    for level in range(levels - 2, -1, -1):
        frac = level / (levels - 1)
        lo = lo0 + frac * (float(cfg.robot_distance[0]) - lo0)
        hi = hi0 + frac * (float(cfg.robot_distance[1]) - hi0)
        half_width = math.radians(float(start_heading_deg) + frac * (180.0 - float(start_heading_deg)))
        for _ in range(200):
            d = float(rng.uniform(lo, max(lo, hi)))
            a = float(rng.uniform(-np.pi, np.pi))
            x, y = goal[0] + d * np.cos(a), goal[1] + d * np.sin(a)
            if spawn_is_free(cfg, scene, x, y):
                facing = math.atan2(goal[1] - y, goal[0] - x)
                yaw = facing + float(rng.uniform(-half_width, half_width))
                spawns[level] = (x, y, math.atan2(math.sin(yaw), math.cos(yaw)))
                break
        else:
            spawns[level] = spawns[level + 1]
    return spawns


def make_episode(
    cfg: SceneCfg, scene: Scene, objects: dict[str, ObjectInfo], seed: int, episode_index: int
) -> Episode:
    """Episode ``episode_index`` of ``scene``: object placement, target and robot spawn."""
    rng = _rng(seed, scene.scene_index, episode_index + 1)
    hx, hy = scene.top_half_extents
    slots = len(scene.object_names)
    poses = np.zeros((slots, 7))
    placed = np.zeros(slots, dtype=bool)
    discs: list[tuple[float, float, float]] = []
    # Place the largest footprints first: they are the hardest to fit.
    order = sorted(range(slots), key=lambda i: -objects[scene.object_names[i]].footprint_radius)
    for slot in order:
        info = objects[scene.object_names[slot]]
        oyaw = float(rng.uniform(-np.pi, np.pi))
        # Footprint of the yawed box in the receptacle frame, conservatively its circumradius.
        radius = info.footprint_radius
        free_x, free_y = hx - cfg.edge_margin - radius, hy - cfg.edge_margin - radius
        for _ in range(100):
            if free_x <= 0 or free_y <= 0:
                break
            lx, ly = float(rng.uniform(-free_x, free_x)), float(rng.uniform(-free_y, free_y))
            if all(math.hypot(lx - x, ly - y) >= radius + r + cfg.object_gap for x, y, r in discs):
                discs.append((lx, ly, radius))
                wx, wy = _rotate(scene.receptacle_yaw, lx, ly)
                poses[slot, :3] = (wx, wy, scene.top_height + cfg.drop_height)
                poses[slot, 3:] = _quat_yaw(scene.receptacle_yaw + oyaw)
                placed[slot] = True
                break
        if not placed[slot]:
            # Park it on the floor far from everything (its own spot per slot), so it never
            # touches the task and the world keeps its fixed body layout.
            poses[slot, :3] = (30.0 + 1.0 * slot, 30.0, 0.0)
            poses[slot, 3:] = _quat_yaw(0.0)
    candidates = np.flatnonzero(placed)
    if len(candidates) == 0:
        raise ValueError(
            f"scene {scene.scene_index}: no object fits on the {scene.receptacle_kind} "
            f"({2 * hx:.2f} x {2 * hy:.2f} m); enlarge scene.receptacle_size_x/y"
        )
    target = int(rng.choice(candidates))
    half_z = objects[scene.object_names[target]].half_extents[2]
    p_goal = poses[target, :3] + np.array([0.0, 0.0, half_z])

    robot = None
    for _ in range(500):
        d = float(rng.uniform(cfg.robot_distance[0], cfg.robot_distance[1]))
        a = float(rng.uniform(-np.pi, np.pi))
        x, y = p_goal[0] + d * np.cos(a), p_goal[1] + d * np.sin(a)
        if not spawn_is_free(cfg, scene, x, y):
            continue
        robot = np.array([x, y, float(rng.uniform(-np.pi, np.pi))])
        break
    if robot is None:
        raise ValueError(
            f"scene {scene.scene_index} episode {episode_index}: no free robot spawn within "
            f"scene.robot_distance={list(cfg.robot_distance)}; widen it or lower scene.robot_clearance"
        )
    return Episode(
        scene_index=scene.scene_index,
        episode_index=episode_index,
        object_poses=poses,
        object_placed=placed,
        target_slot=target,
        p_goal=p_goal,
        robot_pose=robot,
    )
