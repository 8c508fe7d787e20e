"""Small helpers shared by the command-line tools."""

from __future__ import annotations

from pathlib import Path

import torch
import warp as wp

__all__ = ["resolve_device", "run_dir", "select_variants", "synchronize"]


def resolve_device(device: str) -> str:
    """``auto`` -> ``cuda:0`` when Warp sees a CUDA device, else ``cpu``; others are checked.

    Here, not in ``gamma_newton.envs``, so that tools that need only Warp (the fusion bench) do not
    import Newton."""
    if device == "auto":
        return "cuda:0" if wp.is_cuda_available() else "cpu"
    if device.startswith("cuda"):
        if not wp.is_cuda_available():
            raise ValueError(f"device={device} but no CUDA device is available; use device=cpu or device=auto")
        return "cuda:0" if device == "cuda" else device
    if device != "cpu":
        raise ValueError(f"unknown device {device!r}; use auto, cpu, cuda or cuda:N")
    return device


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


def select_variants(section: str, variants, only, how_to_add: str) -> list[str]:
    """The names of a bench tool's variants to time, in order: ``only`` (a list, or None for all of
    ``variants``). ValueError naming an unknown or empty selection, the variants there are and
    ``how_to_add`` one (``section``: the tool's config section, e.g. ``bench_update``)."""
    names = list(only) if only is not None else list(variants)
    unknown = [n for n in names if n not in variants]
    if unknown or not names:
        raise ValueError(f"{section}.only={names}: {'unknown ' + ', '.join(unknown) if unknown else 'empty'}; "
                         f"variants: {', '.join(variants)} (add one with {how_to_add})")
    return names
