"""Train a GAMMA policy (or a baseline) with rsl-rl PPO.

    python train.py robot=b1z1 reward=o2g                   # GAMMA
    python train.py reward=reach                            # ReachMM
    python train.py fusion=no_fusion                        # GAMMA without fusion
    python train.py -m reward=o2g,reach seed=1,2            # a sweep: one job folder each
    python train.py train.resume=outputs/.../model_500.pt   # continue a run

Logs, checkpoints and the policy metadata go to the Hydra run folder (``outputs/<date>/<time>``,
or ``multirun/...`` for sweeps) unless ``train.log_dir`` is set.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import hydra  # noqa: E402
from omegaconf import DictConfig  # noqa: E402

from gamma_newton.config import register_configs  # noqa: E402
from gamma_newton.utils.runs import run_dir  # noqa: E402

register_configs()


@hydra.main(version_base=None, config_path="conf", config_name="train")
def main(cfg: DictConfig) -> None:
    from gamma_newton.rl.train import train

    train(cfg, run_dir(cfg.train.log_dir))


if __name__ == "__main__":
    main()
