"""Timing of the RoI extraction + grasp predictor for N worlds on analytic gripper-depth images.

    python tools/bench_perception.py env.num_envs=4096 device=cuda bench.out=DIR

Every world's gripper camera (intrinsics and resolution from ``robot.cameras.<perception.camera>``)
sees a sphere of 3-4 cm radius 0.35-0.6 m ahead, slightly off-axis, in front of a plane 25 cm
behind it, rendered analytically (exact ray intersections) and placed in the world by a random
camera pose. The RoI is centred on the sphere, as p_goal is on the target. Times ``RoiExtractor.update``
and ``predict`` (the real kernels, synchronised) and prints and writes ``DIR/bench_perception.json``
with the ms per call, RoI points and grasps per world. No simulator is built, so it runs in seconds.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import hydra  # noqa: E402
import torch  # noqa: E402
import warp as wp  # noqa: E402
from omegaconf import DictConfig, OmegaConf  # noqa: E402

from gamma_newton.config import register_configs  # noqa: E402
from gamma_newton.utils.runs import run_dir, synchronize  # noqa: E402

register_configs()


def analytic_views(n: int, cam, device: str, seed: int):
    """Depth (N, H, W) [m], camera transforms (N, 7) and sphere centres (N, 3) in the world."""
    from gamma_newton.sensors.depth import pinhole_intrinsics

    g = torch.Generator().manual_seed(seed)
    fx, fy, cx, cy = pinhole_intrinsics(cam)
    h, w = cam.height, cam.width
    v, u = torch.meshgrid(torch.arange(h) + 0.5, torch.arange(w) + 0.5, indexing="ij")
    rays = torch.stack([(u - cx) / fx, -(v - cy) / fy, -torch.ones_like(u)], -1)  # camera frame, z = -1
    dist = 0.35 + 0.25 * torch.rand(n, generator=g)
    radius = 0.03 + 0.01 * torch.rand(n, generator=g)
    lateral = (torch.rand((n, 2), generator=g) - 0.5) * 0.1
    center = torch.stack([lateral[:, 0], lateral[:, 1], -dist], -1)  # camera frame
    # Sphere: |t r - c|^2 = R^2 with depth t along -z (r has z = -1).
    r = rays.reshape(1, -1, 3)
    a = (r * r).sum(-1)
    b = -2 * (r * center[:, None]).sum(-1)
    c = (center * center).sum(-1)[:, None] - radius[:, None] ** 2
    disc = b * b - 4 * a * c
    t_sphere = torch.where(disc >= 0, (-b - disc.clamp_min(0).sqrt()) / (2 * a), torch.full_like(b, math.inf))
    t_plane = (dist + 0.25)[:, None].expand_as(t_sphere)
    depth = torch.minimum(t_sphere, t_plane).reshape(n, h, w)
    axis = torch.nn.functional.normalize(torch.randn((n, 4), generator=g), dim=-1)
    pos = (torch.rand((n, 3), generator=g) - 0.5) * 4
    from gamma_newton.utils.quaternions import quat_rotate

    world_center = pos + quat_rotate(axis, center)
    tf = torch.cat([pos, axis], -1)
    return depth.float().contiguous().to(device), tf.float().contiguous().to(device), world_center.float().contiguous().to(device)


@hydra.main(version_base=None, config_path="../conf", config_name="bench_perception")
def main(cfg: DictConfig) -> None:
    from gamma_newton.envs.mm_env import resolve_num_envs
    from gamma_newton.utils.runs import resolve_device
    from gamma_newton.perception.build import antipodal_from_config, roi_from_config
    from gamma_newton.perception.grasps import GraspBatch

    if cfg.grasp.name != "antipodal":
        raise ValueError(f"bench_perception times the image-based predictor (grasp=antipodal), not {cfg.grasp.name!r}")
    out = run_dir(cfg.bench.out)
    wp.init()
    device = resolve_device(cfg.device)
    n = resolve_num_envs(cfg, device)
    cam = cfg.robot.cameras[cfg.perception.camera]
    depth_t, tf_t, center_t = analytic_views(n, cam, device, int(cfg.seed))
    depth = wp.from_torch(depth_t)
    tfs = wp.from_torch(tf_t, dtype=wp.transform)
    centers = wp.from_torch(center_t, dtype=wp.vec3)
    roi = roi_from_config(n, cam, cfg.perception, device)
    predictor = antipodal_from_config(cfg.robot.gripper_geometry, cfg.grasp, device)
    batch = GraspBatch.allocate(n, cfg.grasp.capacity, device)

    def run_roi():
        roi.update(depth, tfs, centers)

    def run_predict():
        predictor.predict(roi._points, roi._normals, roi._counts, tfs, batch)

    for _ in range(int(cfg.bench.warmup)):
        run_roi()
        run_predict()
    timings = {}
    for name, fn in (("roi", run_roi), ("predictor", run_predict)):
        samples = []
        for _ in range(int(cfg.bench.steps)):
            synchronize(device)
            start = time.perf_counter()
            fn()
            synchronize(device)
            samples.append(1e3 * (time.perf_counter() - start))
        timings[name] = sorted(samples)[len(samples) // 2]
    result = {
        "num_envs": n, "device": device, "gpu": torch.cuda.get_device_name() if device.startswith("cuda") else None,
        "image_hw": [cam.height, cam.width], "ms_roi": timings["roi"], "ms_predictor": timings["predictor"],
        "ms_per_call": timings["roi"] + timings["predictor"],
        "mean_roi_points": float(roi.counts.float().mean()), "mean_grasps": float(batch.counts().float().mean()),
        "steps": int(cfg.bench.steps), "config": OmegaConf.to_container(cfg.grasp, resolve=True),
    }
    path = out / f"bench_perception_{n}.json"
    path.write_text(json.dumps(result, indent=2))
    print(f"RoI + {cfg.grasp.name} on {result['gpu'] or device}, {n} worlds ({cam.height}x{cam.width}): "
          f"RoI {timings['roi']:.3f} ms + predictor {timings['predictor']:.3f} ms = {result['ms_per_call']:.3f} ms per call | "
          f"{result['mean_roi_points']:.0f} RoI points, {result['mean_grasps']:.1f} grasps per world")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
