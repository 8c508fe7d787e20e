#!/usr/bin/env python3
"""Build the B1+Z1 robot USD and the household-object USDs from offline sources.

Sources (pip wheels, no network needed once downloaded)::

    pip download --no-deps robosuite-models==1.0.0 robosuite==1.5.2 pybullet==3.2.7 -d /tmp/assetsrc
    cd /tmp/assetsrc && unzip -q robosuite_models-1.0.0-1-py3-none-any.whl -d rm \
        && unzip -q robosuite-1.5.2-py3-none-any.whl 'robosuite/models/assets/objects/*' -d rs

Every source argument accepts either an unpacked directory or the ``.whl`` itself (read with
zipfile), so the pybullet wheel does not have to be unpacked.  Output is deterministic: same
sources + same tool versions -> byte-identical ``.usda`` files.

Tools-only dependencies: trimesh, numpy, scipy, usd-core, fast-simplification (mesh decimation).

Usage::

    python tools/build_assets.py                # writes assets/usd/b1z1 and assets/usd/objects
    python tools/build_assets.py --only robot   # or --only objects
"""

from __future__ import annotations

import argparse
import io
import json
import math
import zipfile
from pathlib import Path

import numpy as np
import trimesh
from pxr import Gf, Sdf, Usd, UsdGeom, UsdPhysics, Vt
from scipy.spatial.transform import Rotation

REPO = Path(__file__).resolve().parents[1]
OUT_ROBOT = REPO / "assets" / "usd" / "b1z1"
OUT_OBJ = REPO / "assets" / "usd" / "objects"

DEF_RM = "/tmp/assetsrc/rm"  # unpacked robosuite_models-1.0.0 wheel (contains robosuite_models/ + dist-info)
DEF_RS = "/tmp/assetsrc/robosuite-1.5.2-py3-none-any.whl"  # robosuite 1.5.2 (wheel or unpacked dir)
DEF_PB = "/tmp/assetsrc/pybullet-3.2.7-cp311-cp311-manylinux_2_17_x86_64.manylinux2014_x86_64.whl"


# --------------------------------------------------------------------------------------------
# source access (directory or wheel)
# --------------------------------------------------------------------------------------------
class Source:
    def __init__(self, path: str):
        self.path = path
        self.zip = zipfile.ZipFile(path) if path.endswith(".whl") or path.endswith(".zip") else None

    def read(self, rel: str) -> bytes:
        if self.zip is not None:
            return self.zip.read(rel)
        return (Path(self.path) / rel).read_bytes()

    def find(self, suffix: str) -> str:
        """First member whose path ends with suffix (used for dist-info licence files)."""
        names = self.zip.namelist() if self.zip else [
            str(p.relative_to(self.path)) for p in sorted(Path(self.path).rglob("*")) if p.is_file()]
        for n in sorted(names):
            if n.endswith(suffix):
                return n
        raise FileNotFoundError(f"{suffix} not in {self.path}")


def load_mesh(src: Source, rel: str) -> trimesh.Trimesh:
    ext = rel.rsplit(".", 1)[-1].lower()
    m = trimesh.load(io.BytesIO(src.read(rel)), file_type=ext, force="mesh", process=True,
                     skip_materials=True) if ext == "obj" else \
        trimesh.load(io.BytesIO(src.read(rel)), file_type=ext, force="mesh", process=True)
    m = trimesh.Trimesh(np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces), process=True)
    return m


def cluster(m: trimesh.Trimesh, cell: float) -> trimesh.Trimesh:
    """Vertex clustering on a grid of `cell` metres (welds triangle soups so QEM can collapse them)."""
    q = np.floor(m.vertices / cell).astype(np.int64)
    _, inv = np.unique(q, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    n = int(inv.max()) + 1
    cnt = np.bincount(inv, minlength=n).astype(float)
    v = np.stack([np.bincount(inv, weights=m.vertices[:, i], minlength=n) for i in range(3)], 1) / cnt[:, None]
    f = inv[m.faces]
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]
    _, idx = np.unique(np.sort(f, axis=1), axis=0, return_index=True)
    return trimesh.Trimesh(v, f[np.sort(idx)], process=True)


def decimate(m: trimesh.Trimesh, max_faces: int) -> trimesh.Trimesh:
    """Quadric decimation (fast-simplification); CAD triangle soups with many open borders do not
    collapse below ~15 %, so weld by vertex clustering at growing cell sizes until the target fits."""
    if len(m.faces) > max_faces:
        ext = float((m.bounds[1] - m.bounds[0]).max())
        best = None
        for frac in (0.0, 0.004, 0.008, 0.012, 0.016, 0.024, 0.032, 0.048, 0.064):
            c = cluster(m, ext * frac) if frac > 0 else m
            d = c.simplify_quadric_decimation(face_count=max_faces) if len(c.faces) > max_faces else c
            best = trimesh.Trimesh(d.vertices, d.faces, process=True)
            if len(best.faces) <= max_faces * 1.05:
                break
        m = best
    m.remove_unreferenced_vertices()
    return m


# --------------------------------------------------------------------------------------------
# small math helpers
# --------------------------------------------------------------------------------------------
def ry(a):
    return Rotation.from_euler("y", a).as_matrix()


def full_inertia(ixx, iyy, izz, ixy, ixz, iyz):  # MJCF fullinertia order
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]], dtype=np.float64)


def composite(parts):
    """parts: list of (mass, com[3], I_com[3x3]) expressed in one frame -> (M, c, I about c)."""
    M = sum(p[0] for p in parts)
    c = sum(p[0] * np.asarray(p[1]) for p in parts) / M
    I = np.zeros((3, 3))
    for m, com, Ic in parts:
        d = np.asarray(com) - c
        I += np.asarray(Ic) + m * (d @ d * np.eye(3) - np.outer(d, d))
    return M, c, I


def principal(I):
    """I = R diag(d) R^T -> (d, quat wxyz) with det(R)=+1, canonical sign."""
    w, V = np.linalg.eigh(0.5 * (I + I.T))
    if np.linalg.det(V) < 0:
        V[:, 0] = -V[:, 0]
    q = Rotation.from_matrix(V).as_quat()  # xyzw
    if q[3] < 0:
        q = -q
    return w, (q[3], q[0], q[1], q[2])


def quat_wxyz(R):
    q = Rotation.from_matrix(R).as_quat()
    if q[3] < 0:
        q = -q
    return (q[3], q[0], q[1], q[2])


def r5(x):
    return float(round(float(x), 6))


# --------------------------------------------------------------------------------------------
# USD helpers
# --------------------------------------------------------------------------------------------
def new_stage(path: Path) -> Usd.Stage:
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.exists():
        path.unlink()
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    UsdPhysics.SetStageKilogramsPerUnit(stage, 1.0)
    return stage


def set_xform(prim, pos=(0, 0, 0), quat=None):
    x = UsdGeom.Xformable(prim)
    x.ClearXformOpOrder()
    x.AddTranslateOp(UsdGeom.XformOp.PrecisionDouble).Set(Gf.Vec3d(*[r5(v) for v in pos]))
    if quat is not None and not np.allclose(quat, (1, 0, 0, 0)):
        x.AddOrientOp(UsdGeom.XformOp.PrecisionFloat).Set(Gf.Quatf(*[float(v) for v in quat]))


def ensure_scope(stage, path):
    parent = Sdf.Path(path).GetParentPath()
    if parent.name in ("visuals", "collisions") and not stage.GetPrimAtPath(parent):
        UsdGeom.Scope.Define(stage, parent)


def write_mesh(stage, path, m: trimesh.Trimesh, color, pos=(0, 0, 0), quat=None):
    ensure_scope(stage, path)
    mesh = UsdGeom.Mesh.Define(stage, path)
    v = np.round(np.asarray(m.vertices), 5).astype(np.float32)
    f = np.asarray(m.faces, dtype=np.int32)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(v))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(f), 3, dtype=np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(f.reshape(-1)))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*v.min(0).tolist()), Gf.Vec3f(*v.max(0).tolist())]))
    mesh.CreateDisplayColorAttr(Vt.Vec3fArray([Gf.Vec3f(*color)]))
    set_xform(mesh.GetPrim(), pos, quat)
    return mesh


def add_box(stage, path, center, size, quat=None):
    ensure_scope(stage, path)
    cube = UsdGeom.Cube.Define(stage, path)
    cube.CreateSizeAttr(1.0)
    x = UsdGeom.Xformable(cube)
    x.AddTranslateOp(UsdGeom.XformOp.PrecisionDouble).Set(Gf.Vec3d(*[r5(v) for v in center]))
    if quat is not None and not np.allclose(quat, (1, 0, 0, 0)):
        x.AddOrientOp(UsdGeom.XformOp.PrecisionFloat).Set(Gf.Quatf(*[float(v) for v in quat]))
    x.AddScaleOp(UsdGeom.XformOp.PrecisionFloat).Set(Gf.Vec3f(*[r5(v) for v in size]))
    cube.CreatePurposeAttr(UsdGeom.Tokens.guide)
    UsdPhysics.CollisionAPI.Apply(cube.GetPrim())
    return cube


def add_capsule(stage, path, p0, p1, radius):
    """Capsule between segment end points p0, p1 (the cylinder part), in the parent body frame."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    d = p1 - p0
    L = float(np.linalg.norm(d))
    ensure_scope(stage, path)
    cap = UsdGeom.Capsule.Define(stage, path)
    cap.CreateAxisAttr(UsdGeom.Tokens.z)
    cap.CreateRadiusAttr(r5(radius))
    cap.CreateHeightAttr(r5(L))
    z = np.array([0, 0, 1.0])
    u = d / L
    ax = np.cross(z, u)
    if np.linalg.norm(ax) < 1e-9:
        R = np.eye(3) if u[2] > 0 else Rotation.from_euler("x", np.pi).as_matrix()
    else:
        R = Rotation.from_rotvec(ax / np.linalg.norm(ax) * math.acos(np.clip(u @ z, -1, 1))).as_matrix()
    x = UsdGeom.Xformable(cap)
    x.AddTranslateOp(UsdGeom.XformOp.PrecisionDouble).Set(Gf.Vec3d(*[r5(v) for v in (p0 + p1) / 2]))
    q = quat_wxyz(R)
    if not np.allclose(q, (1, 0, 0, 0)):
        x.AddOrientOp(UsdGeom.XformOp.PrecisionFloat).Set(Gf.Quatf(*[float(v) for v in q]))
    cap.CreatePurposeAttr(UsdGeom.Tokens.guide)
    UsdPhysics.CollisionAPI.Apply(cap.GetPrim())
    return cap


def set_mass(prim, M, c, I):
    d, q = principal(I)
    api = UsdPhysics.MassAPI.Apply(prim)
    api.CreateMassAttr(float(round(M, 6)))
    api.CreateCenterOfMassAttr(Gf.Vec3f(*[r5(v) for v in c]))
    api.CreateDiagonalInertiaAttr(Gf.Vec3f(*[float(f"{max(v, 1e-9):.6g}") for v in d]))
    api.CreatePrincipalAxesAttr(Gf.Quatf(*[float(round(v, 6)) for v in q]))


# --------------------------------------------------------------------------------------------
# robot data
# --------------------------------------------------------------------------------------------
# Unitree b1.urdf (unitree_ros) masses as given in /work/shared/ASSETS.md. Trunk COM and inertia
# tensor as printed from Unitree's b1.urdf (trunk link). Leg-link COMs are the robosuite-models
# B1 MJCF values (same geometry as Unitree's), leg-link inertias are the MJCF values scaled by the
# Unitree/MJCF mass ratio (the MJCF masses are early placeholders).
B1_TRUNK = dict(mass=29.45, com=(0.008987, 0.002243, 0.003013),
                I=np.array([[0.183142146, -0.001379002, -0.027956055],
                            [-0.001379002, 0.756327752, 0.000193774],
                            [-0.027956055, 0.000193774, 0.783777558]]))
B1_HIP = dict(mass=2.15, mjcf_mass=1.993, com=(-0.022191, -0.015144, -1.5e-05),
              diag=(0.000807752, 0.00055293, 0.000468983))
B1_THIGH = dict(mass=4.3, mjcf_mass=0.639, com=(-0.005607, 0.003877, -0.048199),
                diag=(0.005666803, 0.005847229, 0.000369811))
B1_CALF = dict(mass=1.05, mjcf_mass=0.207, com=(0.002781, 6.3e-05, -0.142518),
               diag=(0.006341369, 0.006355157, 3.9188e-05))
B1_FOOT = dict(mass=0.05, radius=0.03)
HIP_XY = (0.3455, 0.072)
THIGH_Y = 0.12675
THIGH_L = 0.35
CALF_L = 0.35
STAND = dict(hip=0.0, thigh=0.9, calf=-1.8)
TRUNK_BOX = (0.647, 0.30, 0.15)

# Z1 (robosuite-models z1/robot.xml: inertial of each link; z1_gripper.xml: stator + mover)
Z1_MOUNT = np.array([0.3455, 0.0, 0.085])
Z1_LINKS = {  # name: (origin in parent link frame, mass, com, fullinertia(ixx iyy izz ixy ixz iyz))
    "link00": ((0, 0, 0), 0.47247481, (0, 0, 0), (0.00037937, 0.00041521, 0.00053066, 3.5e-07, 1.037e-05, 9.9e-07)),
    "link01": ((0, 0, 0.0585), 0.47247481, (0, 0, 0), (0.00037937, 0.00041521, 0.00053066, 3.5e-07, 1.037e-05, 9.9e-07)),
    "link02": ((0, 0, 0.045), 1.19132258, (-0.11012601, 0.00240029, 0.00158266), (0.00102138, 0.02429457, 0.02466114, -0.00062358, -5.13e-06, 2.1e-06)),
    "link03": ((-0.35, 0, 0), 0.83940874, (0.10609208, -0.00541815, 0.03476383), (0.00108061, 0.00954238, 0.00886621, 8.669e-05, 0.00208102, 1.332e-05)),
    "link04": ((0.218, 0, 0.057), 0.56404563, (0.04366681, 0.00364738, -0.00170192), (0.00031576, 0.00092996, 0.00097912, -8.13e-05, -4.091e-05, 5.96e-06)),
    "link05": ((0.07, 0, 0), 0.38938492, (0.03121533, 0.0, 0.00646316), (0.00017605, 0.00055896, 0.0005386, -4e-07, -5.689e-05, 1.3e-07)),
    "link06": ((0.0492, 0, 0), 0.28875807, (0.0241569, -0.00017355, -0.00143876), (0.00018328, 0.0001475, 0.0001468, -1.22e-06, -5.4e-07, -8e-08)),
}
STATOR = dict(pos=(0.051, 0, 0), mass=0.526, com=(0.04764427, -0.00035819, -0.00249162),
              I=(0.00038683, 0.00068614, 0.00066293, 0.00000359, -0.00007662, -0.00000209))
MOVER = dict(pos=(0.049, 0, 0), mass=0.276, com=(0.01320633, 0.00476708, 0.00380534),
             I=(0.00017716, 0.00026787, 0.00035728, -0.00001683, 0.00001786, -0.00000262))
# joint: (name, parent body, child body, axis token, lower rad, upper rad, maxForce)
# maxForce: Unitree Z1 public spec (max joint torque 33 N m) for joints 1-5, robosuite z1 MJCF
# actuator limits for joint6 (12 N m) and the gripper (20, forcerange of z1_gripper.xml).
Z1_JOINTS = [
    ("joint1", "trunk", "link01", "Z", -2.618, 2.618, 33.0),
    ("joint2", "link01", "link02", "Y", 0.0, 2.967, 33.0),
    ("joint3", "link02", "link03", "Y", -2.880, 0.0, 33.0),
    ("joint4", "link03", "link04", "Y", -1.518, 1.518, 33.0),
    ("joint5", "link04", "link05", "Z", -1.344, 1.344, 33.0),
    ("joint6", "link05", "link06", "X", -2.793, 2.793, 12.0),
    # jaw hinge: robosuite's mesh frame -> hinge axis is -Z of link06 (authored as joint Z with
    # localRot0/1 = 180 deg about X); q = 0 closed, q = -1.571 fully open.
    ("jointGripper", "link06", "gripper_mover", "-Z", -1.571, 0.0, 20.0),
]

RM_ROOT = "robosuite_models/assets"
GREY = (0.35, 0.35, 0.37)
DARK = (0.12, 0.12, 0.14)
SILVER = (0.78, 0.78, 0.76)


def leg_frames(front: int, left: int):
    """Trunk-frame poses (R, p) of hip, thigh, calf, foot at the standing pose."""
    p_hip = np.array([HIP_XY[0] * front, HIP_XY[1] * left, 0.0])
    R_hip = np.eye(3)  # hip (abduction) angle 0
    R_th = R_hip @ ry(STAND["thigh"])
    p_th = p_hip + R_hip @ np.array([0, THIGH_Y * left, 0])
    R_ca = R_th @ ry(STAND["calf"])
    p_ca = p_th + R_th @ np.array([0, 0, -THIGH_L])
    p_ft = p_ca + R_ca @ np.array([0, 0, -CALF_L])
    return (R_hip, p_hip), (R_th, p_th), (R_ca, p_ca), (np.eye(3), p_ft)


def build_robot(rm: Source, out_dir: Path, info: dict):
    mesh_dir = f"{RM_ROOT}/robots"
    budget = {"trunk": 3000, "hip": 700, "thigh": 900, "thigh_mirror": 900, "calf": 600}
    b1m = {k: decimate(load_mesh(rm, f"{mesh_dir}/b1/meshes/{k}.obj"), n) for k, n in budget.items()}
    z1m = {f"link{i:02d}": decimate(load_mesh(rm, f"{mesh_dir}/z1/meshes/z1_Link{i:02d}.obj"), 1500)
           for i in range(7)}
    stator_m = decimate(load_mesh(rm, f"{RM_ROOT}/grippers/meshes/z1_gripper/z1_GripperStator.obj"), 2000)
    mover_m = decimate(load_mesh(rm, f"{RM_ROOT}/grippers/meshes/z1_gripper/z1_GripperMover.obj"), 1500)

    # ---------------- kinematics at q = 0 (all link frames axis-aligned with the trunk) -------
    pos = {"trunk": np.zeros(3), "link00": Z1_MOUNT.copy()}
    prev = "link00"
    for i in range(1, 7):
        n = f"link{i:02d}"
        pos[n] = pos[prev] + np.array(Z1_LINKS[n][0])
        prev = n
    pos["gripper_mover"] = pos["link06"] + np.array(STATOR["pos"]) + np.array(MOVER["pos"])

    # ---------------- trunk composite (B1 trunk + 4 legs at standing pose + Z1 link00) ------
    parts = [(B1_TRUNK["mass"], B1_TRUNK["com"], B1_TRUNK["I"])]
    legs = {}
    for lname, front, left in (("FR", 1, -1), ("FL", 1, 1), ("RR", -1, -1), ("RL", -1, 1)):
        (Rh, ph), (Rt, pt), (Rc, pc), (_, pf) = leg_frames(front, left)
        legs[lname] = dict(front=front, left=left, hip=(Rh, ph), thigh=(Rt, pt), calf=(Rc, pc), foot=pf)
        for spec, (R, p), mirror_x in ((B1_HIP, (Rh, ph), True), (B1_THIGH, (Rt, pt), False),
                                       (B1_CALF, (Rc, pc), False)):
            com = np.array(spec["com"]) * np.array([front if mirror_x else 1, left, 1])
            Ic = np.diag(spec["diag"]) * (spec["mass"] / spec["mjcf_mass"])
            parts.append((spec["mass"], p + R @ com, R @ Ic @ R.T))
        If = 0.4 * B1_FOOT["mass"] * B1_FOOT["radius"] ** 2 * np.eye(3)
        parts.append((B1_FOOT["mass"], pf, If))
    b1_mass, b1_com, b1_I = composite(parts)
    foot_z = legs["FR"]["foot"][2]
    standing_height = -foot_z + B1_FOOT["radius"]
    ground_z = -standing_height  # in trunk frame at standing height
    l0 = Z1_LINKS["link00"]
    trunk_mass, trunk_com, trunk_I = composite(
        [(b1_mass, b1_com, b1_I), (l0[1], Z1_MOUNT + np.array(l0[2]), full_inertia(*l0[3]))])

    # link06 + stator composite (in link06 frame)
    l6 = Z1_LINKS["link06"]
    l6_mass, l6_com, l6_I = composite([(l6[1], l6[2], full_inertia(*l6[3])),
                                       (STATOR["mass"], np.array(STATOR["pos"]) + STATOR["com"],
                                        full_inertia(*STATOR["I"]))])

    # ---------------- stage -------------------------------------------------------------------
    path = out_dir / "b1z1.usda"
    stage = new_stage(path)
    root = UsdGeom.Xform.Define(stage, "/b1z1").GetPrim()
    stage.SetDefaultPrim(root)
    UsdPhysics.ArticulationRootAPI.Apply(root)
    root.SetCustomDataByKey("gamma:standing_height", r5(standing_height))
    root.SetCustomDataByKey("gamma:note", "Base joint to the world is added by code (no world joint here). "
                            "Place trunk origin at z = gamma:standing_height for feet touching the ground.")
    root.SetCustomDataByKey("gamma:source", "robosuite-models 1.0.0 (MIT) B1/Z1/Z1-gripper MJCF+OBJ, meshes Unitree BSD-3-Clause")

    def body(name):
        prim = UsdGeom.Xform.Define(stage, f"/b1z1/{name}").GetPrim()
        set_xform(prim, pos[name])
        UsdPhysics.RigidBodyAPI.Apply(prim)
        return prim

    # trunk
    tr = body("trunk")
    set_mass(tr, trunk_mass, trunk_com, trunk_I)
    write_mesh(stage, "/b1z1/trunk/visuals/trunk", b1m["trunk"], GREY)
    write_mesh(stage, "/b1z1/trunk/visuals/z1_link00", z1m["link00"], SILVER, pos=Z1_MOUNT)
    hip_rot = {"FL": np.eye(3), "FR": Rotation.from_euler("x", np.pi).as_matrix(),
               "RL": Rotation.from_euler("y", np.pi).as_matrix(), "RR": Rotation.from_euler("z", np.pi).as_matrix()}
    add_box(stage, "/b1z1/trunk/collisions/trunk_box", (0, 0, 0), TRUNK_BOX)
    add_box(stage, "/b1z1/trunk/collisions/z1_base", Z1_MOUNT + [0, 0, 0.029], (0.1, 0.1, 0.055))
    leg_min_z = []
    for lname, L in legs.items():
        Rh, ph = L["hip"]
        Rt, pt = L["thigh"]
        Rc, pc = L["calf"]
        write_mesh(stage, f"/b1z1/trunk/visuals/{lname}_hip", b1m["hip"], DARK, ph, quat_wxyz(Rh @ hip_rot[lname]))
        write_mesh(stage, f"/b1z1/trunk/visuals/{lname}_thigh", b1m["thigh" if L["left"] > 0 else "thigh_mirror"],
                   GREY, pt, quat_wxyz(Rt))
        write_mesh(stage, f"/b1z1/trunk/visuals/{lname}_calf", b1m["calf"], DARK, pc, quat_wxyz(Rc))
        # collisions: hip motor capsule along y, thigh capsule, calf capsule stopping above ground
        add_capsule(stage, f"/b1z1/trunk/collisions/{lname}_hip", ph + [0, 0.04 * L["left"], 0],
                    ph + [0, -0.04 * L["left"], 0], 0.07)
        t0, t1 = pt, pt + Rt @ np.array([0, 0, -THIGH_L])
        add_capsule(stage, f"/b1z1/trunk/collisions/{lname}_thigh", t0 + (t1 - t0) * 0.1, t1, 0.035)
        r_calf = 0.02
        c0 = pc
        c1 = pc + Rc @ np.array([0, 0, -0.30])  # calf capsule ends 5 cm before the foot centre
        add_capsule(stage, f"/b1z1/trunk/collisions/{lname}_calf", c0, c1, r_calf)
        leg_min_z += [t1[2] - 0.035, c1[2] - r_calf]
    leg_clearance = min(leg_min_z) - ground_z

    # arm links
    colours = {1: SILVER, 2: SILVER, 3: SILVER, 4: SILVER, 5: SILVER, 6: SILVER}
    arm_parts_mass = {}
    for i in range(1, 7):
        n = f"link{i:02d}"
        b = body(n)
        _, m, com, fi = Z1_LINKS[n]
        if n == "link06":
            set_mass(b, l6_mass, l6_com, l6_I)
        else:
            set_mass(b, m, com, full_inertia(*fi))
        arm_parts_mass[n] = m
        write_mesh(stage, f"/b1z1/{n}/visuals/{n}", z1m[n], colours[i])
    write_mesh(stage, "/b1z1/link06/visuals/gripper_stator", stator_m, GREY, pos=STATOR["pos"])
    # arm collision primitives (link frames, q = 0)
    add_box(stage, "/b1z1/link01/collisions/c0", (0, 0, 0.033), (0.065, 0.11, 0.066))
    add_capsule(stage, "/b1z1/link02/collisions/c0", (-0.35, 0, 0), (0, 0, 0), 0.032)
    add_capsule(stage, "/b1z1/link03/collisions/c0", (0.0, 0, 0.0), (0.218, 0, 0.057), 0.03)
    add_capsule(stage, "/b1z1/link04/collisions/c0", (0.0, 0, 0), (0.07, 0, 0), 0.032)
    add_box(stage, "/b1z1/link05/collisions/c0", (0.009, 0, 0.0025), (0.079, 0.065, 0.07))
    add_box(stage, "/b1z1/link06/collisions/c0", (0.0255, 0, 0), (0.051, 0.065, 0.065))
    # gripper stator (link06 frame = stator frame + (0.051,0,0)); mesh analysis: stator body
    # x in [-0.007, 0.07] (stator frame) fills |y|,|z| <= 0.0325/0.041; fixed jaw x in [0.07, 0.149],
    # y in [-0.036, -0.009] (inner face at y = -0.009), |z| <= 0.036
    sx = STATOR["pos"][0]
    add_box(stage, "/b1z1/link06/collisions/stator_body", (sx + 0.0315, -0.002, 0), (0.077, 0.069, 0.082))
    add_box(stage, "/b1z1/link06/collisions/fixed_jaw", (sx + 0.1095, -0.0225, 0), (0.079, 0.027, 0.072))
    gm = body("gripper_mover")
    set_mass(gm, MOVER["mass"], MOVER["com"], full_inertia(*MOVER["I"]))
    write_mesh(stage, "/b1z1/gripper_mover/visuals/gripper_mover", mover_m, SILVER)
    # moving jaw (mover frame at the hinge): finger x in [0.03, 0.10], inner face y = -0.009 at q=0
    add_box(stage, "/b1z1/gripper_mover/collisions/moving_jaw", (0.065, 0.0075, 0), (0.07, 0.033, 0.072))

    # joints
    UsdGeom.Scope.Define(stage, "/b1z1/joints")
    for name, parent, child, axis, lo, hi, fmax in Z1_JOINTS:
        j = UsdPhysics.RevoluteJoint.Define(stage, f"/b1z1/joints/{name}")
        j.CreateBody0Rel().SetTargets([Sdf.Path(f"/b1z1/{parent}")])
        j.CreateBody1Rel().SetTargets([Sdf.Path(f"/b1z1/{child}")])
        j.CreateLocalPos0Attr(Gf.Vec3f(*[r5(v) for v in pos[child] - pos[parent]]))
        j.CreateLocalPos1Attr(Gf.Vec3f(0, 0, 0))
        if axis == "-Z":
            rot = Gf.Quatf(0.0, 1.0, 0.0, 0.0)  # 180 deg about X: joint +Z == link -Z
            axis = "Z"
        else:
            rot = Gf.Quatf(1.0, 0.0, 0.0, 0.0)
        j.CreateLocalRot0Attr(rot)
        j.CreateLocalRot1Attr(rot)
        j.CreateAxisAttr(axis)
        j.CreateLowerLimitAttr(float(round(math.degrees(lo), 4)))
        j.CreateUpperLimitAttr(float(round(math.degrees(hi), 4)))
        drive = UsdPhysics.DriveAPI.Apply(j.GetPrim(), "angular")
        drive.CreateTypeAttr("force")
        drive.CreateStiffnessAttr(0.0)
        drive.CreateDampingAttr(0.0)
        drive.CreateMaxForceAttr(fmax)
        drive.CreateTargetPositionAttr(0.0)
    # collision filtering between arm links that overlap in the folded q = 0 pose
    chain = ["trunk", "link01", "link02", "link03", "link04", "link05", "link06", "gripper_mover"]
    for i, a in enumerate(chain):
        tg = [Sdf.Path(f"/b1z1/{b}") for b in chain[i + 1:i + 4]]
        if tg:
            UsdPhysics.FilteredPairsAPI.Apply(stage.GetPrimAtPath(f"/b1z1/{a}")).CreateFilteredPairsRel().SetTargets(tg)
    stage.GetRootLayer().Save()

    # ---------------- report ------------------------------------------------------------------
    arm_moving = sum(Z1_LINKS[f"link{i:02d}"][1] for i in range(1, 7))
    info.update(
        standing_height=standing_height, leg_shape_clearance=leg_clearance,
        b1_mass=b1_mass, b1_com=b1_com.tolist(), trunk_body_mass=trunk_mass, trunk_com=trunk_com.tolist(),
        z1_arm_mass_incl_link00=arm_moving + l0[1], z1_moving_links_mass=arm_moving,
        gripper_mass=STATOR["mass"] + MOVER["mass"], link06_body_mass=l6_mass,
        total_mass=trunk_mass + arm_moving - l6[1] + l6_mass + MOVER["mass"],
        body_pos_q0={k: v.tolist() for k, v in pos.items()},
        triangles={**{f"b1_{k}": len(v.faces) for k, v in b1m.items()},
                   **{f"z1_{k}": len(v.faces) for k, v in z1m.items()},
                   "stator": len(stator_m.faces), "mover": len(mover_m.faces)},
        file_bytes=path.stat().st_size)
    return info


# --------------------------------------------------------------------------------------------
# objects
# --------------------------------------------------------------------------------------------
RS_OBJ = "robosuite/models/assets/objects/meshes"
# name: (source key, path, rotation (euler xyz deg) applied first, scale xyz (after rotation), mass kg, note)
OBJECTS = {
    "bottle": ("robosuite", f"{RS_OBJ}/bottle.stl", (0, 0, 0), (1.2, 1.2, 1.2), 0.50, "500 ml water bottle (full)"),
    "bread": ("robosuite", f"{RS_OBJ}/bread.stl", (0, 0, 0), (1.3, 1.3, 1.1), 0.08, "bread roll"),
    "can": ("robosuite", f"{RS_OBJ}/can.stl", (0, 0, 0), (1.32, 1.32, 1.52), 0.35, "330 ml soda can (full)"),
    "cereal": ("robosuite", f"{RS_OBJ}/cereal.stl", (0, 0, 0), (1.8, 1.8, 1.8), 0.45, "cereal box (375 g)"),
    "lemon": ("robosuite", f"{RS_OBJ}/lemon.stl", (0, 0, 0), (1.55, 1.375, 1.375), 0.10, "lemon"),
    "milk": ("robosuite", f"{RS_OBJ}/milk.stl", (0, 0, 0), (1.3, 1.3, 1.0), 0.55, "0.5 l milk carton (full)"),
    "mug": ("pybullet", "pybullet_data/objects/mug.obj", (0, 0, 0), (1.0, 1.0, 1.0), 0.35, "ceramic mug"),
    "duck": ("pybullet", "pybullet_data/duck.obj", (90, 0, 0), (0.05, 0.05, 0.05), 0.05, "rubber duck"),
    # The teddy is built lying on its side: its upright pose is not a rest pose (the centre of mass
    # projects 1.6 cm outside a 0.26 cm^2 support) and it tipped into this pose in every scene. The
    # rotation is the source's x 90 followed by the convex hull's stable pose with that world up
    # (trimesh.poses.compute_stable_poses, probability 0.15), its yaw dropped (docs/PERCEPTION.md).
    "teddy": ("pybullet", "pybullet_data/teddy2_VHACD_CHs.obj", (-161.9, 30.6, 0), (0.13, 0.13, 0.13), 0.08,
              "small plush teddy bear lying on its side (union of V-HACD convex pieces)"),
    "domino": ("pybullet", "pybullet_data/domino/domino.obj", (0, 0, 0), (1.0, 1.0, 1.0), 0.015, "domino tile, standing on its short edge"),
    "toy_brick": ("pybullet", "pybullet_data/lego/lego.obj", (90, 0, 0), (0.1, 0.1, 0.1), 0.012, "2x2 toy brick (Duplo-sized)"),
}
LIC = {
    "robosuite": "MIT (robosuite 1.5.2, Copyright (c) 2022 Stanford Vision and Learning Lab and UT Robot Perception and Learning Lab); see LICENSES/robosuite-LICENSE",
    "pybullet": "zlib (pybullet 3.2.7 / Bullet Physics pybullet_data; model by Erwin Coumans); see LICENSES/pybullet-LICENSE.txt",
}
COLORS = {"bottle": (0.6, 0.8, 0.9), "bread": (0.8, 0.6, 0.35), "can": (0.8, 0.1, 0.1), "cereal": (0.9, 0.75, 0.2),
          "lemon": (0.95, 0.9, 0.2), "milk": (0.95, 0.95, 0.95), "mug": (0.9, 0.3, 0.3), "duck": (1.0, 0.85, 0.1),
          "teddy": (0.6, 0.4, 0.25), "domino": (0.1, 0.1, 0.1), "toy_brick": (0.1, 0.4, 0.9)}


def build_objects(srcs: dict, out_dir: Path, info: dict):
    out_dir.mkdir(parents=True, exist_ok=True)
    index = []
    for name, (skey, rel, rot, scale, mass, note) in OBJECTS.items():
        m = load_mesh(srcs[skey], rel)
        R = Rotation.from_euler("xyz", rot, degrees=True).as_matrix()
        m.vertices = (m.vertices @ R.T) * np.array(scale)
        m = decimate(m, 1500)
        trimesh.repair.fix_normals(m)
        if not m.is_watertight:
            trimesh.repair.fill_holes(m)
        lo, hi = m.bounds
        m.vertices = m.vertices - np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
        m.vertices = np.round(m.vertices, 5)
        hull = m.convex_hull
        # mass properties of the (convex-hull) collision shape at the authored mass
        hull.density = mass / hull.volume
        com = hull.center_mass
        I = hull.moment_inertia  # about COM
        stage = new_stage(out_dir / name / f"{name}.usda")
        root = UsdGeom.Xform.Define(stage, f"/{name}").GetPrim()
        stage.SetDefaultPrim(root)
        UsdPhysics.RigidBodyAPI.Apply(root)
        set_mass(root, mass, com, I)
        root.SetCustomDataByKey("gamma:source", f"{skey}: {rel}")
        root.SetCustomDataByKey("gamma:license", LIC[skey])
        root.SetCustomDataByKey("gamma:description", note)
        root.SetCustomDataByKey("gamma:modifications",
                                f"rotated {list(rot)} deg (xyz), scaled {list(scale)}, decimated to <=1500 tris, "
                                "bottom at z=0 and centred in x/y")
        mesh = write_mesh(stage, f"/{name}/mesh", m, COLORS[name])
        UsdPhysics.CollisionAPI.Apply(mesh.GetPrim())
        UsdPhysics.MeshCollisionAPI.Apply(mesh.GetPrim()).CreateApproximationAttr(UsdPhysics.Tokens.convexHull)
        stage.GetRootLayer().Save()
        ext = (m.bounds[1] - m.bounds[0]).tolist()
        index.append(dict(name=name, file=f"{name}/{name}.usda", source=f"{skey}: {rel}",
                          license="MIT" if skey == "robosuite" else "zlib", mass_kg=mass,
                          bbox_m=[round(v, 4) for v in ext], triangles=int(len(m.faces)),
                          watertight=bool(m.is_watertight), description=note))
    with open(out_dir / "index.yaml", "w") as f:
        f.write("# Generated by tools/build_assets.py - do not edit by hand.\n")
        f.write("# Each file: one rigid body (defaultPrim /<name>) with one UsdGeom.Mesh child 'mesh'\n")
        f.write("# (CollisionAPI, convexHull approximation); bottom at z = 0, centred in x/y; metres, kg.\n")
        f.write("objects:\n")
        for e in index:
            f.write(f"  - name: {e['name']}\n")
            for k in ("file", "source", "license", "mass_kg", "bbox_m", "triangles", "watertight", "description"):
                v = e[k]
                if isinstance(v, str):
                    v = json.dumps(v)
                elif isinstance(v, bool):
                    v = "true" if v else "false"
                elif isinstance(v, list):
                    v = "[" + ", ".join(f"{x:.4f}" for x in v) + "]"
                f.write(f"    {k}: {v}\n")
    info["objects"] = index


def write_licenses(rm: Source, rs: Source, pb: Source):
    OUT_ROBOT.mkdir(parents=True, exist_ok=True)
    (OUT_ROBOT / "LICENSE-robosuite-models-MIT").write_bytes(rm.read(rm.find("robosuite_models-1.0.0.dist-info/LICENSE")))
    (OUT_ROBOT / "LICENSE-Unitree-BSD-3-Clause").write_bytes(
        UNITREE_HEADER.encode() + rm.read(f"{RM_ROOT}/robots/h1/LICENSE"))
    lic = OUT_OBJ / "LICENSES"
    lic.mkdir(parents=True, exist_ok=True)
    (lic / "robosuite-LICENSE").write_bytes(rs.read(rs.find("robosuite-1.5.2.dist-info/licenses/LICENSE")))
    (lic / "pybullet-LICENSE.txt").write_bytes(pb.read(pb.find("pybullet-3.2.7.dist-info/LICENSE.txt")))
    (lic / "pybullet_data-domino-license.txt").write_bytes(pb.read("pybullet_data/domino/license.txt"))


UNITREE_HEADER = """Unitree Robotics BSD 3-Clause notice for the Unitree B1 / Z1 / Z1-gripper meshes used in
b1z1.usda (decimated OBJ meshes from robosuite-models 1.0.0, originally from Unitree's
unitree_ros / z1 description packages). robosuite-models ships no separate licence file beside
its B1/Z1 meshes; the text below is Unitree's BSD-3-Clause licence exactly as robosuite-models
1.0.0 ships it for its other Unitree model (robosuite_models/assets/robots/h1/LICENSE).

----------------------------------------------------------------------------------------------
"""


def print_report(info: dict, path: str | None) -> None:
    """Print the build summary ``info`` as JSON, and write it to ``path`` where given (``--report``)."""
    text = json.dumps(info, indent=1, default=float)
    if path:
        Path(path).write_text(text)
    print(text)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robosuite-models", default=DEF_RM,
                    help="unpacked robosuite_models-1.0.0 wheel dir (with dist-info) or the .whl")
    ap.add_argument("--robosuite", default=DEF_RS, help="robosuite-1.5.2 .whl or unpacked dir (with dist-info)")
    ap.add_argument("--pybullet", default=DEF_PB, help="pybullet-3.2.7 .whl or unpacked dir (with dist-info)")
    ap.add_argument("--only", choices=["robot", "objects"], default=None)
    ap.add_argument("--report", default=None, help="write a JSON summary here")
    a = ap.parse_args()
    rm, rs, pb = Source(a.robosuite_models), Source(a.robosuite), Source(a.pybullet)
    np.random.seed(0)
    info = {}
    write_licenses(rm, rs, pb)
    if a.only in (None, "robot"):
        build_robot(rm, OUT_ROBOT, info)
    if a.only in (None, "objects"):
        build_objects({"robosuite": rs, "pybullet": pb}, OUT_OBJ, info)
    print_report(info, a.report)


if __name__ == "__main__":
    main()
