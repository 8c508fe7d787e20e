"""Fixed evaluation episode sets: stored files, ordering, subsets, round trip, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import compose
from gamma_newton.assets import load_object_index, resolve_object_pool
from gamma_newton.eval.episodes import EPISODE_SETS, episode_set_path, generate_episode_set, load_episode_set


@pytest.mark.parametrize("name", EPISODE_SETS)
def test_stored_sets_have_1000_episodes_and_match_their_seed(name):
    stored = load_episode_set("b1z1", name)
    assert len(stored) == 1000 and stored.meta["scene"]["name"] == name
    clutter = stored.meta["scene"]["num_clutter"]
    assert all(len(s.object_names) == 1 + clutter for s in stored.scenes)
    # Regenerating the first scenes from the recorded seed gives the stored poses (the generator is unchanged).
    index = load_object_index()
    infos = {n: index[n].info for n in index}
    scene_cfg = compose([f"scene={name}"]).scene
    again = generate_episode_set(name, "b1z1", scene_cfg, infos, resolve_object_pool(list(scene_cfg.objects)),
                                 stored.meta["seed"], 3, stored.num_rounds)
    for s in range(3):
        assert again.scenes[s].object_names == stored.scenes[s].object_names
        np.testing.assert_allclose(np.array([b.center for b in again.scenes[s].receptacle_boxes]),
                                   np.array([b.center for b in stored.scenes[s].receptacle_boxes]), atol=1e-12)
        for r in range(stored.num_rounds):
            a, b = again.episodes[s][r], stored.episodes[s][r]
            np.testing.assert_allclose(a.object_poses, b.object_poses, atol=1e-12)
            np.testing.assert_allclose(a.robot_pose, b.robot_pose, atol=1e-12)
            assert a.target_slot == b.target_slot


def test_round_trip_order_and_subsets(tmp_path):
    index = load_object_index()
    infos = {n: index[n].info for n in index}
    scene_cfg = compose(["scene=cluttered"]).scene
    made = generate_episode_set("cluttered", "b1z1", scene_cfg, infos, resolve_object_pool(list(scene_cfg.objects)), 7, 5, 3)
    path = tmp_path / "set.npz"
    made.save(path)
    back = load_episode_set("b1z1", "cluttered", path)
    assert len(back) == 15 and back.num_scenes == 5 and back.num_rounds == 3
    for s in range(5):
        assert back.scenes[s].obstacles == made.scenes[s].obstacles
        assert back.scenes[s].object_names == made.scenes[s].object_names
        for r in range(3):
            np.testing.assert_array_equal(back.episodes[s][r].object_poses, made.episodes[s][r].object_poses)
            assert back.episodes[s][r].target_slot == made.episodes[s][r].target_slot
    # Round-major order: episode i is round i // S of scene i % S.
    assert back.episode_id(scene=2, round_=1) == 7
    scenes, episodes, rounds = back.subset(7)
    assert len(scenes) == 5 and rounds.tolist() == [2, 2, 1, 1, 1]
    scenes, _, rounds = back.subset(3)
    assert len(scenes) == 3 and rounds.tolist() == [1, 1, 1]
    assert back.subset(None)[2].tolist() == [3] * 5
    with pytest.raises(ValueError, match="has 15 episodes"):
        back.subset(16)


def test_bad_names_and_files_fail_clearly(tmp_path):
    with pytest.raises(ValueError, match="available: non_cluttered, cluttered"):
        load_episode_set("b1z1", "kitchen")
    with pytest.raises(FileNotFoundError, match="make_episodes.py robot=spot"):
        load_episode_set("spot", "cluttered")
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="cannot be read"):
        load_episode_set("b1z1", "cluttered", bad)
    assert episode_set_path("b1z1", "cluttered").is_file()
