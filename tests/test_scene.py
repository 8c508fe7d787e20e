"""Procedural scene and episode generation (host side, no simulation)."""

from __future__ import annotations

import numpy as np
import pytest

from gamma_newton.assets import load_object_index, resolve_object_pool
from gamma_newton.sim.scene import (RECEPTACLE_BOX_COUNT, curriculum_spawns, disc_hits_box, make_episode, make_scene,
                                    spawn_is_free)


@pytest.fixture(scope="module")
def objects():
    return {name: asset.info for name, asset in load_object_index().items()}


def test_ships_at_least_eight_distinct_objects(cfg, objects):
    pool = resolve_object_pool(list(cfg.scene.objects))
    assert len(set(pool)) >= 8
    for info in (objects[name] for name in pool):
        assert all(0.005 < h < 0.3 for h in info.half_extents), info


def test_same_seed_same_scene_and_episode(cfg, objects):
    pool = resolve_object_pool(list(cfg.scene.objects))
    for w in range(5):
        a, b = make_scene(cfg.scene, objects, pool, 7, w), make_scene(cfg.scene, objects, pool, 7, w)
        assert a == b
        ea, eb = make_episode(cfg.scene, a, objects, 7, 3), make_episode(cfg.scene, b, objects, 7, 3)
        np.testing.assert_array_equal(ea.object_poses, eb.object_poses)
        np.testing.assert_array_equal(ea.robot_pose, eb.robot_pose)
        assert ea.target_slot == eb.target_slot
    # ... and a different seed gives a different scene.
    assert make_scene(cfg.scene, objects, pool, 7, 0) != make_scene(cfg.scene, objects, pool, 8, 0)


def test_scene_ranges_and_layout(cfg, objects):
    pool = resolve_object_pool(list(cfg.scene.objects))
    kinds = set()
    for w in range(60):
        s = make_scene(cfg.scene, objects, pool, 1, w)
        kinds.add(s.receptacle_kind)
        assert cfg.scene.receptacle_height[0] <= s.top_height <= cfg.scene.receptacle_height[1]
        assert len(s.receptacle_boxes) == RECEPTACLE_BOX_COUNT
        top = s.receptacle_boxes[0]
        assert top.center[2] + top.half_extents[2] == pytest.approx(s.top_height)
        # Nothing of the receptacle rises above its top surface.
        assert max(b.center[2] + b.half_extents[2] for b in s.receptacle_boxes) <= s.top_height + 1e-9
        assert cfg.scene.num_obstacles[0] <= len(s.obstacles) <= cfg.scene.num_obstacles[1]
        assert len(s.object_names) == 1 + cfg.scene.num_clutter
    assert kinds == set(cfg.scene.receptacle_kinds)


def test_episode_placement_robot_distance_and_clearance(cfg, objects):
    pool = resolve_object_pool(list(cfg.scene.objects))
    for w in range(30):
        s = make_scene(cfg.scene, objects, pool, 2, w)
        for k in range(3):
            ep = make_episode(cfg.scene, s, objects, 2, k)
            assert ep.object_placed[ep.target_slot]
            placed = np.flatnonzero(ep.object_placed)
            assert len(placed) >= 0.8 * len(s.object_names), "most clutter should fit on the receptacle"
            # Placed objects stand on the top, inside it, with disjoint footprints.
            for i in placed:
                assert ep.object_poses[i, 2] == pytest.approx(s.top_height + cfg.scene.drop_height)
                c, sn = np.cos(-s.receptacle_yaw), np.sin(-s.receptacle_yaw)
                x, y = ep.object_poses[i, :2]
                lx, ly = c * x - sn * y, sn * x + c * y
                r = objects[s.object_names[i]].footprint_radius
                assert abs(lx) + r <= s.top_half_extents[0] + 1e-9 and abs(ly) + r <= s.top_half_extents[1] + 1e-9
                for j in placed:
                    if j > i:
                        d = np.linalg.norm(ep.object_poses[i, :2] - ep.object_poses[j, :2])
                        rj = objects[s.object_names[j]].footprint_radius
                        assert d >= r + rj
            d = np.linalg.norm(ep.robot_pose[:2] - ep.p_goal[:2])
            assert cfg.scene.robot_distance[0] <= d <= cfg.scene.robot_distance[1]
            for box in (*s.obstacles,):
                assert not disc_hits_box(*ep.robot_pose[:2], cfg.scene.robot_clearance, box)
            q = ep.object_poses[:, 3:]
            np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)


def test_unknown_object_name_lists_the_shipped_ones():
    with pytest.raises(ValueError, match="shipped objects: .*can"):
        resolve_object_pool(["can", "no_such_object"])


def test_curriculum_spawns_grow_from_near_and_facing_to_the_episodes_own(cfg, objects):
    """Level 0 is within start_distance and faces the target within +-start_heading; the top level
    is the episode's own spawn; every level is free of the receptacle and obstacles; the levels'
    distance bounds move linearly toward scene.robot_distance."""
    pool = resolve_object_pool(list(cfg.scene.objects))
    levels, start, heading = 5, (0.7, 1.1), 30.0
    near_faced = 0
    for w in range(20):
        s = make_scene(cfg.scene, objects, pool, 3, w)
        for k in range(2):
            ep = make_episode(cfg.scene, s, objects, 3, k)
            spawns = curriculum_spawns(cfg.scene, s, ep, 3, levels, start, heading)
            assert spawns.shape == (levels, 3)
            np.testing.assert_array_equal(spawns[-1], ep.robot_pose)
            np.testing.assert_array_equal(spawns, curriculum_spawns(cfg.scene, s, ep, 3, levels, start, heading))
            for level in range(levels):
                x, y, yaw = spawns[level]
                assert spawn_is_free(cfg.scene, s, x, y)
                if level < levels - 1 and not np.array_equal(spawns[level], spawns[level + 1]):
                    frac = level / (levels - 1)
                    lo = start[0] + frac * (cfg.scene.robot_distance[0] - start[0])
                    hi = start[1] + frac * (cfg.scene.robot_distance[1] - start[1])
                    d = np.hypot(x - ep.p_goal[0], y - ep.p_goal[1])
                    assert lo - 1e-9 <= d <= hi + 1e-9
                    facing = np.arctan2(ep.p_goal[1] - y, ep.p_goal[0] - x)
                    off = np.degrees(abs(np.angle(np.exp(1j * (yaw - facing)))))
                    assert off <= heading + frac * (180.0 - heading) + 1e-6
                    near_faced += level == 0
    assert near_faced >= 30, "level 0 should find a free near spot in most episodes"
    # The episode itself does not depend on the curriculum (a stored set replays unchanged).
    s = make_scene(cfg.scene, objects, pool, 3, 0)
    np.testing.assert_array_equal(make_episode(cfg.scene, s, objects, 3, 0).robot_pose,
                                  make_episode(cfg.scene, s, objects, 3, 0).robot_pose)
    with pytest.raises(ValueError, match="start_distance"):
        curriculum_spawns(cfg.scene, s, make_episode(cfg.scene, s, objects, 3, 0), 3, 3, (1.2, 0.8), 30.0)
