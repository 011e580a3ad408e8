"""Gaussian vertex noise: ``impulse`` (on a random r % of the vertices) and ``whiteNoise`` (on all).

Noise is i.i.d. N(0, (σ·A/100)²) per coordinate, with ``A`` the mesh scale (docs/compare.md (Mesh input)).
"""
from __future__ import annotations

import numpy as np
import trimesh

from .common import mesh_scale, new_mesh, round_half_up


def impulse(mesh: trimesh.Trimesh, r: float, sigma: float, rng: np.random.Generator) -> trimesh.Trimesh:
    """Impulse noise: displace round(r·N/100) vertices, chosen without replacement, by
    N(0, (σ·A/100)²) noise per coordinate (A = ``mesh_scale(mesh)``).

    Parameters
    ----------
    mesh : trimesh.Trimesh
        A validated mesh (``distortions.apply`` validates any input); never modified.
    r : float
        Percent of the vertices displaced (halves round up).
    sigma : float
        Standard deviation of the noise, percent of A.
    rng : numpy.random.Generator
        The seeded random stream.

    Returns
    -------
    trimesh.Trimesh
        A new mesh, with the same faces.

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> sphere = trimesh.creation.icosphere(subdivisions=2)     # 162 vertices, radius 1, A = 2
    >>> from distortions.noise import impulse
    >>> noisy = impulse(sphere, r=10, sigma=1.0, rng=np.random.default_rng(0))
    >>> int((noisy.vertices != sphere.vertices).any(axis=1).sum())   # round(10 % of 162)
    16
    """
    v = np.array(mesh.vertices, dtype=np.float64)
    count = round_half_up(r * len(v) / 100.0)
    chosen = rng.choice(len(v), size=count, replace=False)
    v[chosen] += rng.normal(0.0, sigma * mesh_scale(mesh) / 100.0, size=(count, 3))
    return new_mesh(v, mesh.faces)


def white_noise(mesh: trimesh.Trimesh, sigma: float, rng: np.random.Generator) -> trimesh.Trimesh:
    """White noise: displace every vertex by N(0, (σ·A/100)²) noise per coordinate
    (A = ``mesh_scale(mesh)``).

    Parameters
    ----------
    mesh : trimesh.Trimesh
        A validated mesh (``distortions.apply`` validates any input); never modified.
    sigma : float
        Standard deviation of the noise, percent of A.
    rng : numpy.random.Generator
        The seeded random stream.

    Returns
    -------
    trimesh.Trimesh
        A new mesh, with the same faces.

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> sphere = trimesh.creation.icosphere(subdivisions=2)     # 162 vertices, radius 1, A = 2
    >>> from distortions.noise import white_noise
    >>> noisy = white_noise(sphere, sigma=1.0, rng=np.random.default_rng(0))
    >>> round(float((noisy.vertices - sphere.vertices).std()), 3)   # 1 % of A = 0.02
    0.02
    """
    v = np.asarray(mesh.vertices, dtype=np.float64)
    return new_mesh(v + rng.normal(0.0, sigma * mesh_scale(mesh) / 100.0, size=v.shape), mesh.faces)
