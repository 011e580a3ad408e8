"""FMPD, the Fast Mesh Perceptual Distance of Wang, Torkhani & Montanvert (2012), "A fast
roughness-based approach to the assessment of 3D mesh visual quality", Computers & Graphics
36(6):808-818 (docs/metrics.md#fmpd).

Each mesh gets a per-vertex **local roughness**: the absolute value of the (normalized,
cotangent-weighted) Laplacian of the absolute discrete Gaussian curvature. The roughness is
clamped and modulated by a power law whose turn point is the smaller of the two meshes' mean
roughness, then averaged over the surface (lumped vertex areas) into a **global roughness**.
FMPD = min(1, 8 · |global roughness(test) − global roughness(reference)|), in [0, 1]; 0 = no
perceived difference. It needs no correspondence between the meshes (any connectivity).

Every step and constant follows the authors' MATLAB code (as kept in psapirstein/mesh-comparing,
``PScan3Dcompare/Wang_perceptual_distance.m``); this is an independent implementation, checked
against that code run in GNU Octave to 1e-6 (tests/test_fmpd.py, tests/fixtures/fmpd_octave.json).
Notably the curvature is the plain **angle defect** (not divided by an area), so FMPD is exactly
invariant to a uniform scaling of either mesh.

Pure library: numpy and scipy only.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .meshdata import mesh_arrays

__all__ = ["FMPD_SCALE", "POWER_A", "POWER_B", "ROUGHNESS_MIN", "ROUGHNESS_MAX_FLOOR",
           "MeshRoughness", "angle_defect", "cotan_laplacian", "fmpd", "global_roughness",
           "local_roughness", "modulate_roughness", "perception_quantities", "vertex_areas"]

# the constants of the paper / the authors' code
FMPD_SCALE = 8.0             # c: brings the distance into [0, 1] (then clamped to 1)
POWER_A = 0.15               # exponent a of the power model r^a
POWER_B = 0.5                # slope b above the turn point
ROUGHNESS_MIN = 0.0005       # epsilon: lower clamp of the local roughness (and turn-point floor)
ROUGHNESS_MAX_FLOOR = 0.20   # upper clamp = max(0.20, 5 · min mean roughness)
ROUGHNESS_MAX_FACTOR = 5.0
_COT_MIN, _COT_MAX = 0.001, 1000.0   # clamp of the half-cotangent weights
_LEN_EPS = 1e-10                     # a shorter edge counts as length 1 (its angle becomes 90°)


def _corner_angles(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """(M, 3) interior angle at each corner f[:, k]; a zero-length edge is treated as unit
    length (a zero vector), which gives that corner a 90° angle, as the authors' code does."""
    ang = np.empty(f.shape, dtype=np.float64)
    for k in range(3):
        a, b, c = f[:, k], f[:, (k + 1) % 3], f[:, (k + 2) % 3]
        p = v[b] - v[a]
        q = v[c] - v[a]
        lp = np.sqrt(np.sum(p * p, axis=1))
        lq = np.sqrt(np.sum(q * q, axis=1))
        lp[lp < _LEN_EPS] = 1.0
        lq[lq < _LEN_EPS] = 1.0
        cos = np.sum((p / lp[:, None]) * (q / lq[:, None]), axis=1)
        ang[:, k] = np.arccos(np.clip(cos, -1.0, 1.0))
    return ang


def _boundary_vertices(f: np.ndarray, n: int) -> np.ndarray:
    """Vertices on a directed edge whose opposite directed edge appears in no face."""
    i = np.concatenate([f[:, 0], f[:, 1], f[:, 2]])
    j = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
    directed = i * n + j
    reverse = j * n + i
    lonely = ~np.isin(reverse, directed)
    flag = np.zeros(n, dtype=bool)
    flag[i[lonely]] = True
    flag[j[lonely]] = True
    return flag


def angle_defect(vertices, faces) -> np.ndarray:
    """Discrete Gaussian curvature per vertex as FMPD uses it: 2π (π on a boundary vertex) minus
    the sum of the corner angles at the vertex. Not divided by an area (dimensionless)."""
    v, f = np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64)
    n = len(v)
    ang = _corner_angles(v, f)
    total = np.bincount(f.ravel(), weights=ang.ravel(), minlength=n)
    const = np.where(_boundary_vertices(f, n), np.pi, 2.0 * np.pi)
    return const - total


def cotan_laplacian(vertices, faces) -> sp.csr_matrix:
    """The stiffness matrix L = D − W, W_ij = Σ over the corners opposite edge ij of
    clamp(cot(angle)/2, 0.001, 1000) (so every weight is positive), D = diag(row sums of W)."""
    v, f = np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64)
    n = len(v)
    ang = _corner_angles(v, f)
    with np.errstate(divide="ignore"):
        w = np.clip(1.0 / np.tan(ang) / 2.0, _COT_MIN, _COT_MAX)
    rows, cols, data = [], [], []
    for k in range(3):
        b, c = f[:, (k + 1) % 3], f[:, (k + 2) % 3]
        rows += [b, c]
        cols += [c, b]
        data += [w[:, k], w[:, k]]
    W = sp.coo_matrix((np.concatenate(data), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(n, n)).tocsr()
    d = np.asarray(W.sum(axis=0)).ravel()
    return (sp.diags(d) - W).tocsr()


def vertex_areas(vertices, faces) -> np.ndarray:
    """Lumped mass: a third of the area of every face at the vertex."""
    v, f = np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64)
    cross = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    area = np.sqrt(np.sum(cross * cross, axis=1)) / 2.0
    return np.bincount(f.ravel(), weights=np.repeat(area / 3.0, 3), minlength=len(v))


@dataclass(frozen=True)
class MeshRoughness:
    """One mesh's FMPD quantities: per-vertex local roughness and lumped areas, total area and
    the area-weighted mean roughness."""
    roughness: np.ndarray
    areas: np.ndarray
    area: float
    mean: float


def local_roughness(vertices, faces) -> np.ndarray:
    """Per-vertex local roughness |(L |K|)_i / L_ii| (K = :func:`angle_defect`,
    L = :func:`cotan_laplacian`): how far |K| at a vertex is from the weighted mean of |K| at
    its neighbours. Zero on a mesh of constant |K| (a plane, a regular polyhedron)."""
    return perception_quantities(vertices, faces).roughness


def perception_quantities(vertices, faces) -> MeshRoughness:
    """One mesh's FMPD quantities (local roughness, lumped areas, total area, mean roughness)
    from its vertices and faces."""
    v, f = np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64)
    k = np.abs(angle_defect(v, f))
    lap = cotan_laplacian(v, f)
    with np.errstate(divide="ignore", invalid="ignore"):
        rough = np.abs((lap.T @ k) / lap.diagonal())
    areas = vertex_areas(v, f)
    area = float(areas.sum())
    return MeshRoughness(rough, areas, area, float(rough @ areas / area))


def modulate_roughness(roughness: np.ndarray, upper: float, threshold: float) -> np.ndarray:
    """The power model: r clamped to [ε, upper], mapped to r^a − ε^a, and above the turn point
    t = threshold^a − ε^a compressed to (x − t)·b + t (a = 0.15, b = 0.5, ε = 0.0005)."""
    eps = ROUGHNESS_MIN
    x = np.clip(roughness, eps, upper) ** POWER_A - eps ** POWER_A
    turn = threshold ** POWER_A - eps ** POWER_A
    return np.where(x > turn, (x - turn) * POWER_B + turn, x)


def global_roughness(test, reference) -> tuple[float, float]:
    """The two meshes' global (modulated, area-averaged) roughness; the modulation depends on
    both meshes (its turn point is the smaller mean roughness)."""
    a, b = (perception_quantities(*mesh_arrays(m)) for m in (test, reference))
    low = min(a.mean, b.mean)
    upper = max(ROUGHNESS_MAX_FLOOR, ROUGHNESS_MAX_FACTOR * low)
    threshold = max(low, ROUGHNESS_MIN)
    return tuple(float(modulate_roughness(q.roughness, upper, threshold) @ q.areas / q.area)
                 for q in (a, b))


def fmpd(test, reference) -> float:
    """FMPD (Wang, Torkhani & Montanvert 2012): the difference of two meshes' global roughness.

    ``min(1, 8 · |R(test) − R(reference)|)``, R the area-weighted power-modulated |Laplacian of
    the Gaussian curvature| (angle defect), as the authors' code computes it (docs/metrics.md,
    ``fmpd``). Symmetric; needs no shared connectivity; invariant to rigid motion and uniform
    scaling.

    Parameters
    ----------
    test, reference : trimesh.Trimesh or (vertices, faces)
        The two meshes.

    Returns
    -------
    float
        In [0, 1]; 0 = the same roughness.

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> reference = trimesh.creation.icosphere(subdivisions=2)
    >>> noise = np.random.default_rng(0).normal(0, 0.01, reference.vertices.shape)
    >>> test = trimesh.Trimesh(reference.vertices + noise, reference.faces)
    >>> from metrics.fmpd import fmpd
    >>> round(fmpd(test, reference), 4)
    0.7809
    >>> fmpd(reference, reference)
    0.0
    """
    g_test, g_ref = global_roughness(test, reference)
    return float(min(1.0, FMPD_SCALE * abs(g_test - g_ref)))
