"""Small helpers shared by the command-line tools."""

from __future__ import annotations

from pathlib import Path

import torch
import warp as wp

__all__ = ["run_dir", "synchronize"]


def run_dir(configured: str | None) -> Path:
    """The output folder: ``configured`` if set, else the Hydra run folder; created if missing."""
    if configured:
        out = Path(configured)
    else:
        from hydra.core.hydra_config import HydraConfig

        out = Path(HydraConfig.get().runtime.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    return out


def synchronize(device: str) -> None:
    """Wait for all queued Warp and torch work on ``device`` (before reading a host clock)."""
    wp.synchronize_device(device)
    if device.startswith("cuda"):
        torch.cuda.synchronize(device)
