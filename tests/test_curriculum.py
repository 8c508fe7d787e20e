"""SpawnCurriculum on its own: levels move one up on a success and one down otherwise, only where an
episode ended, within the levels; they travel through state_dict; without levels it does nothing."""

from __future__ import annotations

import torch

from gamma_newton.mdp.curriculum import SpawnCurriculum


def test_levels_move_within_bounds_where_episodes_end():
    level = torch.tensor([0, 1, 2, 2, 0], dtype=torch.int32)
    cur = SpawnCurriculum(level, 3, seed=0)
    done = torch.tensor([True, True, True, False, True])
    success = torch.tensor([1.0, 0.0, 1.0, 1.0, 0.0])
    cur.advance(done, success)
    assert level.tolist() == [1, 0, 2, 2, 0]  # the simulator's buffer itself; top and bottom clamp
    assert cur.at_top().tolist() == [0.0, 0.0, 1.0, 1.0, 0.0]
    log = cur.log(torch.tensor(0.5), torch.tensor(0.25))
    assert float(log["Curriculum/mean_level"]) == 1.0 and float(log["Curriculum/success_top_level"]) == 0.5


def test_state_dict_round_trip_and_no_curriculum():
    level = torch.tensor([2, 1, 0], dtype=torch.int32)
    state = SpawnCurriculum(level, 3, seed=0).state_dict()
    fresh = torch.zeros(3, dtype=torch.int32)
    note = SpawnCurriculum(fresh, 3, seed=0).load_state_dict(state)
    assert fresh.tolist() == [2, 1, 0] and note.startswith("curriculum: restored the levels of 3 worlds")
    beyond = SpawnCurriculum(torch.zeros(3, dtype=torch.int32), 2, seed=0)
    assert "every world starts at level 0" in beyond.load_state_dict(state)
    off = SpawnCurriculum(torch.zeros(3, dtype=torch.int32), 1, seed=0)
    off.advance(torch.ones(3, dtype=torch.bool), torch.ones(3))
    assert off.level.tolist() == [0, 0, 0] and off.state_dict() == {} and off.log(torch.tensor(1.0), torch.tensor(1.0)) == {}
    assert off.load_state_dict(state) is None
