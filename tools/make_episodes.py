"""Write the fixed evaluation episode sets, once, from seeds: ``episodes/<robot>/<set>.npz``.

    python tools/make_episodes.py robot=b1z1            # non_cluttered and cluttered, 1000 episodes each

Every method and run evaluated with ``tools/eval.py episodes=<set>`` then plays the same episodes.
The files store every pose explicitly (see ``gamma_newton/eval/episodes.py``); rerunning this tool
with the same seeds reproduces them bit for bit as long as the scene generator is unchanged.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import hydra  # noqa: E402
import numpy as np  # noqa: E402
from hydra import compose  # noqa: E402
from omegaconf import MISSING, DictConfig  # noqa: E402

from gamma_newton.config import check_section, register_configs  # noqa: E402

register_configs()


@dataclass
class MakeEpisodesCfg:
    """``tools/make_episodes.py``: the fixed evaluation episode sets."""

    sets: list[str] = MISSING
    """Sets to write; each is made with ``conf/scene/<set>.yaml``."""
    set_seeds: dict[str, int] = MISSING
    """Scene-generator seed of each set (apart from the training seeds)."""
    num_scenes: int = MISSING
    """Scenes per set (= worlds an evaluation of the whole set builds)."""
    num_rounds: int = MISSING
    """Episodes per scene."""


@hydra.main(version_base=None, config_path="../conf", config_name="make_episodes")
def main(cfg: DictConfig) -> None:
    check_section(cfg, "make_episodes", MakeEpisodesCfg)
    from gamma_newton.assets import load_object_index, resolve_object_pool
    from gamma_newton.eval.episodes import EPISODE_SETS, episode_set_path, generate_episode_set, load_episode_set
    from gamma_newton.utils.git import commit_id

    index = load_object_index()
    infos = {name: index[name].info for name in index}
    for name in cfg.make_episodes.sets:
        if name not in EPISODE_SETS:
            raise ValueError(f"sets: {name!r} is not an episode set; available: {', '.join(EPISODE_SETS)}")
        scene_cfg = compose(config_name="config", overrides=[f"scene={name}", f"robot={cfg.robot.name}"]).scene
        pool = resolve_object_pool(list(scene_cfg.objects))
        episodes = generate_episode_set(name, cfg.robot.name, scene_cfg, infos, pool, int(cfg.make_episodes.set_seeds[name]),
                                        int(cfg.make_episodes.num_scenes), int(cfg.make_episodes.num_rounds))
        episodes.meta["commit"] = commit_id()
        path = episode_set_path(cfg.robot.name, name)
        episodes.save(path)
        targets = [sc.object_names[e.target_slot] for row, sc in zip(episodes.episodes, episodes.scenes) for e in row]
        names, counts = np.unique(targets, return_counts=True)
        digest = load_episode_set(cfg.robot.name, name, path).digest
        print(f"wrote {path} ({path.stat().st_size / 1024:.0f} KiB, digest {digest}): {len(episodes)} episodes = "
              f"{episodes.num_scenes} scenes x {episodes.num_rounds} rounds; targets "
              + ", ".join(f"{n} {c}" for n, c in zip(names, counts)))


if __name__ == "__main__":
    main()
