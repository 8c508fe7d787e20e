"""Fixed evaluation episode sets: generated once from seeds, stored as small files, read by evaluation.

An episode set holds ``S`` scenes (receptacle, obstacles, object meshes) and ``R`` rounds of
episodes on each (object placement, target, robot spawn): ``S * R`` episodes, ordered round-major,
so episode ``i`` is round ``i // S`` of scene ``i % S``. The first ``N`` episodes therefore spread
over ``min(N, S)`` scenes, which evaluation builds as that many worlds, each playing its rounds one
after another, or (on a GPU) as ``N`` worlds of one episode each (:meth:`EpisodeSet.subset`). Everything a world needs is stored explicitly (not just the seeds), so a later change
to the generator cannot change a stored set; ``tools/make_episodes.py`` writes them and records the
seed and the scene configuration it used.

Files: ``episodes/<robot>/<name>.npz`` (``name`` = ``non_cluttered`` or ``cluttered``).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gamma_newton.sim.scene import Box, Episode, Scene

__all__ = ["EPISODE_SETS", "EpisodeSet", "episode_set_digest", "episode_set_path", "generate_episode_set", "load_episode_set"]

EPISODE_SETS = ("non_cluttered", "cluttered")
"""Names ``episodes=`` takes; each names the scene config (``conf/scene/<name>.yaml``) it was made with."""
_ROOT = Path(__file__).resolve().parents[2] / "episodes"
_FORMAT = 1


def episode_set_path(robot: str, name: str) -> Path:
    """``episodes/<robot>/<name>.npz`` in the repository."""
    return _ROOT / robot / f"{name}.npz"


def episode_set_digest(arrays: dict[str, np.ndarray]) -> str:
    """A 12-hex-digit SHA-256 of an episode set's arrays (every stored array but ``meta``, whose
    generator commit changes with the tree): the same episodes give the same digest whenever and
    wherever the file was written, and any changed pose, target or scene gives another. Evaluation
    records carry it, so that results name the episodes they were measured on."""
    h = hashlib.sha256()
    for key in sorted(arrays):
        a = np.ascontiguousarray(arrays[key])
        h.update(f"{key}:{a.dtype.str}:{a.shape};".encode())
        h.update(a.tobytes())
    return h.hexdigest()[:12]


def _boxes_to_array(boxes: tuple[Box, ...], count: int) -> np.ndarray:
    out = np.zeros((count, 7))
    for i, b in enumerate(boxes):
        out[i] = (*b.center, *b.half_extents, b.yaw)
    return out


def _boxes_from_array(rows: np.ndarray) -> tuple[Box, ...]:
    return tuple(Box(tuple(float(v) for v in r[:3]), tuple(float(v) for v in r[3:6]), float(r[6])) for r in rows)


@dataclass
class EpisodeSet:
    """A stored episode set (see the module docstring for the ordering)."""

    name: str
    robot: str
    meta: dict
    """seed, scene config (``scene``), counts, generator commit."""
    scenes: list[Scene]
    episodes: list[list[Episode]]
    """episodes[s][r]: round r of scene s."""
    digest: str = ""
    """:func:`episode_set_digest` of the stored arrays (empty for a set not read from a file)."""

    @property
    def num_scenes(self) -> int:
        return len(self.scenes)

    @property
    def num_rounds(self) -> int:
        return len(self.episodes[0])

    def __len__(self) -> int:
        return self.num_scenes * self.num_rounds

    def episode_id(self, scene: int, round_: int) -> int:
        return round_ * self.num_scenes + scene

    def target_name(self, episode_id: int) -> str:
        """The object type of episode ``episode_id``'s target."""
        scene, round_ = episode_id % self.num_scenes, episode_id // self.num_scenes
        return self.scenes[scene].object_names[self.episodes[scene][round_].target_slot]

    def subset(self, num_episodes: int | None, one_world_per_episode: bool = False, first_episode: int = 0,
               targets: Sequence[str] | None = None) -> tuple[list[Scene], list[list[Episode]], np.ndarray]:
        """The worlds that play episodes ``first_episode .. first_episode + num_episodes - 1``
        (``num_episodes=None``: to the end of the set).

        Returns ``(scenes, episodes, rounds)``: per world its scene and its round list (every world
        holds all ``R`` rounds of its scene, so that every world has the same bank size, and plays
        them from the first of its list), and ``rounds`` (worlds,) int: how many of them belong to
        the episodes asked for. By default the episodes go to one world per scene that has any of
        them, each playing its rounds one after another, its list rotated to start at its first
        round asked for. With ``one_world_per_episode`` every episode gets a world of its own (world
        ``i`` plays episode ``first_episode + i``: a copy of its scene whose list starts at its
        round): the same episodes in a quarter of the steps, for a GPU, where more worlds cost little.
        ``first_episode`` cuts a set into shards that separate jobs play. ``targets`` (object names)
        keeps, of those episodes, only the ones whose target is one of them: per scene, a world whose
        list holds its kept rounds first and then the others, each in round order; with
        ``one_world_per_episode``, world ``i`` plays the i-th kept episode (ValueError for a name
        that is no target of the set, an empty list, or no kept episode in the range)."""
        total = len(self)
        first = int(first_episode)
        if not 0 <= first < total:
            raise ValueError(f"eval.first_episode={first_episode}: the {self.name} set of {self.robot} has {total} "
                             f"episodes, numbered 0..{total - 1}")
        n = total - first if num_episodes is None else int(num_episodes)
        if not 1 <= n <= total - first:
            raise ValueError(f"eval.num_episodes={num_episodes}: the {self.name} set of {self.robot} has {total} episodes; "
                             f"from episode {first} give 1..{total - first} or null for all")
        s = self.num_scenes
        if targets is not None:
            if isinstance(targets, str):
                raise TypeError(f"targets={targets!r}: give a list of object names, e.g. [{targets!r}]")
            return self._subset_by_target(range(first, first + n), list(targets), one_world_per_episode)
        if one_world_per_episode:
            return self._world_per_episode(range(first, first + n))
        scenes, episodes, rounds = [], [], []
        for w in range(s):
            # Episode r * S + w is round r of scene w: the rounds asked for are r0 .. r1 - 1.
            r0, r1 = -(-(first - w) // s), -(-(first + n - w) // s)
            if r1 > r0:
                scenes.append(self.scenes[w])
                episodes.append(self.episodes[w][r0:] + self.episodes[w][:r0])
                rounds.append(r1 - r0)
        return scenes, episodes, np.array(rounds, dtype=np.int64)

    def _world_per_episode(self, ids: Sequence[int]) -> tuple[list[Scene], list[list[Episode]], np.ndarray]:
        """One world per episode id: a copy of its scene whose list starts at its round."""
        s = self.num_scenes
        scenes = [self.scenes[i % s] for i in ids]
        episodes = [self.episodes[i % s][i // s:] + self.episodes[i % s][:i // s] for i in ids]
        return scenes, episodes, np.ones(len(ids), dtype=np.int64)

    def _subset_by_target(self, ids: range, targets: list[str], one_world_per_episode: bool
                          ) -> tuple[list[Scene], list[list[Episode]], np.ndarray]:
        """:meth:`subset` of the episodes ``ids`` whose target is in ``targets``."""
        shown = f"eval.targets=[{','.join(targets)}]"
        present = sorted({self.target_name(i) for i in range(len(self))})
        if not targets:
            raise ValueError(f"{shown} selects no episode: name at least one target (of the {self.name} set of "
                             f"{self.robot}: {', '.join(present)}), or null for all")
        unknown = sorted(set(targets) - set(present))
        if unknown:
            raise ValueError(f"{shown}: {', '.join(unknown)} is not a target in the {self.name} set of {self.robot}; "
                             f"its targets are {', '.join(present)}")
        kept = [i for i in ids if self.target_name(i) in targets]
        if not kept:
            raise ValueError(f"{shown}: no episode among {ids.start}..{ids.stop - 1} of the {self.name} set of "
                             f"{self.robot} has such a target; play the whole set (eval.first_episode=0 "
                             "eval.num_episodes=null) or name other targets")
        if one_world_per_episode:
            return self._world_per_episode(kept)
        s = self.num_scenes
        by_scene: dict[int, list[int]] = {}
        for i in kept:  # ascending ids: each scene's rounds in order
            by_scene.setdefault(i % s, []).append(i // s)
        scenes, episodes, rounds = [], [], []
        for w, kept_rounds in sorted(by_scene.items()):
            rest = [r for r in range(self.num_rounds) if r not in kept_rounds]
            scenes.append(self.scenes[w])
            episodes.append([self.episodes[w][r] for r in kept_rounds + rest])
            rounds.append(len(kept_rounds))
        return scenes, episodes, np.array(rounds, dtype=np.int64)

    def save(self, path: Path) -> None:
        """Write the set as one compressed npz (a few hundred KiB for 1000 episodes)."""
        s, r = self.num_scenes, self.num_rounds
        k = len(self.scenes[0].object_names)
        max_obstacles = max([len(sc.obstacles) for sc in self.scenes] + [1])
        eps = [self.episodes[i % s][i // s] for i in range(s * r)]  # round-major, as stored
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(
            path,
            meta=np.array(json.dumps({**self.meta, "format": _FORMAT, "name": self.name, "robot": self.robot})),
            receptacle_kind=np.array([sc.receptacle_kind for sc in self.scenes]),
            receptacle_yaw=np.array([sc.receptacle_yaw for sc in self.scenes]),
            top_height=np.array([sc.top_height for sc in self.scenes]),
            top_half_extents=np.array([sc.top_half_extents for sc in self.scenes]),
            receptacle_boxes=np.stack([_boxes_to_array(sc.receptacle_boxes, len(sc.receptacle_boxes)) for sc in self.scenes]),
            obstacles=np.stack([_boxes_to_array(sc.obstacles, max_obstacles) for sc in self.scenes]),
            obstacle_count=np.array([len(sc.obstacles) for sc in self.scenes]),
            object_names=np.array([sc.object_names for sc in self.scenes]).reshape(s, k),
            object_poses=np.stack([e.object_poses for e in eps]),
            object_placed=np.stack([e.object_placed for e in eps]),
            target_slot=np.array([e.target_slot for e in eps]),
            p_goal=np.stack([e.p_goal for e in eps]),
            robot_pose=np.stack([e.robot_pose for e in eps]),
        )


def load_episode_set(robot: str, name: str, path: Path | None = None) -> EpisodeSet:
    """Read ``episodes/<robot>/<name>.npz`` (or ``path``); errors name the problem and the fix."""
    if name not in EPISODE_SETS:
        raise ValueError(f"episodes={name!r} is not an episode set; available: {', '.join(EPISODE_SETS)}")
    path = Path(path) if path is not None else episode_set_path(robot, name)
    if not path.is_file():
        have = sorted(p.name for p in _ROOT.iterdir()) if _ROOT.is_dir() else []
        raise FileNotFoundError(f"episode set {path} does not exist (robots with episode sets: {have or 'none'}); "
                                f"make it with: python tools/make_episodes.py robot={robot}")
    try:
        data = np.load(path, allow_pickle=False)
        meta = json.loads(str(data["meta"]))
        arrays = {key: data[key] for key in data.files if key != "meta"}
    except Exception as err:
        raise ValueError(f"episode set {path} cannot be read ({type(err).__name__}: {err}); regenerate it with "
                         f"python tools/make_episodes.py robot={robot}") from err
    if meta.get("format") != _FORMAT or meta.get("robot") != robot:
        raise ValueError(f"episode set {path} has format {meta.get('format')} for robot {meta.get('robot')!r}; "
                         f"expected format {_FORMAT} for {robot!r}")
    s = len(arrays["receptacle_kind"])
    total = len(arrays["target_slot"])
    if total % s:
        raise ValueError(f"episode set {path}: {total} episodes do not split into rounds of {s} scenes")
    scenes = []
    for i in range(s):
        scenes.append(Scene(
            scene_index=i,
            receptacle_kind=str(arrays["receptacle_kind"][i]),
            receptacle_yaw=float(arrays["receptacle_yaw"][i]),
            top_height=float(arrays["top_height"][i]),
            top_half_extents=tuple(float(v) for v in arrays["top_half_extents"][i]),
            receptacle_boxes=_boxes_from_array(arrays["receptacle_boxes"][i]),
            obstacles=_boxes_from_array(arrays["obstacles"][i][: int(arrays["obstacle_count"][i])]),
            object_names=tuple(str(v) for v in arrays["object_names"][i]),
        ))
    episodes: list[list[Episode]] = [[] for _ in range(s)]
    for i in range(total):
        episodes[i % s].append(Episode(
            scene_index=i % s, episode_index=i // s,
            object_poses=arrays["object_poses"][i].astype(np.float64),
            object_placed=arrays["object_placed"][i].astype(bool),
            target_slot=int(arrays["target_slot"][i]),
            p_goal=arrays["p_goal"][i].astype(np.float64),
            robot_pose=arrays["robot_pose"][i].astype(np.float64),
        ))
    return EpisodeSet(name=name, robot=robot, meta=meta, scenes=scenes, episodes=episodes,
                      digest=episode_set_digest(arrays))


def generate_episode_set(name: str, robot: str, scene_cfg, objects: dict, pool: list[str], seed: int,
                         num_scenes: int, num_rounds: int) -> EpisodeSet:
    """``num_scenes`` scenes x ``num_rounds`` episodes from the scene generator (``sim/scene.py``)."""
    from omegaconf import OmegaConf

    from gamma_newton.sim.scene import make_episode, make_scene

    plain = OmegaConf.to_object(scene_cfg) if OmegaConf.is_config(scene_cfg) else scene_cfg
    scenes = [make_scene(plain, objects, pool, seed, s) for s in range(num_scenes)]
    episodes = [[make_episode(plain, sc, objects, seed, r) for r in range(num_rounds)] for sc in scenes]
    scene_dict = OmegaConf.to_container(scene_cfg, resolve=True) if OmegaConf.is_config(scene_cfg) else dict(vars(plain))
    meta = {"seed": int(seed), "num_scenes": num_scenes, "num_rounds": num_rounds, "scene": scene_dict}
    return EpisodeSet(name=name, robot=robot, meta=meta, scenes=scenes, episodes=episodes)
