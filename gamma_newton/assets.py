"""Asset lookup: the robot USD and the object meshes shipped under ``assets/usd/``.

Missing files fail here with the path that was looked for and how to regenerate it.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

__all__ = ["REPO_ROOT", "ASSET_ROOT", "ObjectAsset", "ObjectInfo", "asset_path", "load_object_index", "load_object_mesh"]

REPO_ROOT = Path(__file__).resolve().parent.parent
ASSET_ROOT = REPO_ROOT / "assets" / "usd"
_REGENERATE = "regenerate the assets with `python tools/build_assets.py` (see docs/ASSETS.md)"


def asset_path(relative: str | Path) -> Path:
    """Absolute path of an asset given relative to the repository root; raises if missing."""
    path = Path(relative)
    if not path.is_absolute():
        path = REPO_ROOT / path
    if not path.is_file():
        raise FileNotFoundError(f"asset file not found: {path}; check the config path or {_REGENERATE}")
    return path


@dataclass(frozen=True)
class ObjectInfo:
    """What scene generation needs to know about an object asset."""

    name: str
    half_extents: tuple[float, float, float]
    """Half size of the axis-aligned bounding box in the object frame [m]; the mesh's origin is the
    centre of its bottom face."""

    @property
    def footprint_radius(self) -> float:
        return float(np.hypot(self.half_extents[0], self.half_extents[1]))


@dataclass(frozen=True)
class ObjectAsset:
    name: str
    usd: Path
    mass: float
    """[kg]"""
    info: ObjectInfo


@functools.lru_cache(maxsize=None)
def load_object_index() -> dict[str, ObjectAsset]:
    """All shipped objects by name, from ``assets/usd/objects/index.yaml``."""
    index_file = asset_path(ASSET_ROOT / "objects" / "index.yaml")
    entries = yaml.safe_load(index_file.read_text())
    if isinstance(entries, dict):
        entries = entries.get("objects", entries)
    objects: dict[str, ObjectAsset] = {}
    for entry in entries:
        name = str(entry["name"])
        usd = asset_path(index_file.parent / entry["file"])
        half = tuple(float(v) / 2 for v in entry["bbox_m"])
        objects[name] = ObjectAsset(name, usd, float(entry["mass_kg"]), ObjectInfo(name, half))
    return objects


def resolve_object_pool(names: list[str]) -> list[str]:
    """Expand ``["*"]`` to every shipped object; reject unknown names with the known ones."""
    index = load_object_index()
    if list(names) == ["*"]:
        return sorted(index)
    unknown = [n for n in names if n not in index]
    if unknown:
        raise ValueError(f"unknown object(s) {unknown} in scene.objects; shipped objects: {', '.join(sorted(index))}")
    return list(names)


@functools.lru_cache(maxsize=None)
def load_object_mesh(name: str) -> tuple[np.ndarray, np.ndarray]:
    """Triangle mesh of an object: vertices (V, 3) float32 [m], indices (T*3,) int32.

    The first ``UsdGeom.Mesh`` in the object's USD, with its local transform applied.
    """
    from pxr import Usd, UsdGeom

    asset = load_object_index()[name]
    stage = Usd.Stage.Open(str(asset.usd))
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.Mesh):
            mesh = UsdGeom.Mesh(prim)
            points = np.asarray(mesh.GetPointsAttr().Get(), dtype=np.float64)
            counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get(), dtype=np.int64)
            indices = np.asarray(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int64)
            xf = UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(Usd.TimeCode.Default())
            m = np.array(xf, dtype=np.float64)  # row-vector convention: p' = p @ m
            points = points @ m[:3, :3] + m[3, :3]
            tris = _triangulate(counts, indices)
            return points.astype(np.float32), tris.astype(np.int32).ravel()
    raise ValueError(f"{asset.usd} holds no UsdGeom.Mesh; {_REGENERATE}")


def _triangulate(counts: np.ndarray, indices: np.ndarray) -> np.ndarray:
    if np.all(counts == 3):
        return indices.reshape(-1, 3)
    tris = []
    start = 0
    for c in counts:
        face = indices[start : start + c]
        for k in range(1, c - 1):
            tris.append((face[0], face[k], face[k + 1]))
        start += c
    return np.asarray(tris, dtype=np.int64)


def mesh_volume(vertices: np.ndarray, indices: np.ndarray) -> float:
    """Enclosed volume of a closed triangle mesh [m^3] (divergence theorem; absolute value)."""
    tri = vertices[indices.reshape(-1, 3)].astype(np.float64)
    return float(abs(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum()) / 6.0)
