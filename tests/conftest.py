"""Shared fixtures: a composed Hydra config for tests (tiny worlds, CPU)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
os.environ.setdefault("WARP_CACHE_PATH", str(Path.home() / ".cache" / "warp"))

TEST_DEVICE = os.environ.get("GAMMA_TEST_DEVICE", "cpu")
"""Device of the kernel tests: ``GAMMA_TEST_DEVICE=cuda:0 pytest tests/test_kernels.py ...`` runs
them on a GPU (the whole-env tests always run on the CPU)."""

from gamma_newton.config import register_configs  # noqa: E402

register_configs()


def compose(overrides: list[str] | None = None, config_name: str = "config"):
    """Compose ``conf/<config_name>.yaml`` with Hydra overrides, as the command-line tools do."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    with initialize_config_dir(version_base=None, config_dir=str(REPO / "conf")):
        return hydra_compose(config_name=config_name, overrides=list(overrides or []))


@pytest.fixture(scope="session")
def cfg():
    return compose(["device=cpu"])
