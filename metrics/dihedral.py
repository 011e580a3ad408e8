"""``dihedral_error``: the plain mean difference of the signed dihedral angles of two meshes that
share connectivity (docs/metrics.md#dihedral_error).

This is **not** DAME (Váša & Rus 2012, "Dihedral Angle Mesh Error", Computer Graphics Forum
31(5)). DAME compares the same oriented dihedral angles but weights each edge's difference by a
masking term (local roughness) and a visibility term; those exact formulas and constants could not
be found in any source reachable here, so they are not guessed. This module keeps DAME's
geometric core only:

    dihedral_error = (1/|E|) Σ_{e ∈ E} wrap(|φ_test(e) − φ_ref(e)|),   wrap(d) = min(d, 2π − d)

over the interior edges E (exactly two incident faces), where φ(e) ∈ (−π, π] is the signed
bending angle between the unit normals n₁, n₂ of the two faces of e, φ = atan2(ê·(n₁×n₂), n₁·n₂)
with ê the edge's direction in the first face: 0 for a flat edge, positive for a convex fold
of an outward-oriented surface. In radians, unweighted, in [0, π].

It is defined only when both meshes have the same vertex count and the same faces (the same
oriented triangles over the same vertex indices, in any order); otherwise
:class:`metrics.errors.MetricNotApplicable` says why. Invariant to rigid motion, uniform
scaling and a consistent relabelling of the vertices of both meshes.

Pure library: numpy only.
"""
from __future__ import annotations

import numpy as np

from .errors import MetricNotApplicable
from .meshdata import mesh_arrays

__all__ = ["dihedral_error", "interior_edges", "shared_connectivity", "signed_dihedral_angles"]


def _canonical(faces: np.ndarray) -> np.ndarray:
    """Each face rotated (orientation kept) so that its smallest index comes first."""
    k = np.argmin(faces, axis=1)
    idx = (k[:, None] + np.arange(3)[None, :]) % 3
    return np.take_along_axis(faces, idx, axis=1)


def shared_connectivity(test, reference) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(test vertices, reference vertices, faces) for two meshes with one connectivity; the
    faces are the reference's. Raises :class:`MetricNotApplicable` naming the difference."""
    vt, ft = mesh_arrays(test)
    vr, fr = mesh_arrays(reference)
    if len(vt) != len(vr):
        raise MetricNotApplicable(
            f"needs shared connectivity: the test mesh has {len(vt)} vertices, the reference "
            f"{len(vr)}")
    if len(ft) != len(fr):
        raise MetricNotApplicable(
            f"needs shared connectivity: the test mesh has {len(ft)} faces, the reference "
            f"{len(fr)}")
    if not np.array_equal(ft, fr):
        ct, cr = _canonical(ft), _canonical(fr)
        n = max(len(vt), 1)
        kt = (ct[:, 0] * n + ct[:, 1]) * n + ct[:, 2]
        kr = (cr[:, 0] * n + cr[:, 1]) * n + cr[:, 2]
        missing = int(np.count_nonzero(~np.isin(kt, kr)))
        if missing or not np.array_equal(np.sort(kt), np.sort(kr)):
            raise MetricNotApplicable(
                f"needs shared connectivity: {max(missing, 1)} of the test mesh's {len(ft)} "
                "faces are not faces of the reference (same vertex count, different triangles)")
    return vt, vr, fr


def interior_edges(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(edges (E, 2) as directed in their first face, first face, second face) of every edge
    with exactly two incident faces; boundary and non-manifold edges are left out."""
    f = np.asarray(faces, dtype=np.int64)
    m = len(f)
    a = f.ravel()
    b = np.roll(f, -1, axis=1).ravel()
    face = np.repeat(np.arange(m), 3)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    n = int(f.max()) + 1 if m else 1
    key = lo * n + hi
    order = np.lexsort((face, key))
    key, a, b, face = key[order], a[order], b[order], face[order]
    _, start, count = np.unique(key, return_index=True, return_counts=True)
    two = start[count == 2]
    return np.stack([a[two], b[two]], axis=1), face[two], face[two + 1]


def _unit_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    nrm = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    length = np.linalg.norm(nrm, axis=1)
    length[length == 0] = 1.0          # a degenerate face: zero normal, angle 0 at its edges
    return nrm / length[:, None]


def signed_dihedral_angles(vertices, faces, edges=None) -> np.ndarray:
    """Signed bending angle φ ∈ (−π, π] of every interior edge (order of
    :func:`interior_edges`): 0 = flat, positive = convex for outward-oriented faces."""
    v, f = np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64)
    e, f1, f2 = interior_edges(f) if edges is None else edges
    nrm = _unit_normals(v, f)
    n1, n2 = nrm[f1], nrm[f2]
    d = v[e[:, 1]] - v[e[:, 0]]
    dl = np.linalg.norm(d, axis=1)
    dl[dl == 0] = 1.0
    sin = np.sum(np.cross(n1, n2) * (d / dl[:, None]), axis=1)
    cos = np.sum(n1 * n2, axis=1)
    return np.arctan2(sin, cos)


def dihedral_error(test, reference) -> float:
    """Mean change of the signed dihedral angles over the interior edges, in radians.

    Unweighted: not DAME, whose masking and visibility weights are not implemented
    (docs/metrics.md, ``dihedral_error``). Each |Δφ| is taken the short way round the circle.

    Parameters
    ----------
    test, reference : trimesh.Trimesh or (vertices, faces)
        Two meshes with the same faces and the same number of vertices.

    Returns
    -------
    float
        In [0, π], radians; 0 = the same angles.

    Raises
    ------
    metrics.MetricNotApplicable
        The connectivity differs, or the mesh has no interior edge (the pipeline then reports
        n/a with the reason).

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> reference = trimesh.creation.icosphere(subdivisions=2)
    >>> noise = np.random.default_rng(0).normal(0, 0.01, reference.vertices.shape)
    >>> test = trimesh.Trimesh(reference.vertices + noise, reference.faces)
    >>> from metrics.dihedral import dihedral_error
    >>> round(dihedral_error(test, reference), 4)
    0.0649
    >>> dihedral_error(trimesh.creation.icosphere(subdivisions=1), reference)
    Traceback (most recent call last):
    ...
    metrics.errors.MetricNotApplicable: needs shared connectivity: the test mesh has 42 vertices, the reference 162
    """
    vt, vr, f = shared_connectivity(test, reference)
    edges = interior_edges(f)
    if len(edges[0]) == 0:
        raise MetricNotApplicable("needs at least one interior edge (an edge with two faces)")
    d = np.abs(signed_dihedral_angles(vt, f, edges) - signed_dihedral_angles(vr, f, edges))
    d = np.minimum(d, 2.0 * np.pi - d)
    return float(d.mean())
