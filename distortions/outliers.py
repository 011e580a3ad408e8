"""``outlyingReconNoise``: small floating spheres appended around the mesh.

n spheres of radius r·A (A = mesh scale); centres uniform in the axis-aligned cube of edge
(1 + 6r)·A centred on the bounding-box centre. Each sphere is an icosphere with ``subdivisions``
subdivisions (1 → 42 vertices, 80 faces), appended as its own connected component after the
original vertices and faces, in the order the centres were drawn.
"""
from __future__ import annotations

import numpy as np
import trimesh

from .common import bbox_center, mesh_scale, new_mesh


def outlying_spheres(
    mesh: trimesh.Trimesh, n: int, r: float, subdivisions: int, rng: np.random.Generator
) -> trimesh.Trimesh:
    a = mesh_scale(mesh)
    edge = (1.0 + 6.0 * r) * a
    centres = bbox_center(mesh) + (rng.random((int(n), 3)) - 0.5) * edge
    sphere = trimesh.creation.icosphere(subdivisions=int(subdivisions), radius=r * a)
    sv = np.asarray(sphere.vertices, dtype=np.float64)
    sf = np.asarray(sphere.faces, dtype=np.int64)
    base = len(mesh.vertices)
    vertices = [np.asarray(mesh.vertices, dtype=np.float64)] + [sv + c for c in centres]
    faces = [np.asarray(mesh.faces, dtype=np.int64)] + [
        sf + base + i * len(sv) for i in range(len(centres))
    ]
    return new_mesh(np.concatenate(vertices), np.concatenate(faces))
