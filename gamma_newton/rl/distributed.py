"""Multi-GPU training under ``torchrun``: one process per GPU, each with its own worlds.

``torchrun --nproc_per_node=N train.py ...`` starts N copies of ``train.py`` and gives each the
environment variables ``WORLD_SIZE``, ``RANK`` and ``LOCAL_RANK``. rsl-rl's OnPolicyRunner reads
the same variables, starts NCCL, averages the gradients of all ranks and lets only rank 0 write logs
and checkpoints. What is left to the trainer, and done here before the Newton model is built:

- the device: rank r of a host owns ``cuda:LOCAL_RANK`` (Warp and torch both set to it);
- the seed: ``seed + RANK``, so that the ranks' scenes, episodes and exploration differ;
- the world count: ``env.num_envs`` is per rank (N ranks train N x num_envs worlds in all), the
  convention of Isaac Lab and legged_gym, so that a config means the same load per GPU;
- output: only rank 0 prints iteration lines and writes the run folder's config and metadata.

Without ``torchrun`` (or with ``WORLD_SIZE=1``) nothing changes.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Mapping

from omegaconf import open_dict

__all__ = ["RankInfo", "rank_info", "apply_rank"]


@dataclass(frozen=True)
class RankInfo:
    """This process's place in a ``torchrun`` job."""

    world_size: int
    """Processes in the job (all hosts)."""
    rank: int
    """Global rank, 0 .. world_size - 1."""
    local_rank: int
    """Rank on this host: the index of its GPU."""

    @property
    def distributed(self) -> bool:
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        """Rank 0 logs, prints and saves."""
        return self.rank == 0


def rank_info(environ: Mapping[str, str] | None = None) -> RankInfo:
    """Read ``WORLD_SIZE``, ``RANK`` and ``LOCAL_RANK`` (as ``torchrun`` sets them; absent = 1, 0, 0)."""
    environ = os.environ if environ is None else environ
    try:
        info = RankInfo(int(environ.get("WORLD_SIZE", "1")), int(environ.get("RANK", "0")),
                        int(environ.get("LOCAL_RANK", "0")))
    except ValueError as err:
        raise ValueError(f"WORLD_SIZE, RANK and LOCAL_RANK must be integers ({err}); launch with torchrun") from err
    if info.world_size < 1 or not 0 <= info.rank < info.world_size or not 0 <= info.local_rank < info.world_size:
        raise ValueError(f"inconsistent torchrun ranks: WORLD_SIZE={info.world_size}, RANK={info.rank}, "
                         f"LOCAL_RANK={info.local_rank}")
    return info


def apply_rank(cfg, info: RankInfo, cuda_devices: int) -> None:
    """Set ``cfg.device`` and ``cfg.seed`` for this rank, in place (before the env is built).

    Args:
        cfg: the composed train config.
        info: this process's ranks.
        cuda_devices: CUDA devices this process sees (``warp.get_cuda_device_count()``).
    """
    if not info.distributed:
        return
    device = str(cfg.device)
    wanted = f"cuda:{info.local_rank}"
    if device not in ("auto", "cuda", wanted):
        raise ValueError(f"torchrun with WORLD_SIZE={info.world_size}: rank {info.rank} trains on {wanted}, but "
                         f"device={device}; leave device=auto (or cuda) so that each rank takes its own GPU "
                         f"(rsl-rl's multi-GPU training needs CUDA and NCCL)")
    if info.local_rank >= cuda_devices:
        raise ValueError(f"rank {info.rank} (LOCAL_RANK={info.local_rank}) needs {wanted}, but this host has "
                         f"{cuda_devices} CUDA device(s); use torchrun --nproc_per_node={max(cuda_devices, 1)} or fewer")
    with open_dict(cfg):
        cfg.device = wanted
        cfg.seed = int(cfg.seed) + info.rank
