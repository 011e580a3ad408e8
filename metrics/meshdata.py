"""Plain mesh data shared by the metrics: canonical arrays and a content digest.

A mesh is a ``trimesh.Trimesh`` or a ``(vertices, faces)`` pair of array-likes.
"""
from __future__ import annotations

import hashlib

import numpy as np


def mesh_arrays(mesh) -> tuple[np.ndarray, np.ndarray]:
    """Return (vertices float64 C-order (N, 3), faces int64 C-order (M, 3)) of a mesh.

    ``mesh`` is a ``trimesh.Trimesh`` or a ``(vertices, faces)`` pair of array-likes.
    """
    if hasattr(mesh, "vertices") and hasattr(mesh, "faces"):
        vertices, faces = mesh.vertices, mesh.faces
    else:
        vertices, faces = mesh
    vertices = np.ascontiguousarray(vertices, dtype=np.float64)
    faces = np.ascontiguousarray(faces, dtype=np.int64)
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise ValueError(f"vertices must have shape (N, 3), got {vertices.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise ValueError(f"faces must have shape (M, 3), got {faces.shape}")
    if not np.isfinite(vertices).all():
        raise ValueError("vertices contain non-finite coordinates")
    if len(faces) and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise ValueError(f"face index out of range for {len(vertices)} vertices")
    return vertices, faces


def mesh_digest(mesh) -> bytes:
    """SHA-256 of the mesh content: both array shapes (int64), then the float64 vertex bytes and
    the int64 face bytes (C order). Identical arrays, whatever their input dtype, share a digest."""
    vertices, faces = mesh_arrays(mesh)
    digest = hashlib.sha256(np.array(vertices.shape + faces.shape, dtype="<i8").tobytes())
    digest.update(vertices.tobytes())
    digest.update(faces.tobytes())
    return digest.digest()
