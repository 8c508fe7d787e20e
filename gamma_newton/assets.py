"""Asset lookup: the robot USD and the object meshes shipped under ``assets/usd/``.

Missing files fail here with the path that was looked for and how to regenerate it.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

__all__ = [
    "REPO_ROOT", "ASSET_ROOT", "ObjectAsset", "ObjectInfo", "asset_path", "load_object_index", "load_object_mesh",
    "support_margin",
]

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


def support_margin(vertices: np.ndarray, center_of_mass: np.ndarray, tolerance: float = 1e-3) -> float:
    """Signed distance [m] from the centre of mass's floor projection to the edge of the support polygon.

    The support polygon is the convex hull, in x/y, of the vertices within ``tolerance`` [m] of the
    lowest one: where a rigid body (or its convex hull, which has the same lowest vertices) touches
    a flat floor in the pose the vertices are given in, z up. Positive: the body rests in that pose,
    and a push must tip the centre of mass that far sideways; negative: it topples. Fewer than three
    support points (or collinear ones) give a polygon of no area, and the margin is minus the
    distance to the nearest support point or segment.

    Args:
        vertices: (V, 3) [m].
        center_of_mass: (3,) [m], in the vertices' frame.
        tolerance: [m] height above the lowest vertex that still touches the floor.
    """
    from scipy.spatial import ConvexHull, QhullError

    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
        raise ValueError(f"vertices must be (V, 3) with V > 0, got shape {v.shape}")
    c = np.asarray(center_of_mass, dtype=np.float64).reshape(3)[:2]
    low = v[v[:, 2] <= v[:, 2].min() + tolerance, :2]
    try:
        ring = low[ConvexHull(low).vertices]  # counter-clockwise
    except (QhullError, ValueError):  # a point or a segment: no area to rest on
        axis = low[np.argmax(np.linalg.norm(low - low[0], axis=1))] - low[0]
        along = (low - low[0]) @ axis
        ends = low[[np.argmin(along), np.argmax(along)]]
        return -_distance_to_segments(c, ends[:1], ends[1:])
    edges = np.roll(ring, -1, axis=0) - ring
    inward = np.stack([-edges[:, 1], edges[:, 0]], axis=1) / np.linalg.norm(edges, axis=1, keepdims=True)
    signed = ((c - ring) * inward).sum(axis=1)  # >= 0 on the inner side of every edge
    if (signed >= 0.0).all():
        return float(signed.min())
    return -_distance_to_segments(c, ring, ring + edges)


def _distance_to_segments(point: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> float:
    """Least distance from ``point`` (2,) to the segments ``starts`` -> ``ends`` (S, 2); a segment may be a point."""
    span = ends - starts
    length2 = np.maximum((span * span).sum(axis=1), 1e-30)
    t = np.clip(((point - starts) * span).sum(axis=1) / length2, 0.0, 1.0)
    return float(np.linalg.norm(starts + t[:, None] * span - point, axis=1).min())
