#!/usr/bin/env python3
"""Sanity checks for the generated assets (not a unit test; run by hand after build_assets.py).

    python tools/check_assets.py            # robot load + 100-step MuJoCo run on CPU, objects, sizes

Runs on CPU (first run compiles Warp kernels: minutes on a small CPU).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
ROBOT = REPO / "assets" / "usd" / "b1z1" / "b1z1.usda"
OBJ_DIR = REPO / "assets" / "usd" / "objects"


def check_objects() -> bool:
    import trimesh
    import yaml
    from pxr import Usd, UsdGeom, UsdPhysics

    from gamma_newton.assets import support_margin

    ok = True
    index = yaml.safe_load((OBJ_DIR / "index.yaml").read_text())["objects"]
    print(f"objects: {len(index)}")
    for e in index:
        stage = Usd.Stage.Open(str(OBJ_DIR / e["file"]))
        root = stage.GetDefaultPrim()
        meshes = [p for p in Usd.PrimRange(root) if p.IsA(UsdGeom.Mesh)]
        mesh = UsdGeom.Mesh(meshes[0])
        v = np.array(mesh.GetPointsAttr().Get(), dtype=np.float64)
        f = np.array(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int64).reshape(-1, 3)
        tm = trimesh.Trimesh(v, f, process=False)
        mass = UsdPhysics.MassAPI(root).GetMassAttr().Get()
        com = np.array(UsdPhysics.MassAPI(root).GetCenterOfMassAttr().Get(), dtype=np.float64)
        rests = support_margin(v, com)  # < 0: it topples from the pose scenes spawn it in
        ext = v.max(0) - v.min(0)
        vol = tm.volume if tm.is_watertight else tm.convex_hull.volume
        good = (len(meshes) == 1 and np.isfinite(v).all() and vol > 0 and 0 < len(f) <= 1600
                and abs(v[:, 2].min()) < 1e-6 and np.allclose((v.max(0) + v.min(0))[:2] / 2, 0, atol=1e-5)
                and mass and mass > 0 and root.HasAPI(UsdPhysics.RigidBodyAPI) and rests > 0.0)
        ok &= bool(good)
        print(f"  {e['name']:10s} tris={len(f):5d} bbox=({ext[0]*100:5.1f},{ext[1]*100:5.1f},{ext[2]*100:5.1f}) cm "
              f"mass={mass:.3f} kg vol={vol*1e6:8.1f} cm3 watertight={tm.is_watertight} "
              f"rests as spawned={'yes' if rests > 0 else 'NO'} (margin {rests*100:+.2f} cm) {'OK' if good else 'FAIL'}")
    return ok


def check_robot(steps: int = 100) -> bool:
    import warp as wp

    import newton

    wp.set_device("cpu")
    from pxr import Usd

    _stage = Usd.Stage.Open(str(ROBOT))
    h = float(_stage.GetPrimAtPath("/b1z1").GetCustomDataByKey("gamma:standing_height"))
    print(f"standing height (customData gamma:standing_height) = {h}")
    b = newton.ModelBuilder()
    b.add_ground_plane()
    base_joint = dict(
        joint_type=newton.JointType.D6,
        linear_axes=[newton.ModelBuilder.JointDofConfig(axis=(1, 0, 0)),
                     newton.ModelBuilder.JointDofConfig(axis=(0, 1, 0))],
        angular_axes=[newton.ModelBuilder.JointDofConfig(axis=(0, 0, 1))],
    )
    b.add_usd(str(ROBOT), xform=wp.transform((0.0, 0.0, h), wp.quat_identity()), base_joint=base_joint,
              load_sites=False, hide_collision_shapes=True)
    print("joints:", list(b.joint_label) if hasattr(b, "joint_label") else b.joint_key)
    print("joint types:", [int(t) for t in b.joint_type])
    print("dof count:", b.joint_dof_count)
    labels = list(b.body_label) if hasattr(b, "body_label") else list(b.body_key)
    masses = [float(m) for m in b.body_mass]
    for n, m in zip(labels, masses):
        print(f"  body {n:28s} {m:8.4f} kg")
    print(f"total mass {sum(masses):.4f} kg; shapes {b.shape_count}")
    jl = list(b.joint_label) if hasattr(b, "joint_label") else list(b.joint_key)
    model = b.finalize(device="cpu")
    print("joint limits (rad):")
    lo, hi = model.joint_limit_lower.numpy(), model.joint_limit_upper.numpy()
    qs = model.joint_q_start.numpy()
    ds = model.joint_qd_start.numpy()
    ax = model.joint_axis.numpy()
    for j, n in enumerate(jl):
        d0, d1 = ds[j], ds[j + 1]
        for d in range(d0, d1):
            print(f"  {n:24s} dof{d} axis={np.round(ax[d], 3)} [{lo[d]:+.4f}, {hi[d]:+.4f}]")
    assert model.joint_dof_count == 10, model.joint_dof_count

    # jaw sign: at jointGripper = -1.0 the moving fingertip must move to +y of link06 (opening)
    state = model.state()
    q = model.joint_q.numpy().copy()
    jg = [i for i, n in enumerate(jl) if n.endswith("jointGripper")][0]
    bl = [n.split("/")[-1] for n in labels]
    i6, im = bl.index("link06"), bl.index("gripper_mover")
    tips = {}
    for val in (0.0, -1.0):
        q2 = q.copy()
        q2[qs[jg]] = val
        newton.eval_fk(model, wp.array(q2, dtype=float, device="cpu"), model.joint_qd, state)
        bq = state.body_q.numpy()
        T6 = wp.transform(wp.vec3(*bq[i6][:3]), wp.quat(*bq[i6][3:]))
        Tm = wp.transform(wp.vec3(*bq[im][:3]), wp.quat(*bq[im][3:]))
        tip_w = wp.transform_point(Tm, wp.vec3(0.09, 0.0, 0.0))
        tips[val] = np.array(wp.transform_point(wp.transform_inverse(T6), tip_w))
    print(f"moving fingertip in link06 frame: q=0 -> {np.round(tips[0.0], 4)}, q=-1 -> {np.round(tips[-1.0], 4)}")
    jaw_ok = tips[-1.0][1] > tips[0.0][1] + 0.03

    # passive run: gravity, zero commands, ground plane, trunk at standing height
    newton.eval_fk(model, model.joint_q, model.joint_qd, state)
    s0, s1 = model.state(), model.state()
    newton.eval_fk(model, model.joint_q, model.joint_qd, s0)
    itr = bl.index("trunk")
    p_start = s0.body_q.numpy()[itr][:3].copy()
    solver = newton.solvers.SolverMuJoCo(model, njmax=200, nconmax=64)
    control = model.control()
    dt = 1.0 / 250.0
    finite = True
    for _ in range(steps):
        s0.clear_forces()
        solver.step(s0, s1, control, None, dt)
        s0, s1 = s1, s0
        finite &= bool(np.isfinite(s0.body_q.numpy()).all())
    p_end = s0.body_q.numpy()[itr][:3]
    drift = float(np.linalg.norm(p_end - p_start))
    qf = s0.joint_q.numpy()
    print(f"after {steps} steps: finite={finite} trunk start={np.round(p_start, 4)} end={np.round(p_end, 4)} "
          f"drift={drift*1000:.2f} mm; final joint_q={np.round(qf, 3)}")
    ok = finite and drift < 0.005 and jaw_ok
    print("robot:", "OK" if ok else "FAIL", f"(jaw opening sign {'OK' if jaw_ok else 'WRONG'})")
    return ok


def main():
    ok = check_objects()
    du = subprocess.run(["du", "-sh", str(REPO / "assets" / "usd")], capture_output=True, text=True).stdout.strip()
    print("assets size:", du)
    if "--objects-only" not in sys.argv:
        ok &= check_robot()
    print("ALL OK" if ok else "SOME CHECKS FAILED")
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
