"""Plain mesh data shared by the metrics: canonical arrays and a content digest.

A mesh is a ``trimesh.Trimesh`` or a ``(vertices, faces)`` pair of array-likes (see
:mod:`meshinput`, the project's one mesh input).
"""
from __future__ import annotations

import hashlib

import numpy as np
import trimesh

from meshinput import as_mesh, check_arrays


def mesh_arrays(mesh) -> tuple[np.ndarray, np.ndarray]:
    """Return (vertices float64 C-order (N, 3), faces int64 C-order (M, 3)) of a mesh.

    ``mesh`` is a ``trimesh.Trimesh`` or a ``(vertices, faces)`` pair, taken as given after
    :func:`meshinput.check_arrays`; anything else (a path, a scene, ...) goes through
    :func:`meshinput.as_mesh`. The registry metrics pass every input through ``as_mesh`` first.
    """
    if isinstance(mesh, trimesh.Trimesh):
        return check_arrays(mesh.vertices, mesh.faces)
    if isinstance(mesh, (tuple, list)) and len(mesh) == 2:
        return check_arrays(*mesh)
    found = as_mesh(mesh)
    return check_arrays(found.vertices, found.faces)


def mesh_digest(mesh) -> bytes:
    """SHA-256 of the mesh content: both array shapes (int64), then the float64 vertex bytes and
    the int64 face bytes (C order). Identical arrays, whatever their input dtype, share a digest."""
    vertices, faces = mesh_arrays(mesh)
    digest = hashlib.sha256(np.array(vertices.shape + faces.shape, dtype="<i8").tobytes())
    digest.update(vertices.tobytes())
    digest.update(faces.tobytes())
    return digest.digest()
