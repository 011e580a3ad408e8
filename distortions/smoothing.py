"""``smoothness``: Taubin λ/μ smoothing with umbrella (uniform) weights.

One iteration is a λ step followed by a μ step, each ``V ← V + t·(mean of neighbours − V)``
(Taubin 1995), with ``t = λ`` (> 0, shrinking) then ``t = μ`` (< 0, inflating).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import trimesh

from .common import new_mesh


def umbrella_operator(mesh: trimesh.Trimesh) -> sp.csr_matrix:
    """Sparse ``K = D⁻¹A − I`` over mesh edges: ``(K·V)_i`` = mean of i's neighbours − V_i.

    A vertex without neighbours gets a zero row (it never moves).
    """
    n = len(mesh.vertices)
    e = np.asarray(mesh.edges_unique, dtype=np.int64)
    rows = np.concatenate([e[:, 0], e[:, 1]])
    cols = np.concatenate([e[:, 1], e[:, 0]])
    adjacency = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    degree = np.asarray(adjacency.sum(axis=1)).ravel()
    inv = np.divide(1.0, degree, out=np.zeros(n), where=degree > 0)
    return (sp.diags(inv) @ adjacency - sp.diags((degree > 0).astype(float))).tocsr()


def taubin(mesh: trimesh.Trimesh, iterations: int, lam: float, mu: float) -> trimesh.Trimesh:
    """Smoothness: ``iterations`` Taubin λ/μ iterations (each one λ step, then one μ step) with
    the umbrella operator (``umbrella_operator``: the mean of the neighbours minus the vertex).

    Parameters
    ----------
    mesh : trimesh.Trimesh
        A validated mesh (``distortions.apply`` validates any input); never modified.
    iterations : int
        Taubin iterations.
    lam : float
        The shrinking factor λ > 0.
    mu : float
        The inflating factor μ < 0 (|μ| > λ).

    Returns
    -------
    trimesh.Trimesh
        A new mesh, with the same faces.

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> sphere = trimesh.creation.icosphere(subdivisions=2)     # 162 vertices, radius 1, A = 2
    >>> from distortions.noise import white_noise
    >>> from distortions.smoothing import taubin
    >>> noisy = white_noise(sphere, sigma=1.0, rng=np.random.default_rng(0))
    >>> smooth = taubin(noisy, iterations=10, lam=0.5, mu=-0.53)
    >>> radius_spread = lambda m: float(np.linalg.norm(m.vertices, axis=1).std())
    >>> round(radius_spread(noisy), 4), round(radius_spread(smooth), 4)
    (0.0207, 0.0087)
    """
    k = umbrella_operator(mesh)
    v = np.array(mesh.vertices, dtype=np.float64)
    for _ in range(int(iterations)):
        v = v + lam * (k @ v)
        v = v + mu * (k @ v)
    return new_mesh(v, mesh.faces)
