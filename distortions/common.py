"""Helpers shared by the distortions: mesh scale, bounding-box centre, half-up rounding."""
from __future__ import annotations

import math

import numpy as np
import trimesh


def mesh_scale(mesh: trimesh.Trimesh) -> float:
    """The mesh scale A: the largest side of the axis-aligned bounding box (docs/compare.md, Mesh
    input); distortion magnitudes are relative to it.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The mesh.

    Returns
    -------
    float
        In the mesh's units.

    Examples
    --------
    >>> import trimesh
    >>> from distortions import mesh_scale
    >>> mesh_scale(trimesh.creation.box(extents=(1.0, 3.0, 2.0)))
    3.0
    """
    v = np.asarray(mesh.vertices, dtype=np.float64)
    return float((v.max(axis=0) - v.min(axis=0)).max())


def bbox_center(mesh: trimesh.Trimesh) -> np.ndarray:
    """Centre of the axis-aligned bounding box, shape (3,)."""
    v = np.asarray(mesh.vertices, dtype=np.float64)
    return (v.max(axis=0) + v.min(axis=0)) / 2.0


def round_half_up(x: float) -> int:
    """``round`` of Table 1 (``round(r·N/100)``, ``round(s·N)``): halves go up, not to even."""
    return int(math.floor(x + 0.5))


def new_mesh(vertices, faces) -> trimesh.Trimesh:
    """A ``Trimesh`` exactly as given (float64 vertices, int64 faces, no processing)."""
    return trimesh.Trimesh(
        vertices=np.asarray(vertices, dtype=np.float64),
        faces=np.asarray(faces, dtype=np.int64),
        process=False,
    )
