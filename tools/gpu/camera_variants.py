"""Time the depth render under several SensorCamera render settings (GPU tuning aid).

    python tools/gpu/camera_variants.py env.num_envs=4096
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import hydra  # noqa: E402
import warp as wp  # noqa: E402
from omegaconf import DictConfig  # noqa: E402

import newton  # noqa: E402
from gamma_newton.config import register_configs  # noqa: E402

register_configs()


@hydra.main(version_base=None, config_path="../../conf", config_name="config")
def main(cfg: DictConfig) -> None:
    from gamma_newton.envs.mm_env import MobileManipEnv

    env = MobileManipEnv(cfg)
    cams = env.cameras
    base = list(cams._configs)
    order = newton.sensors.SensorCamera.RenderOrder
    variants = {
        "max_distance=range (default)": {},
        "max_distance=1000": {"max_distance": 1000.0},
        "VIEW_PRIORITY": {"render_order": order.VIEW_PRIORITY},
        "TILED 8x8": {"render_order": order.TILED, "tile_width": 8, "tile_height": 8},
        "block_dim=128": {"block_dim": 128},
        "no backface culling": {"enable_backface_culling": False},
    }
    reference = None
    for name, change in variants.items():
        cams._configs = [dataclasses.replace(c, **change) for c in base]
        for _ in range(3):
            cams.render(env.state_0)
        wp.synchronize_device(env.device)
        start = time.perf_counter()
        for _ in range(20):
            cams.render(env.state_0)
        wp.synchronize_device(env.device)
        ms = 1e3 * (time.perf_counter() - start) / 20
        depth = cams.depth.clone()
        same = "" if reference is None else f" max |diff| vs first {float((depth - reference).abs().max()):.2e} m"
        reference = depth if reference is None else reference
        print(f"{name:>30}: {ms:7.2f} ms per render of {2 * env.num_envs} views{same}", flush=True)


if __name__ == "__main__":
    main()
