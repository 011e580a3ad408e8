"""Mesh loading, validation and saving (SPEC §1).

Meshes are plain ``trimesh.Trimesh`` objects with float64 vertices and int64 triangle faces.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import trimesh

from .errors import ShapeGradingError
from .fileio import atomic_path


class MeshError(ShapeGradingError, ValueError):
    """A mesh file that cannot be used; the message names the file and the reason."""


def validate(vertices, faces, source: str = "<mesh>") -> trimesh.Trimesh:
    """Check raw arrays and return a ``Trimesh`` (bit-identical vertices merged, unused dropped)."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3:
        raise MeshError(f"{source}: vertices must be an (N, 3) array, got shape {v.shape}")
    if f.size == 0:
        raise MeshError(f"{source}: mesh has no faces")
    if f.ndim != 2 or f.shape[1] != 3:
        raise MeshError(f"{source}: faces must be an (M, 3) array of triangles, got shape {f.shape}")
    if not np.all(np.isfinite(v)):
        bad = int(np.count_nonzero(~np.isfinite(v).all(axis=1)))
        raise MeshError(f"{source}: {bad} vertices have non-finite coordinates (NaN or inf)")
    f = f.astype(np.int64)
    if f.min() < 0 or f.max() >= len(v):
        raise MeshError(
            f"{source}: face index out of range (indices {f.min()}..{f.max()}, {len(v)} vertices)"
        )
    # merge bit-identical positions, then drop unreferenced vertices
    _, first, inverse = np.unique(v, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)  # keep first-occurrence order for determinism
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    v = v[np.sort(first)]
    f = rank[inverse.reshape(-1)][f]
    used = np.zeros(len(v), dtype=bool)
    used[f.ravel()] = True
    remap = np.cumsum(used) - 1
    return trimesh.Trimesh(vertices=v[used], faces=remap[f], process=False)


def load_mesh(path: str | os.PathLike) -> trimesh.Trimesh:
    """Load any format trimesh reads; scenes are concatenated, polygons triangulated."""
    path = Path(path)
    if not path.is_file():
        raise MeshError(f"{path}: file not found")
    try:
        loaded = trimesh.load(path, force="mesh", process=False, skip_materials=True)
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise MeshError(f"{path}: cannot read mesh ({type(exc).__name__}: {exc})") from None
    if not isinstance(loaded, trimesh.Trimesh):
        raise MeshError(f"{path}: file holds no triangle mesh")
    return validate(loaded.vertices, loaded.faces, source=str(path))


def save_ply(mesh: trimesh.Trimesh, path: str | os.PathLike) -> None:
    """Binary little-endian PLY with float64 vertices and int32 faces, written atomically."""
    v = np.ascontiguousarray(mesh.vertices, dtype="<f8")
    f = np.ascontiguousarray(mesh.faces, dtype="<i4")
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        f"element vertex {len(v)}\nproperty double x\nproperty double y\nproperty double z\n"
        f"element face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n"
    ).encode("ascii")
    rows = np.empty(len(f), dtype=[("n", "u1"), ("idx", "<i4", (3,))])
    rows["n"] = 3
    rows["idx"] = f
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(header)
            fh.write(v.tobytes())
            fh.write(rows.tobytes())

