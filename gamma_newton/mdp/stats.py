"""Success statistics over the most recently finished episodes, kept on the device."""

from __future__ import annotations

import torch

__all__ = ["EpisodeStats"]


class EpisodeStats:
    """Ring buffers of the last ``window`` finished episodes' values, filled without host syncs.

    :meth:`record` writes the values of the worlds whose episode ended this step (in world order) at
    the next positions; :meth:`means` gives per-key means over the filled part (0 before any episode
    ended). rsl-rl averages these per-step means over an iteration."""

    def __init__(self, keys, window: int, device: str):
        if window < 1:
            raise ValueError(f"task.stats_window must be >= 1, got {window}")
        self.keys = tuple(keys)
        self.window = int(window)
        self.buffers = {k: torch.zeros(self.window + 1, device=device) for k in self.keys}  # last slot: discard
        self.count = torch.zeros((), dtype=torch.long, device=device)

    def record(self, done: torch.Tensor, values: dict[str, torch.Tensor]) -> None:
        rank = torch.cumsum(done.long(), 0) - 1
        index = torch.where(done, (self.count + rank) % self.window, torch.full_like(rank, self.window))
        for key in self.keys:
            self.buffers[key].scatter_(0, index, values[key].float())
        self.count += done.long().sum()

    def means(self) -> dict[str, torch.Tensor]:
        filled = self.count.clamp(max=self.window)
        valid = torch.arange(self.window, device=self.count.device) < filled
        denom = filled.clamp(min=1).float()
        return {k: (self.buffers[k][: self.window] * valid).sum() / denom for k in self.keys}

    @property
    def episodes(self) -> torch.Tensor:
        """Episodes recorded since construction (device scalar)."""
        return self.count
