"""Surface distance metrics (docs/metrics.md): chamfer, fscore, uhd, hausdorff, and the
reconstruction community's chamfer_l1, normal_consistency, F-scores at other thresholds and emd.

``uhd`` and ``hausdorff`` are point-to-surface, as MeshLab's Metro computes them: the largest
exact distance from one surface to the other's triangles (:mod:`metrics.surface`), not to its
samples. The others compare two sets of surface samples, by the convention of the
reconstruction papers; their conventions:

- Each mesh is sampled with ``samples`` area-weighted surface points (``trimesh.sample``).
- The random stream of a mesh's samples is derived from ``seed`` *and the mesh content* (a hash
  of its vertex and face arrays). Different meshes therefore get independent samples, while two
  meshes with identical arrays get identical samples, so ``chamfer(M, M) == 0`` exactly.
- Nearest-neighbour distances (``scipy.spatial.cKDTree``) are divided by ``D``, the diagonal of
  the *reference* bounding box (docs/compare.md (Mesh input)), so values do not depend on the mesh's units.
- ``test→ref`` means: for each test sample, the distance to the nearest reference sample.
- The normal of a sample is the unit normal of the face it was drawn from.

Computing several metrics for one pair reuses one :class:`PointComparison` (samples, trees and
nearest-neighbour distances are computed once); :func:`compare` keeps a few recent ones.
"""
from __future__ import annotations

from collections import OrderedDict
from functools import cached_property

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from .meshdata import mesh_digest
from .surface import Surface, directed_hausdorff

DEFAULT_SAMPLES = 30_000
DEFAULT_SEED = 0
DEFAULT_TAU = 0.01  # F-score threshold, as a fraction of D
DEFAULT_EMD_POINTS = 2048  # points per mesh of the exact optimal assignment (emd)


def bbox_diagonal(mesh: trimesh.Trimesh) -> float:
    """Length of the axis-aligned bounding-box diagonal (``D`` when ``mesh`` is the reference)."""
    v = np.asarray(mesh.vertices)
    return float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))


def sample_surface(mesh: trimesh.Trimesh, samples: int = DEFAULT_SAMPLES,
                   seed: int = DEFAULT_SEED, digest: bytes | None = None,
                   return_faces: bool = False):
    """``samples`` area-weighted points on the surface, seeded by ``seed`` and the mesh content.

    With ``return_faces``, ``(points, face_index)``: the face each point was drawn from (the
    points are the same either way).
    """
    digest = mesh_digest(mesh) if digest is None else digest
    words = np.frombuffer(digest, dtype="<u4").tolist()
    stream = np.random.SeedSequence([int(seed), *words])
    points, faces = trimesh.sample.sample_surface(mesh, int(samples),
                                                  seed=np.random.default_rng(stream))
    points = np.asarray(points, dtype=np.float64)
    return (points, np.asarray(faces, dtype=np.int64)) if return_faces else points


def face_normals(mesh: trimesh.Trimesh) -> np.ndarray:
    """Unit normal of every face (right-hand rule over its vertex order; zero for a zero-area
    face, which is never sampled)."""
    v = np.asarray(mesh.vertices, dtype=np.float64)
    tri = v[np.asarray(mesh.faces, dtype=np.int64)]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return np.divide(normals, length, out=np.zeros_like(normals), where=length > 0)


class _Samples:
    """The samples of one mesh, the unit normal of each sample's face, and their KD-tree."""

    def __init__(self, points: np.ndarray, normals: np.ndarray):
        self.points = points
        self.normals = normals
        self.tree = cKDTree(points)


_SAMPLE_CACHE: OrderedDict = OrderedDict()
_COMPARISON_CACHE: OrderedDict = OrderedDict()
_CACHE_SIZE = 4


def _cached(cache: OrderedDict, key, make):
    if key in cache:
        cache.move_to_end(key)
        return cache[key]
    value = make()
    cache[key] = value
    while len(cache) > _CACHE_SIZE:
        cache.popitem(last=False)
    return value


def _samples(mesh: trimesh.Trimesh, samples: int, seed: int, digest: bytes) -> _Samples:
    def make() -> _Samples:
        points, faces = sample_surface(mesh, samples, seed, digest, return_faces=True)
        return _Samples(points, face_normals(mesh)[faces])

    return _cached(_SAMPLE_CACHE, (digest, samples, seed), make)


class PointComparison:
    """Samples of a (test, reference) pair and the nearest-neighbour distances both ways, in D."""

    def __init__(self, test: _Samples, reference: _Samples, diagonal: float):
        if not diagonal > 0:
            raise ValueError("reference mesh has a zero-size bounding box (D = 0)")
        self.test = test
        self.reference = reference
        self.diagonal = diagonal

    @cached_property
    def _test_query(self) -> tuple[np.ndarray, np.ndarray]:
        return self.reference.tree.query(self.test.points, workers=1)

    @cached_property
    def _ref_query(self) -> tuple[np.ndarray, np.ndarray]:
        return self.test.tree.query(self.reference.points, workers=1)

    @cached_property
    def test_to_ref(self) -> np.ndarray:
        """For each test sample, the distance to the nearest reference sample, divided by D."""
        return self._test_query[0] / self.diagonal

    @cached_property
    def ref_to_test(self) -> np.ndarray:
        """For each reference sample, the distance to the nearest test sample, divided by D."""
        return self._ref_query[0] / self.diagonal

    def chamfer_l1(self) -> float:
        """(mean test→ref + mean ref→test distance) / 2, in units of D."""
        return float((np.mean(self.test_to_ref) + np.mean(self.ref_to_test)) / 2)

    def normal_consistency(self) -> float:
        """Mean |n · n_nearest| over each direction's samples, the two directions averaged."""
        t, r = self.test.normals, self.reference.normals
        t2r = np.abs(np.einsum("ij,ij->i", t, r[self._test_query[1]]))
        r2t = np.abs(np.einsum("ij,ij->i", r, t[self._ref_query[1]]))
        return float((np.mean(t2r) + np.mean(r2t)) / 2)

    def chamfer(self) -> float:
        """Mean squared test→ref distance plus mean squared ref→test distance, in units of D²."""
        return float(np.mean(self.test_to_ref**2) + np.mean(self.ref_to_test**2))

    def fscore(self, tau: float = DEFAULT_TAU) -> float:
        """Harmonic mean of precision and recall at ``tau`` (a fraction of D; strictly closer
        counts)."""
        precision = float(np.mean(self.test_to_ref < tau))
        recall = float(np.mean(self.ref_to_test < tau))
        if precision + recall == 0:
            return 0.0
        return 2 * precision * recall / (precision + recall)


def compare(test_mesh: trimesh.Trimesh, reference_mesh: trimesh.Trimesh,
            samples: int = DEFAULT_SAMPLES, seed: int = DEFAULT_SEED) -> PointComparison:
    """The :class:`PointComparison` of a pair (cached: a repeated call reuses samples and trees)."""
    t_digest, r_digest = mesh_digest(test_mesh), mesh_digest(reference_mesh)

    def make() -> PointComparison:
        return PointComparison(_samples(test_mesh, samples, seed, t_digest),
                               _samples(reference_mesh, samples, seed, r_digest),
                               bbox_diagonal(reference_mesh))

    return _cached(_COMPARISON_CACHE, (t_digest, r_digest, samples, seed), make)


def chamfer(test_mesh, reference_mesh, samples=DEFAULT_SAMPLES, seed=DEFAULT_SEED) -> float:
    """Chamfer distance: mean(d²) test→ref + mean(d²) ref→test, in units of D².

    ``d`` is the distance of a sample to the nearest sample of the other mesh divided by D, the
    reference's bounding-box diagonal: the **sum** of the two mean **squared** distances
    (docs/metrics.md, ``chamfer``).

    Parameters
    ----------
    test_mesh, reference_mesh : trimesh.Trimesh
        The mesh to score and its reference, validated (``metrics.get(name)`` also takes paths
        and ``(vertices, faces)`` pairs).
    samples : int
        Area-weighted surface samples per mesh (30,000 in the pipeline).
    seed : int
        Sampling seed; each mesh's stream is seeded by it and the mesh content.

    Returns
    -------
    float
        ≥ 0, and 0 for two meshes with the same arrays.

    Raises
    ------
    ValueError
        The reference's bounding box has zero size (D = 0).

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> reference = trimesh.creation.icosphere(subdivisions=2)
    >>> noise = np.random.default_rng(0).normal(0, 0.01, reference.vertices.shape)
    >>> test = trimesh.Trimesh(reference.vertices + noise, reference.faces)
    >>> from metrics.distance import chamfer
    >>> round(chamfer(test, reference, samples=2000), 6)
    0.00033
    >>> chamfer(reference, reference, samples=2000)
    0.0
    """
    return compare(test_mesh, reference_mesh, samples, seed).chamfer()


def fscore(test_mesh, reference_mesh, samples=DEFAULT_SAMPLES, seed=DEFAULT_SEED,
           tau=DEFAULT_TAU) -> float:
    """F-score: harmonic mean of precision (test→ref d < τ) and recall (ref→test d < τ).

    Parameters
    ----------
    test_mesh, reference_mesh : trimesh.Trimesh
        The mesh to score and its reference, validated (``metrics.get(name)`` also takes paths
        and ``(vertices, faces)`` pairs).
    samples : int
        Area-weighted surface samples per mesh (30,000 in the pipeline).
    seed : int
        Sampling seed; each mesh's stream is seeded by it and the mesh content.
    tau : float
        The threshold as a fraction of D (0.01: 1 % of the reference's diagonal); strictly
        closer counts.

    Returns
    -------
    float
        In [0, 1]; 0 when precision and recall are both 0.

    Raises
    ------
    ValueError
        The reference's bounding box has zero size (D = 0).

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> reference = trimesh.creation.icosphere(subdivisions=2)
    >>> noise = np.random.default_rng(0).normal(0, 0.01, reference.vertices.shape)
    >>> test = trimesh.Trimesh(reference.vertices + noise, reference.faces)
    >>> from metrics.distance import fscore
    >>> round(fscore(test, reference, samples=2000), 4)
    0.4515
    >>> round(fscore(test, reference, samples=2000, tau=0.02), 4)
    0.917
    """
    return compare(test_mesh, reference_mesh, samples, seed).fscore(tau)


_SURFACE_CACHE: OrderedDict = OrderedDict()
_DIRECTED_CACHE: OrderedDict = OrderedDict()


def _surface(mesh: trimesh.Trimesh, digest: bytes) -> Surface:
    return _cached(_SURFACE_CACHE, digest, lambda: Surface(mesh))


def directed(source: trimesh.Trimesh, target: trimesh.Trimesh, floor: float = 0.0) -> float:
    """``max(floor, sup over x on source of d(x, target's surface))`` (cached by pair and
    floor: hausdorff and uhd share the reference's direction)."""
    s_digest, t_digest = mesh_digest(source), mesh_digest(target)
    return _cached(_DIRECTED_CACHE, (s_digest, t_digest, floor),
                   lambda: directed_hausdorff(source, _surface(target, t_digest), floor=floor))


def uhd(test_mesh, reference_mesh) -> float:
    """Unidirectional Hausdorff distance: the farthest point of the reference surface from the
    test surface, in units of D.

    Point-to-surface, as MeshLab's Metro: the exact distance to the test mesh's triangles, the
    reference's triangles refined until the supremum is known to within 0.1 %
    (``metrics.surface``); no samples, no seed. Extra material in the test mesh (floating
    outliers) does not raise it.

    Parameters
    ----------
    test_mesh, reference_mesh : trimesh.Trimesh
        The mesh to score and its reference, validated (``metrics.get(name)`` also takes paths
        and ``(vertices, faces)`` pairs).

    Returns
    -------
    float
        ≥ 0.

    Raises
    ------
    ValueError
        The reference's bounding box has zero size (D = 0).

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> reference = trimesh.creation.icosphere(subdivisions=2)
    >>> noise = np.random.default_rng(0).normal(0, 0.01, reference.vertices.shape)
    >>> test = trimesh.Trimesh(reference.vertices + noise, reference.faces)
    >>> from metrics.distance import uhd
    >>> round(uhd(test, reference), 5)
    0.00805
    """
    return directed(reference_mesh, test_mesh) / _diagonal(reference_mesh)


def hausdorff(test_mesh, reference_mesh) -> float:
    """Symmetric Hausdorff distance: the larger of both directed point-to-surface distances, in
    units of D.

    Each direction as in ``uhd``; the test→reference direction is refined only where it
    could exceed the other.

    Parameters
    ----------
    test_mesh, reference_mesh : trimesh.Trimesh
        The mesh to score and its reference, validated (``metrics.get(name)`` also takes paths
        and ``(vertices, faces)`` pairs).

    Returns
    -------
    float
        ≥ ``uhd(test_mesh, reference_mesh)``.

    Raises
    ------
    ValueError
        The reference's bounding box has zero size (D = 0).

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> reference = trimesh.creation.icosphere(subdivisions=2)
    >>> noise = np.random.default_rng(0).normal(0, 0.01, reference.vertices.shape)
    >>> test = trimesh.Trimesh(reference.vertices + noise, reference.faces)
    >>> from metrics.distance import hausdorff
    >>> round(hausdorff(test, reference), 5)
    0.00824
    """
    ref_to_test = directed(reference_mesh, test_mesh)
    # the other direction only needs refining where it could exceed this one
    return directed(test_mesh, reference_mesh, floor=ref_to_test) / _diagonal(reference_mesh)


def _diagonal(reference_mesh) -> float:
    diagonal = bbox_diagonal(reference_mesh)
    if not diagonal > 0:
        raise ValueError("reference mesh has a zero-size bounding box (D = 0)")
    return diagonal


def chamfer_l1(test_mesh, reference_mesh, samples=DEFAULT_SAMPLES, seed=DEFAULT_SEED) -> float:
    """Chamfer-L1: (mean d test→ref + mean d ref→test) / 2, d unsquared, in units of D.

    Parameters
    ----------
    test_mesh, reference_mesh : trimesh.Trimesh
        The mesh to score and its reference, validated (``metrics.get(name)`` also takes paths
        and ``(vertices, faces)`` pairs).
    samples : int
        Area-weighted surface samples per mesh (30,000 in the pipeline).
    seed : int
        Sampling seed; each mesh's stream is seeded by it and the mesh content.

    Returns
    -------
    float
        ≥ 0.

    Raises
    ------
    ValueError
        The reference's bounding box has zero size (D = 0).

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> reference = trimesh.creation.icosphere(subdivisions=2)
    >>> noise = np.random.default_rng(0).normal(0, 0.01, reference.vertices.shape)
    >>> test = trimesh.Trimesh(reference.vertices + noise, reference.faces)
    >>> from metrics.distance import chamfer_l1
    >>> round(chamfer_l1(test, reference, samples=2000), 5)
    0.01152
    """
    return compare(test_mesh, reference_mesh, samples, seed).chamfer_l1()


def normal_consistency(test_mesh, reference_mesh, samples=DEFAULT_SAMPLES,
                       seed=DEFAULT_SEED) -> float:
    """Normal consistency: mean |n · n'| of each sample's face normal and its nearest neighbour's.

    A sample's normal is the unit normal of the face it was drawn from (right-hand rule over the
    face's vertex order); the two directions are averaged.

    Parameters
    ----------
    test_mesh, reference_mesh : trimesh.Trimesh
        The mesh to score and its reference, validated (``metrics.get(name)`` also takes paths
        and ``(vertices, faces)`` pairs).
    samples : int
        Area-weighted surface samples per mesh (30,000 in the pipeline).
    seed : int
        Sampling seed; each mesh's stream is seeded by it and the mesh content.

    Returns
    -------
    float
        In [0, 1]; 1 = the same orientation everywhere.

    Raises
    ------
    ValueError
        The reference's bounding box has zero size (D = 0).

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> reference = trimesh.creation.icosphere(subdivisions=2)
    >>> noise = np.random.default_rng(0).normal(0, 0.01, reference.vertices.shape)
    >>> test = trimesh.Trimesh(reference.vertices + noise, reference.faces)
    >>> from metrics.distance import normal_consistency
    >>> round(normal_consistency(test, reference, samples=2000), 4)
    0.9929
    """
    return compare(test_mesh, reference_mesh, samples, seed).normal_consistency()


def fscore_at(tau: float):
    """The F-score at a fixed threshold as a metric function (``fscore_05pct``, ``fscore_2pct``).

    Parameters
    ----------
    tau : float
        The threshold as a fraction of D.

    Returns
    -------
    callable
        ``metric(test_mesh, reference_mesh, samples=30000, seed=0) -> float``: ``fscore``
        at ``tau``.

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> reference = trimesh.creation.icosphere(subdivisions=2)
    >>> noise = np.random.default_rng(0).normal(0, 0.01, reference.vertices.shape)
    >>> test = trimesh.Trimesh(reference.vertices + noise, reference.faces)
    >>> from metrics.distance import fscore_at
    >>> fscore_2pct = fscore_at(0.02)
    >>> round(fscore_2pct(test, reference, samples=2000), 4)
    0.917
    """
    def metric(test_mesh, reference_mesh, samples=DEFAULT_SAMPLES, seed=DEFAULT_SEED) -> float:
        return fscore(test_mesh, reference_mesh, samples, seed, tau=tau)

    metric.__name__ = f"fscore_at_{tau:g}"
    metric.__doc__ = f"F-score at τ = {tau:g}·D (see :func:`fscore`)."
    return metric


def emd_points(a: np.ndarray, b: np.ndarray) -> float:
    """Earth mover's distance of two equal-size point sets: the mean distance of the exact
    optimal one-to-one assignment (minimum total Euclidean distance, Hungarian-type solver)."""
    from scipy.optimize import linear_sum_assignment
    from scipy.spatial.distance import cdist

    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.shape != b.shape:
        raise ValueError(f"emd needs two equal-size point sets, got {a.shape} and {b.shape}")
    cost = cdist(a, b)
    rows, cols = linear_sum_assignment(cost)
    return float(cost[rows, cols].mean())


def emd(test_mesh, reference_mesh, points=DEFAULT_EMD_POINTS, seed=DEFAULT_SEED) -> float:
    """Earth mover's distance: the mean distance of the exact optimal one-to-one matching of
    ``points`` seeded samples of each mesh, in units of D.

    The assignment is exact (``scipy.optimize.linear_sum_assignment``), O(points³): about 1 s a
    pair at 2,048 points, so the metric is opt-in.

    Parameters
    ----------
    test_mesh, reference_mesh : trimesh.Trimesh
        The mesh to score and its reference, validated (``metrics.get(name)`` also takes paths
        and ``(vertices, faces)`` pairs).
    points : int
        Area-weighted surface samples per mesh.
    seed : int
        Sampling seed; each mesh's stream is seeded by it and the mesh content.

    Returns
    -------
    float
        ≥ 0.

    Raises
    ------
    ValueError
        The reference's bounding box has zero size (D = 0).

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> reference = trimesh.creation.icosphere(subdivisions=2)
    >>> noise = np.random.default_rng(0).normal(0, 0.01, reference.vertices.shape)
    >>> test = trimesh.Trimesh(reference.vertices + noise, reference.faces)
    >>> from metrics.distance import emd
    >>> round(emd(test, reference, points=256), 4)
    0.0566
    """
    diagonal = bbox_diagonal(reference_mesh)
    if not diagonal > 0:
        raise ValueError("reference mesh has a zero-size bounding box (D = 0)")
    return emd_points(sample_surface(test_mesh, points, seed),
                      sample_surface(reference_mesh, points, seed)) / diagonal
