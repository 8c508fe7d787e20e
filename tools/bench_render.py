"""Time the depth cameras' render under each ray-tracer launch (``sim.render``) on the same worlds.

    python tools/bench_render.py env.num_envs=4096 sim.cuda_output=cubin bench_render.out=DIR
    python tools/bench_render.py device=cpu env.num_envs=2 bench_render.renders=1   # the CPU test

One env is built (the configured scene, both cameras) and stepped ``bench_render.steps`` policy
steps with uniform random actions, so that arms, grippers and objects sit where training puts them.
Then, on that one state, each variant of ``bench_render.variants`` (order, tile, block_dim) renders
both cameras (BVH refit, both ray casts, the range filter: ``DepthCameras.render``) once untimed,
which compiles its kernel, and ``bench_render.renders`` times timed. Every variant's depths are
compared with the first one's: the orders map threads to pixels and must write the same images.
Prints a table; writes ``DIR/bench_render.json`` (card, worlds, commit, per variant ms per render,
rays per second, whether its images equal the first variant's).
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import hydra  # noqa: E402
import torch  # noqa: E402
from omegaconf import MISSING, DictConfig, OmegaConf  # noqa: E402

from gamma_newton.config import RayTraceCfg, check_section, register_configs  # noqa: E402
from gamma_newton.utils.runs import run_dir, select_variants, synchronize  # noqa: E402

register_configs()


@dataclass
class BenchRenderCfg:
    steps: int = MISSING
    """Random-action policy steps before the renders (arms and objects away from their spawn)."""
    renders: int = MISSING
    """Timed renders per variant."""
    variants: dict[str, RayTraceCfg] = field(default_factory=dict)
    """name -> a ``sim.render`` section (order, tile, block_dim); the first timed is the reference.
    Add one on the command line with ``+bench_render.variants.NAME={order: tiled, tile: [8, 8], block_dim: 64}``."""
    only: list[str] | None = None
    """Names of the variants to time, in this order (null = all)."""
    out: str | None = None
    """Folder of bench_render.json; null = the Hydra run folder."""


@hydra.main(version_base=None, config_path="../conf", config_name="bench_render")
def main(cfg: DictConfig) -> None:
    check_section(cfg, "bench_render", BenchRenderCfg)
    from gamma_newton.envs.mm_env import MobileManipEnv
    from gamma_newton.sensors.depth import check_render
    from gamma_newton.utils.git import commit_id

    if not cfg.env.cameras:
        raise SystemExit("bench_render: env.cameras=false leaves nothing to render; drop the override")
    configured = cfg.bench_render.variants
    names = select_variants("bench_render", configured, cfg.bench_render.only,
                            "+bench_render.variants.NAME={order: tiled, tile: [8, 8], block_dim: 64}")
    variants = {name: RayTraceCfg(**OmegaConf.to_container(configured[name], resolve=True, throw_on_missing=True)) for name in names}
    for name, render in variants.items():
        try:
            check_render(render)
        except ValueError as error:
            raise SystemExit(f"bench_render.variants.{name}: {error}") from None
    out = run_dir(cfg.bench_render.out)
    t0 = time.perf_counter()
    env = MobileManipEnv(cfg)
    synchronize(env.device)
    build_s = time.perf_counter() - t0
    print(f"built {env.num_envs} worlds on {env.device} in {build_s:.1f} s", flush=True)
    generator = torch.Generator().manual_seed(int(cfg.seed))
    for _ in range(int(cfg.bench_render.steps)):
        env.step((torch.rand((env.num_envs, env.num_actions), generator=generator) * 2 - 1).to(env.device))
    synchronize(env.device)
    cams = env.cameras
    views = len(cams.names) * env.num_envs
    rays = views * cams.width * cams.height
    renders = int(cfg.bench_render.renders)
    reference = None
    results = {}
    for name, render in variants.items():
        cams.set_render(render)
        t0 = time.perf_counter()
        cams.render(env.state_0)  # first use compiles (or loads) this order's kernel
        synchronize(env.device)
        first_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        for _ in range(renders):
            cams.render(env.state_0)
        synchronize(env.device)
        ms = 1e3 * (time.perf_counter() - t0) / renders
        depth = cams.depth.clone()
        if reference is None:
            reference = depth
        same = bool(torch.equal(depth, reference))
        results[name] = {"render": OmegaConf.to_container(OmegaConf.structured(render)), "ms_per_render": ms,
                         "rays_per_s": rays / ms * 1e3, "first_render_s": first_s, "same_depths": same,
                         "max_abs_diff_m": float((depth - reference).abs().max()),
                         "valid_pixel_share": float((depth > 0).float().mean())}
        print(f"{name:>20}: {ms:9.2f} ms per render of {views} views ({rays / ms / 1e3:8.1f} M rays/s; "
              f"first render {first_s:.1f} s){'' if same else '  DEPTHS DIFFER'}", flush=True)
    result = {"gpu": torch.cuda.get_device_name() if env.device.startswith("cuda") else None, "device": env.device,
              "num_envs": env.num_envs, "views": views, "image_hw": [cams.height, cams.width], "scene": cfg.scene.name,
              "robot": cfg.robot.name, "steps_before": int(cfg.bench_render.steps), "renders": renders,
              "build_s": build_s, "commit": commit_id(), "variants": results}
    path = out / "bench_render.json"
    path.write_text(json.dumps(result, indent=1))
    print(f"wrote {path}")
    if not all(r["same_depths"] for r in results.values()):
        raise SystemExit("bench_render: a variant's depths differ from the first variant's (see the table)")


if __name__ == "__main__":
    main()
