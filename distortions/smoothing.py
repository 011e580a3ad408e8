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
    """``iterations`` Taubin λ/μ iterations (each: one λ step, then one μ step)."""
    k = umbrella_operator(mesh)
    v = np.array(mesh.vertices, dtype=np.float64)
    for _ in range(int(iterations)):
        v = v + lam * (k @ v)
        v = v + mu * (k @ v)
    return new_mesh(v, mesh.faces)
