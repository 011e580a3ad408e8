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
    """Outlying reconstruction noise: ``n`` small spheres floating around the mesh.

    Centres uniform in the cube of edge (1 + 6r)·A about the bounding-box centre
    (A = ``mesh_scale(mesh)``); each sphere is appended as its own connected component after the
    mesh's vertices and faces, in the order the centres were drawn.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        A validated mesh (``distortions.apply`` validates any input); never modified.
    n : int
        Number of spheres.
    r : float
        Sphere radius as a fraction of A.
    subdivisions : int
        Icosphere subdivisions of each sphere (1: 42 vertices, 80 faces).
    rng : numpy.random.Generator
        The seeded random stream.

    Returns
    -------
    trimesh.Trimesh
        A new mesh: the input's vertices and faces first, then the spheres'.

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> sphere = trimesh.creation.icosphere(subdivisions=2)     # 162 vertices, radius 1, A = 2
    >>> from distortions.outliers import outlying_spheres
    >>> out = outlying_spheres(sphere, n=3, r=0.05, subdivisions=1, rng=np.random.default_rng(0))
    >>> len(out.vertices), out.body_count            # 162 + 3 × 42 vertices, 4 components
    (288, 4)
    """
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
