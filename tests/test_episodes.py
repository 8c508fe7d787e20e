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
    # A world per episode: world i is a copy of scene i % S whose list starts at round i // S, and
    # every world keeps all R rounds (the env's banks have one size).
    scenes, episodes, rounds = back.subset(12, one_world_per_episode=True)
    assert len(scenes) == len(episodes) == 12 and rounds.tolist() == [1] * 12
    for i in range(12):
        assert scenes[i] is back.scenes[i % 5] and len(episodes[i]) == 3
        first = episodes[i][0]
        assert back.episode_id(first.scene_index, first.episode_index) == i
        assert {e.episode_index for e in episodes[i]} == {0, 1, 2}
    assert back.subset(3, one_world_per_episode=True)[1] == back.subset(3)[1]  # N <= S: the same worlds
    with pytest.raises(ValueError, match="has 15 episodes"):
        back.subset(0, one_world_per_episode=True)
    # Shards: episodes first .. first + n - 1, in both layouts, cover exactly the ids asked for.
    for first, n in ((4, 8), (7, None), (10, 5), (0, 15), (13, 1)):
        want = list(range(first, 15 if n is None else first + n))
        for one_world in (False, True):
            scenes, episodes, rounds = back.subset(n, one_world_per_episode=one_world, first_episode=first)
            played = sorted(back.episode_id(e.scene_index, e.episode_index)
                            for bank, k in zip(episodes, rounds) for e in bank[:k])
            assert played == want, (first, n, one_world)
            assert all(len(bank) == 3 for bank in episodes)
            assert all(sc is back.scenes[bank[0].scene_index] for sc, bank in zip(scenes, episodes))
    assert back.subset(7, first_episode=0)[2].tolist() == back.subset(7)[2].tolist()
    with pytest.raises(ValueError, match="numbered 0..14"):
        back.subset(2, first_episode=15)
    with pytest.raises(ValueError, match="from episode 10 give 1..5"):
        back.subset(6, first_episode=10)
    # A target filter: of the ids asked for, exactly those whose target is among the names, in both
    # layouts; each world plays its kept rounds first.
    names = sorted({back.target_name(i) for i in range(15)})
    for keep in ([names[0]], names[:2]):
        for first, n in ((0, None), (4, 8)):
            ids = range(first, 15 if n is None else first + n)
            want = [i for i in ids if back.target_name(i) in keep]
            if not want:
                continue
            for one_world in (False, True):
                scenes, episodes, rounds = back.subset(n, one_world_per_episode=one_world, first_episode=first, targets=keep)
                played = sorted(back.episode_id(e.scene_index, e.episode_index)
                                for bank, k in zip(episodes, rounds) for e in bank[:k])
                assert played == want, (keep, first, n, one_world)
                assert all(len(bank) == 3 and len({e.episode_index for e in bank}) == 3 for bank in episodes)
                assert all(sc is back.scenes[bank[0].scene_index] for sc, bank in zip(scenes, episodes))
    with pytest.raises(ValueError, match="kettle is not a target in the cluttered set of b1z1; its targets are"):
        back.subset(None, targets=["kettle"])
    with pytest.raises(ValueError, match="selects no episode: name at least one target"):
        back.subset(None, targets=[])
    with pytest.raises(TypeError, match="give a list of object names"):
        back.subset(None, targets=names[0])
    other = next(name for name in names if name != back.target_name(0))
    with pytest.raises(ValueError, match="no episode among 0..0"):
        back.subset(1, targets=[other])


def test_bad_names_and_files_fail_clearly(tmp_path):
    with pytest.raises(ValueError, match="available: non_cluttered, cluttered"):
        load_episode_set("b1z1", "kitchen")
    with pytest.raises(FileNotFoundError, match="make_episodes.py robot=no_such_robot"):
        load_episode_set("no_such_robot", "cluttered")  # a robot without episode sets
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="cannot be read"):
        load_episode_set("b1z1", "cluttered", bad)
    assert episode_set_path("b1z1", "cluttered").is_file()


@pytest.mark.slow
def test_env_plays_a_world_per_episode_from_its_rotated_list():
    """The layout eval uses on a GPU, through the real env: world i starts in episode i and a reset
    moves it on to the next round of its own scene copy."""
    import torch

    from gamma_newton.envs.mm_env import MobileManipEnv

    index = load_object_index()
    infos = {n: index[n].info for n in index}
    scene_cfg = compose(["scene=non_cluttered"]).scene
    made = generate_episode_set("non_cluttered", "b1z1", scene_cfg, infos, resolve_object_pool(list(scene_cfg.objects)),
                                11, 2, 3)
    scenes, episodes, rounds = made.subset(5, one_world_per_episode=True)
    env = MobileManipEnv(compose(["device=cpu", "scene=non_cluttered", "env.settle_steps=2"]), episodes=(scenes, episodes))
    assert env.num_envs == 5
    goals = lambda r: np.array([made.episodes[i % 2][(i // 2 + r) % 3].p_goal for i in range(5)])  # noqa: E731
    np.testing.assert_allclose(env.p_goal.cpu().numpy(), goals(0), atol=1e-5)
    env.reset(torch.arange(5))
    np.testing.assert_allclose(env.p_goal.cpu().numpy(), goals(1), atol=1e-5)


def test_results_row_names_the_targets_of_a_filtered_evaluation():
    from gamma_newton.eval.runner import results_row

    record = {"robot": "b1z1", "episode_set": "non_cluttered", "method": "GAMMA", "gaze_sr": 0.0, "grasp_sr": 0.174,
              "lift_sr": 0.022, "success": 0.967, "episodes": 92, "seed": 0, "commit": "abc"}
    assert "| non_cluttered | GAMMA |" in results_row(record)
    assert "| non_cluttered (teddy only) | GAMMA |" in results_row({**record, "targets": ["teddy"]})
    assert "| non_cluttered | GAMMA |" in results_row({**record, "targets": None})


def test_digest_names_the_episodes_not_the_file(tmp_path):
    """The same episodes written at another commit keep their digest; one moved pose changes it."""
    index = load_object_index()
    infos = {n: index[n].info for n in index}
    scene_cfg = compose(["scene=non_cluttered"]).scene
    made = generate_episode_set("non_cluttered", "b1z1", scene_cfg, infos, resolve_object_pool(list(scene_cfg.objects)), 7, 4, 2)
    made.meta["commit"] = "aaaaaaa"
    made.save(tmp_path / "a.npz")
    made.meta["commit"] = "bbbbbbb"
    made.save(tmp_path / "b.npz")
    first = load_episode_set("b1z1", "non_cluttered", tmp_path / "a.npz")
    assert (tmp_path / "a.npz").read_bytes() != (tmp_path / "b.npz").read_bytes()
    assert len(first.digest) == 12 and first.digest == load_episode_set("b1z1", "non_cluttered", tmp_path / "b.npz").digest
    made.episodes[1][0].object_poses[0, 0] += 1e-6
    made.save(tmp_path / "c.npz")
    assert load_episode_set("b1z1", "non_cluttered", tmp_path / "c.npz").digest != first.digest
