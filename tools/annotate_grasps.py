#!/usr/bin/env python3
"""Write dense ground-truth grasps for the shipped objects (docs/PERCEPTION.md).

For every object in ``assets/usd/objects/index.yaml`` this samples antipodal contact pairs on the
full mesh, builds grasp frames around each closing axis, rejects gripper/mesh collisions and
grasps below the table, scores, de-duplicates and writes
``assets/usd/objects/<name>/grasps_<gripper>.npz`` (``robot.gripper_name``: ``grasps_z1.npz`` for robot b1z1).  The gripper
geometry comes from the composed Hydra config (``cfg.robot.gripper_geometry``).

Usage::

    python tools/annotate_grasps.py                              # all objects
    python tools/annotate_grasps.py --objects mug,can --mu 0.5 --approach-angles 12 --seed 0
    python tools/annotate_grasps.py --objects can --plot can      # also draw docs/images/grasps_can.png
    python tools/annotate_grasps.py --plot-only --plot mug        # redraw from the stored npz

Deterministic for a given seed and arguments.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402

from gamma_newton.perception.grasp_annotation import (  # noqa: E402
    AnnotationConfig,
    GripperGeometry,
    annotate_mesh,
    grasp_file_path,
    load_ground_truth_grasps,
    quat_xyzw_to_rotation,
    save_ground_truth_grasps,
)


def compose_robot(robot: str):
    """The robot node of the composed project config (as tests/conftest.py composes it)."""
    from hydra import compose, initialize_config_dir

    from gamma_newton.config import register_configs

    register_configs()
    with initialize_config_dir(version_base=None, config_dir=str(REPO / "conf")):
        cfg = compose(config_name="config", overrides=["device=cpu", f"robot={robot}"])
    return cfg.robot


def _floats(text: str) -> tuple[float, ...]:
    return tuple(float(v) for v in text.split(",") if v.strip())


def plot_grasps(name: str, gripper: str, out: Path, max_lines: int = 400, seed: int = 0) -> Path:
    """Mesh points (grey) + grasp positions with approach-axis lines coloured by score; 3 views."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gamma_newton.assets import load_object_mesh
    from gamma_newton.perception.grasp_annotation import TriangleMesh

    data = load_ground_truth_grasps(name, gripper)
    v, i = load_object_mesh(name)
    rng = np.random.default_rng(seed)
    pts, _, _ = TriangleMesh(v, i).sample_surface(4000, rng, exterior_only=False)
    pos, score = data["position"], data["score"]
    x_axis = quat_xyzw_to_rotation(data["quat_xyzw"])[:, :, 0]
    sel = np.sort(rng.choice(len(pos), size=min(max_lines, len(pos)), replace=False)) if len(pos) else []
    tail = pos[sel] - 0.02 * x_axis[sel]  # line from 2 cm behind the grasp point (the palm side) to it
    cmap = plt.get_cmap("viridis")
    fig = plt.figure(figsize=(15, 5))
    ax = fig.add_subplot(1, 3, 1, projection="3d")
    ax.scatter(*pts.T, s=1, c="0.7", depthshade=False)
    for a, b, s in zip(tail, pos[sel], score[sel]):
        ax.plot(*np.stack((a, b)).T, color=cmap(s), lw=0.8)
    ax.scatter(*pos[sel].T, s=4, c=score[sel], cmap=cmap, vmin=0, vmax=1, depthshade=False)
    ext = np.ptp(pts, axis=0).max() / 2 + 0.025
    ctr = pts.mean(axis=0)
    ax.set(xlim=(ctr[0] - ext, ctr[0] + ext), ylim=(ctr[1] - ext, ctr[1] + ext), zlim=(ctr[2] - ext, ctr[2] + ext),
           xlabel="x [m]", ylabel="y [m]", zlabel="z [m]", title=f"{name}: {len(pos)} grasps (3D)")
    for k, (u, w, lab) in enumerate(((0, 2, "front (x-z)"), (1, 2, "side (y-z)"))):
        ax2 = fig.add_subplot(1, 3, k + 2)
        ax2.scatter(pts[:, u], pts[:, w], s=1, c="0.75")
        for a, b, s in zip(tail, pos[sel], score[sel]):
            ax2.plot((a[u], b[u]), (a[w], b[w]), color=cmap(s), lw=0.8)
        sc = ax2.scatter(pos[sel][:, u], pos[sel][:, w], s=5, c=score[sel], cmap=cmap, vmin=0, vmax=1)
        ax2.axhline(0.0, color="k", lw=0.5)
        ax2.set_aspect("equal")
        ax2.set(xlabel="xyz"[u] + " [m]", ylabel="z [m]", title=f"{lab}; table z = 0")
    fig.colorbar(sc, ax=fig.axes, shrink=0.8, label="score")
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--objects", default="", help="comma-separated object names (default: all shipped)")
    p.add_argument("--robot", default="b1z1", help="Hydra robot config (gripper geometry, file suffix)")
    p.add_argument("--mu", type=float, default=0.5, help="friction coefficient")
    p.add_argument("--approach-angles", type=int, default=36,
                   help="approach directions around each closing axis (36 = 10 deg apart, finer than the 10 deg metric)")
    p.add_argument("--dedup-angle", type=float, default=5.0, help="angle bin of the de-duplication [deg]")
    p.add_argument("--max-grasps", type=int, default=12000)
    p.add_argument("--num-samples", type=int, default=3000, help="surface samples per object")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-support-plane", action="store_true", help="allow gripper parts below z = 0")
    p.add_argument("--contact-offsets", default="0,0.01,0.02,0.025",
                   help="contact midpoint positions on the grasp x axis [m] (the antipodal predictor tries the same)")
    p.add_argument("--fallback-offsets", default="0,0.01,0.02,0.025",
                   help="offsets tried (with 2x samples) for objects that get fewer than --min-grasps")
    p.add_argument("--min-grasps", type=int, default=50)
    p.add_argument("--plot", default="", help="object whose grasps to draw to docs/images/grasps_<NAME>.png")
    p.add_argument("--plot-only", action="store_true", help="only draw --plot from the stored npz")
    args = p.parse_args(argv)

    robot_cfg = compose_robot(args.robot)
    robot, gripper = str(robot_cfg.name), str(robot_cfg.gripper_name)
    geometry = GripperGeometry.from_mapping(robot_cfg.gripper_geometry)

    if not args.plot_only:
        from gamma_newton.assets import load_object_index, load_object_mesh

        names = [n for n in args.objects.split(",") if n] or sorted(load_object_index())
        base = AnnotationConfig(mu=args.mu, approach_angles=args.approach_angles, max_grasps=args.max_grasps,
                                dedup_angle_deg=args.dedup_angle, num_samples=args.num_samples, seed=args.seed,
                                support_plane=not args.no_support_plane,
                                contact_offsets=_floats(args.contact_offsets))
        print(f"robot {robot}, gripper {gripper} {geometry.as_dict()}")
        print(f"{'object':10s} {'pairs':>6s} {'antipod':>7s} {'cand':>7s} {'support':>7s} {'no-coll':>7s} "
              f"{'dedup':>6s} {'final':>6s} {'offsets':>18s} {'KiB':>5s} {'time':>6s}")
        rows = []
        for name in names:
            t0 = time.perf_counter()
            v, i = load_object_mesh(name)
            cfg = base
            grasps = annotate_mesh(v, i, geometry, cfg)
            if len(grasps) < args.min_grasps and args.fallback_offsets:
                cfg = replace(base, contact_offsets=_floats(args.fallback_offsets), num_samples=2 * base.num_samples)
                grasps = annotate_mesh(v, i, geometry, cfg)
            path = save_ground_truth_grasps(grasp_file_path(name, gripper), grasps, robot=robot, gripper=gripper, geometry=geometry,
                                            config=cfg, object_name=name)
            st = grasps.stats
            dt = time.perf_counter() - t0
            kib = path.stat().st_size / 1024
            offs = ",".join(f"{o:g}" for o in cfg.contact_offsets)
            print(f"{name:10s} {st['sampled_pairs']:6d} {st['antipodal_pairs']:7d} {st['candidates']:7d} "
                  f"{st['above_support']:7d} {st['collision_free']:7d} {st['deduplicated']:6d} {st['final']:6d} "
                  f"{offs:>18s} {kib:5.0f} {dt:5.1f}s", flush=True)
            rows.append((name, st, offs, kib, dt))
        total = sum(r[3] for r in rows)
        print(f"total {sum(r[1]['final'] for r in rows)} grasps, {total:.0f} KiB")
        print("\nmarkdown:\n| object | sampled pairs | antipodal pairs | after collision check | final | contact offsets [m] | file [KiB] | time [s] |")
        print("|---|---:|---:|---:|---:|---|---:|---:|")
        for name, st, offs, kib, dt in rows:
            print(f"| {name} | {st['sampled_pairs']} | {st['antipodal_pairs']} | {st['collision_free']} | "
                  f"{st['final']} | {offs} | {kib:.0f} | {dt:.1f} |")
    if args.plot:
        out = plot_grasps(args.plot, gripper, REPO / "docs" / "images" / f"grasps_{args.plot}.png", seed=args.seed)
        print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
