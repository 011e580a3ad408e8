"""Exact mesh spectrum for SAUCD (docs/saucd.md §4): all eigenvalues and the amplitudes F_k = ‖u_kᵀX‖₂.

Only the projections u_kᵀX per eigenvector are needed, never the N×N eigenvectors U, so the
engine avoids forming them (LAPACK and one compiled QL loop; every eigenpair is exact to
round-off). Each connected block of the matrix (a mesh component) is solved on its own:

1. ``dsytrd``: Householder reduction L = Q T Qᵀ in place in one dense N×N array (O(N³), the
   step ``scipy.linalg.eigh(..., eigvals_only=True)`` spends most of its time in).
2. ``dormtr``: Y = QᵀS for the signal S (the coordinates, plus a column of ones in the paper's
   convention so that centring can follow the projection), O(N²·k).
3. T = Z Λ Zᵀ by implicit QL (metrics.tridiagonal), which turns Y into ZᵀY by carrying only
   those k columns through its rotations: O(N²) time, O(N·k) memory; u_kᵀS = (ZᵀY)_k. Should it
   not converge, Z comes from ``dstemr`` instead.
   Topology operators (they depend on the faces only, and 16 of an object's 28 meshes share
   its reference's): the reflectors and T are kept in memory (metrics.kept_reductions), so a
   later mesh with the same connectivity skips step 1. Kept or fresh, the numbers are the same
   to the bit (the same steps 2 and 3 run on the same arrays).

A store of solved blocks (``blocks``, kept on disk by metrics.spectrum_cache) returns a block
seen before with the same matrix and signal — the reference inside a mesh that adds floating
spheres to it — without solving it again (blocks of STORED_BLOCK_VERTICES or more).

``dormtr`` is not wrapped by ``scipy.linalg.lapack``; metrics.lapack_binding calls it through
``scipy.linalg.cython_lapack``.
Peak memory: one dense N×N float64 array plus O(N) per spectrum (the dstemr fallback forms an
N×N matrix of tridiagonal eigenvectors besides), and one N×N array per kept topology solution.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph
from scipy.linalg import lapack

from . import authors, kept_reductions
from .lapack_binding import check_info, ormtr_transpose
from .laplacian import OPERATORS, clean_faces, face_areas, laplacian
from .meshdata import mesh_arrays

CONVENTIONS = ("saucd", "authors")   # docs/saucd.md, and the authors' published code (metrics.authors)
DEFAULT_MAX_VERTICES = 20_000
MAX_VERTICES_ENV = "SHAPE_GRADING_MAX_VERTICES"
# Measured wall time of spectrum() divided by N³ (N = 4000 bunny, one busy core): see
# benchmarks/bench_spectrum.py. Used only for the estimate in the MeshTooLarge message.
SECONDS_PER_CUBED_VERTEX = 1.3e-10
# Neighbouring eigenvalues count as one degenerate eigenspace when their gap is at most
# max(DEGENERATE_ABSOLUTE·max λ, DEGENERATE_RELATIVE·λ) (eigenspace_clusters). Measured with this
# engine (docs/saucd-conventions.md): exact multiplicities of symmetric meshes (icospheres of 642
# and 2562 vertices, a subdivided cube, congruent floating spheres; both operators, both
# conventions, three vertex orders) split by at most 3876·ε·λ relative to their own size, and by
# at most 0.97·ε·max λ in the null space; distinct eigenvalues of the default dataset's 116
# meshes are at least 2.3e7·ε·λ and 1.5e3·ε·max λ apart.
_EPS = float(np.finfo(np.float64).eps)
DEGENERATE_RELATIVE = 65536 * _EPS     # ≈ 1.5e-11, 17× the largest relative split measured
DEGENERATE_ABSOLUTE = 8 * _EPS         # ≈ 1.8e-15, 8× the largest null-space split measured


# Conditioning warnings (docs/saucd-conventions.md): a face this much smaller than the mean face, or a largest
# eigenvalue this many times the median one, marks a spectrum driven by a few bad triangles.
WARN_MIN_FACE_AREA_RATIO = 1e-8
WARN_EIGENVALUE_RATIO = 1e4


@dataclass(frozen=True)
class Conditioning:
    """How well posed a spectrum is. ``faces_dropped``: faces removed by ``clean_faces``;
    ``min_face_area_ratio``: smallest face area over the mean face area (after clean-up);
    ``eigenvalue_ratio``: largest |eigenvalue| over the median |eigenvalue| (inf if that is 0).
    """

    faces_dropped: int
    min_face_area_ratio: float
    eigenvalue_ratio: float

    @classmethod
    def of(cls, faces_dropped: int, min_face_area_ratio: float, eigenvalues: np.ndarray):
        """The conditioning record of a spectrum: faces dropped, smallest face-area ratio, and the
        largest |eigenvalue| over the median one."""
        magnitudes = np.abs(eigenvalues)
        median = float(np.median(magnitudes)) if len(magnitudes) else 0.0
        ratio = float(magnitudes.max()) / median if median > 0 else float("inf")
        return cls(int(faces_dropped), float(min_face_area_ratio), ratio)

    @property
    def warning(self) -> str:
        """Empty when fine, else the reasons the spectrum looks ill-conditioned, '; '-joined."""
        reasons = []
        if self.faces_dropped:
            plural = "s" if self.faces_dropped > 1 else ""
            reasons.append(f"{self.faces_dropped} face{plural} dropped by the clean-up")
        if self.min_face_area_ratio < WARN_MIN_FACE_AREA_RATIO:
            reasons.append(f"smallest face {self.min_face_area_ratio:.1e} x mean face area")
        if self.eigenvalue_ratio > WARN_EIGENVALUE_RATIO:
            reasons.append(f"max eigenvalue {self.eigenvalue_ratio:.1e} x median")
        return "; ".join(reasons)


@dataclass(frozen=True)
class Spectrum:
    """Spectrum of a mesh before pruning and normalization.

    ``eigenvalues``: all N eigenvalues of the Laplacian, ascending (1/units² for the cotan
    operator, dimensionless for the topology operator). ``amplitudes``: F_k = ‖u_kᵀ X‖₂ ≥ 0, one
    per eigenvalue. ``conditioning``: diagnostics of the mesh and spectrum (None for a spectrum
    given by hand). ``convention``: ``"saucd"`` (docs/saucd.md: λ ≥ 0, X the centred coordinates, high
    frequencies last) or ``"authors"`` (their operators, λ ≤ 0 for cotan and indefinite for
    topology, X the raw coordinates, high frequencies first).
    """

    eigenvalues: np.ndarray
    amplitudes: np.ndarray
    conditioning: Conditioning | None = None
    convention: str = "saucd"

    def __post_init__(self):
        for name in ("eigenvalues", "amplitudes"):      # private read-only copies: safe to cache
            values = np.array(getattr(self, name), dtype=np.float64)
            values.setflags(write=False)
            object.__setattr__(self, name, values)
        if self.eigenvalues.shape != self.amplitudes.shape or self.eigenvalues.ndim != 1:
            raise ValueError("eigenvalues and amplitudes must be 1-D arrays of the same length")
        if self.convention not in CONVENTIONS:
            raise ValueError(f"unknown SAUCD convention {self.convention!r}; expected one of {CONVENTIONS}")


class MeshTooLarge(ValueError):
    """The mesh has more vertices than the exact dense eigensolver is allowed to handle."""


def max_vertices_limit(max_vertices: int | None = None) -> int:
    """The vertex limit: the argument, else env SHAPE_GRADING_MAX_VERTICES, else 20,000."""
    if max_vertices is not None:
        return int(max_vertices)
    raw = os.environ.get(MAX_VERTICES_ENV)
    if raw is None or raw.strip() == "":
        return DEFAULT_MAX_VERTICES
    try:
        return int(raw)
    except ValueError:
        raise ValueError(f"environment variable {MAX_VERTICES_ENV}={raw!r} is not an integer") from None


def check_size(n_vertices: int, max_vertices: int | None = None) -> None:
    """Raise MeshTooLarge (before any allocation) if n_vertices exceeds the limit."""
    limit = max_vertices_limit(max_vertices)
    if n_vertices <= limit:
        return
    memory_gb = 2 * n_vertices**2 * 8 / 1e9
    minutes = SECONDS_PER_CUBED_VERTEX * n_vertices**3 / 60
    raise MeshTooLarge(
        f"mesh has {n_vertices} vertices, more than the limit of {limit} for the exact SAUCD "
        f"spectrum (estimated {memory_gb:.1f} GB of memory and {minutes:.0f} min on a laptop); "
        f"simplify the mesh or raise the limit with max_vertices=... or the environment "
        f"variable {MAX_VERTICES_ENV}")


def check_kind(operator: str, convention: str) -> None:
    """ValueError unless ``operator`` and ``convention`` name a known spectrum."""
    if operator not in OPERATORS:
        raise ValueError(f"unknown Laplacian operator {operator!r}; expected one of {OPERATORS}")
    if convention not in CONVENTIONS:
        raise ValueError(f"unknown SAUCD convention {convention!r}; expected one of {CONVENTIONS}")


def compute_spectrum(mesh, operator: str = "cotan", max_vertices: int | None = None,
                     convention: str = "saucd", blocks=None) -> Spectrum:
    """Spectrum of a mesh: docs/saucd.md §4 (``convention="saucd"``) or the authors' steps 1–6
    in float64 (``"authors"``, see metrics.authors; their trimesh loading merges duplicate
    vertices and drops unreferenced ones, so N may shrink).

    ``blocks``: an optional store of solved connected blocks (``get(key)`` → (eigenvalues,
    projections) or None, ``put(key, eigenvalues, projections)``; metrics.spectrum_cache keeps
    one on disk) — a block seen before with the same matrix and coordinates is not solved again.
    The result is bitwise the same with or without it."""
    check_kind(operator, convention)
    vertices, faces = mesh_arrays(mesh)
    check_size(len(vertices), max_vertices)
    mesh_faces = faces
    reuse = operator == "topology"
    if convention == "saucd":
        faces, dropped = clean_faces(faces)
        # u_kᵀ(X − x̄) = u_kᵀX − (u_kᵀ1)x̄ᵀ: the blocks see the raw coordinates, so a block keeps
        # its solution when other components move the mean (a surface with floating spheres)
        signal = np.column_stack([vertices, np.ones(len(vertices))])
        eigenvalues, projections = eigen_projections(laplacian((vertices, faces), operator),
                                                     signal, reuse, blocks)
        projections = projections[:, :3] - projections[:, 3:] * vertices.mean(axis=0)
        amplitudes = eigenspace_amplitudes(eigenvalues, projections)
    else:
        vertices, loaded = authors.processed(vertices, faces)
        faces, dropped = authors.clean_faces(vertices, loaded)
        dropped += len(mesh_faces) - len(loaded)
        eigenvalues, amplitudes = _indefinite_spectrum(authors.laplacian(vertices, faces, operator),
                                                       vertices, reuse, blocks)
    areas = face_areas(vertices, faces)
    area_ratio = float(areas.min() / areas.mean()) if len(areas) and areas.mean() > 0 else 0.0
    return Spectrum(eigenvalues, amplitudes, Conditioning.of(dropped, area_ratio, eigenvalues),
                    convention)


def _indefinite_spectrum(matrix: sp.spmatrix, signal: np.ndarray, reuse: bool = False,
                         blocks=None) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (ascending) and eigenspace amplitudes of any symmetric sparse matrix with the
    exact PSD engine: each connected block b is solved as M_b = s_b·I − block, s_b ≥ its λ_max
    by Gershgorin (s_b = 0 for a negative semidefinite Laplacian), so λ = s_b − μ. Degenerate
    eigenspaces are grouped on μ + s − s_b (s the largest s_b), the spectrum a solver of the
    whole matrix shifted by s would see; for one block that is μ itself."""
    matrix = sp.csr_matrix(matrix)
    parts = []
    for idx in _components(matrix):
        block = matrix[idx][:, idx] if idx is not None else matrix
        diagonal = block.diagonal()
        rows = np.asarray(abs(block).sum(axis=1)).ravel() - np.abs(diagonal) + diagonal
        shift = max(float(rows.max()) if len(rows) else 0.0, 0.0)
        shifted = (sp.identity(block.shape[0], format="csr") * shift - block).tocsr()
        values, projections = _block_eigen_projections(
            shifted, signal if idx is None else signal[idx], reuse, blocks)
        parts.append((shift, values, projections))
    top = max(shift for shift, _, _ in parts)
    eigenvalues = np.concatenate([shift - values for shift, values, _ in parts])
    seen = np.concatenate([values + (top - shift) for shift, values, _ in parts])
    projections = np.concatenate([proj for _, _, proj in parts])
    descending = np.argsort(-eigenvalues, kind="stable")     # ascending in what the solver saw
    amplitudes = eigenspace_amplitudes(seen[descending], projections[descending])
    return eigenvalues[descending][::-1].copy(), amplitudes[::-1].copy()


def eigenspace_clusters(eigenvalues: np.ndarray) -> np.ndarray:
    """Cluster label (0, 1, ...) per eigenvalue (ascending, ≥ 0, of the matrix the solver saw):
    equal labels mark eigenvalues that count as one degenerate eigenspace, i.e. neighbours whose
    gap is at most max(DEGENERATE_ABSOLUTE·max λ, DEGENERATE_RELATIVE·λ): equal to within the
    dense solver's round-off relative to their own size, plus an absolute floor of a few ε·‖L‖
    for eigenvalues at zero. One huge eigenvalue (a sliver face) no longer merges the spectrum."""
    values = np.asarray(eigenvalues, dtype=np.float64)
    if len(values) < 2:
        return np.zeros(len(values), dtype=np.int64)
    floor = DEGENERATE_ABSOLUTE * max(float(np.abs(values).max()), np.finfo(float).tiny)
    tolerance = np.maximum(floor, DEGENERATE_RELATIVE * np.abs(values[1:]))
    return np.concatenate([[0], np.cumsum(np.diff(values) > tolerance)])


def eigenspace_amplitudes(eigenvalues: np.ndarray, projections: np.ndarray) -> np.ndarray:
    """F_k = ‖u_kᵀX‖₂, made independent of the basis chosen inside degenerate eigenspaces.

    Eigenvectors of a repeated eigenvalue (a symmetric mesh, identical floating spheres) are any
    orthonormal basis of the eigenspace, so single F_k there depend on the solver, the thread
    count and the vertex order; only the energy of the eigenspace, Σ F_k², is defined. Each member
    of a cluster (eigenspace_clusters) gets the cluster's root mean square amplitude
    sqrt(Σ F_k² / m). Elsewhere F_k is unchanged.
    """
    amplitudes = np.linalg.norm(projections, axis=1)
    cluster = eigenspace_clusters(eigenvalues)
    energy = np.bincount(cluster, weights=amplitudes**2)
    size = np.bincount(cluster)
    return np.sqrt(energy / size)[cluster]


def eigen_projections(matrix: sp.spmatrix, signal: np.ndarray, reuse: bool = False, blocks=None
                      ) -> tuple[np.ndarray, np.ndarray]:
    """All eigenvalues (ascending, negatives clipped to 0) of a symmetric sparse matrix and the
    projections UᵀS of the signal S (N, k) on its orthonormal eigenvectors U, shape (N, k).

    A matrix that is block diagonal (a mesh of several connected components, such as a surface
    with floating outlier spheres) is solved block by block: the eigenpairs of a block diagonal
    matrix are exactly those of its blocks, and the cost drops from N³ to Σ Nᵢ³.

    ``reuse=True`` (topology operators, which depend on the faces only) keeps the solution of
    each block in memory (its reduction, in metrics.kept_reductions, keyed by the matrix
    content): a later mesh with the same connectivity but other coordinates skips the O(N³)
    step, with results bitwise equal to a fresh solve.
    ``blocks``: a store of solved blocks (see compute_spectrum).
    """
    components = _components(matrix)
    if components == [None]:
        return _block_eigen_projections(matrix, signal, reuse, blocks)
    matrix = sp.csr_matrix(matrix)
    parts = [_block_eigen_projections(matrix[idx][:, idx], signal[idx], reuse, blocks)
             for idx in components]
    eigenvalues = np.concatenate([values for values, _ in parts])
    projections = np.concatenate([proj for _, proj in parts])
    ascending = np.argsort(eigenvalues, kind="stable")
    return eigenvalues[ascending], projections[ascending]


def _components(matrix: sp.spmatrix) -> list:
    """Vertex indices of each connected block of a symmetric matrix, or [None] if it has one."""
    n_blocks, labels = csgraph.connected_components(matrix, directed=False)
    if n_blocks == 1:
        return [None]
    order = np.argsort(labels, kind="stable")
    starts = np.searchsorted(labels[order], np.arange(n_blocks + 1))
    return [order[a:b] for a, b in zip(starts[:-1], starts[1:])]


def _block_eigen_projections(matrix: sp.spmatrix, signal: np.ndarray, reuse: bool = False,
                             blocks=None) -> tuple[np.ndarray, np.ndarray]:
    """eigen_projections of one connected block (dense LAPACK path), through ``blocks``."""
    signal = np.asfortranarray(signal, dtype=np.float64)
    stored = blocks is not None and matrix.shape[0] >= STORED_BLOCK_VERTICES
    matrix_key = _matrix_key(matrix) if stored or reuse else None
    key = _block_key(matrix_key, signal) if stored else None
    found = blocks.get(key) if key is not None else None
    if found is not None:
        return found
    if matrix.shape[0] == 1:
        eigenvalues, projections = np.maximum(matrix.toarray()[0], 0.0), signal.copy()
    elif reuse:
        eigenvalues, projections = _reused_projections(matrix, matrix_key, signal)
    else:
        eigenvalues, projections = _solve(matrix, signal)
    if key is not None:
        blocks.put(key, eigenvalues, projections)
    return eigenvalues, projections


# Blocks smaller than this are not put in (or looked up in) a block store: they solve in well
# under a millisecond, faster than a file is read (an outlier sphere has 42 vertices).
STORED_BLOCK_VERTICES = 100


def _solve(matrix: sp.spmatrix, signal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues and UᵀS of one block without forming any N×N matrix besides the reduction."""
    return _Solution(*_tridiagonalize(matrix)).project(signal)


def _block_key(matrix_key: bytes, signal: np.ndarray) -> str:
    """Hex SHA-256 of a block's matrix (its _matrix_key) and signal."""
    digest = hashlib.sha256(b"projections\0")
    digest.update(matrix_key)
    digest.update(np.array(signal.shape, dtype="<i8").tobytes())
    digest.update(np.ascontiguousarray(signal, dtype="<f8").tobytes())
    return digest.hexdigest()


def _tridiagonalize(matrix: sp.spmatrix):
    """Reduce the symmetric sparse ``matrix``, made one dense array, to tridiagonal T = QᵀAQ.

    Returns (Householder reflectors of Q, their tau, diagonal of T, off-diagonal of T).
    """
    dense = matrix.toarray().T   # symmetric: the transposed view is Fortran-ordered, overwritten
    n = dense.shape[0]
    lwork, info = lapack.dsytrd_lwork(n, lower=1)
    check_info(info, "dsytrd_lwork")
    reflectors, diagonal, offdiagonal, tau, info = lapack.dsytrd(
        dense, lower=1, lwork=int(lwork), overwrite_a=1)
    check_info(info, "dsytrd")
    return reflectors, tau, diagonal, offdiagonal


@dataclass
class _Solution:
    """A block's reduction A = Q T Qᵀ: Householder ``reflectors`` and ``tau`` of Q, ``diagonal``
    and ``offdiagonal`` of T; U = QZ with T = Z Λ Zᵀ."""

    reflectors: np.ndarray
    tau: np.ndarray
    diagonal: np.ndarray
    offdiagonal: np.ndarray

    def project(self, signal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(eigenvalues ascending and clipped at 0, UᵀS) for a Fortran (N, k) signal S."""
        rotated = signal.copy(order="F")
        ormtr_transpose(self.reflectors, self.tau, rotated)
        try:
            eigenvalues, projections = _tridiagonal_projections(self.diagonal, self.offdiagonal,
                                                                rotated)
        except np.linalg.LinAlgError:
            eigenvalues, projections = _tridiagonal_projections_mrrr(
                self.diagonal, self.offdiagonal, rotated)
        return np.maximum(eigenvalues, 0.0), projections

    @property
    def nbytes(self) -> int:
        return sum(array.nbytes for array in (self.reflectors, self.tau, self.diagonal,
                                              self.offdiagonal))


def _reused_projections(matrix: sp.spmatrix, key: bytes, signal: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues and UᵀS from the kept solution of ``matrix`` (``key``: its _matrix_key),
    solved and kept if absent."""
    solution = kept_reductions.get(key)
    if solution is None:
        solution = _Solution(*_tridiagonalize(matrix))
    result = solution.project(signal)
    kept_reductions.keep(key, solution)   # most recently used, within the budget again
    return result


def _matrix_key(matrix: sp.spmatrix) -> bytes:
    """SHA-256 of a sparse matrix's content (canonical CSR: shape, indptr, indices, data)."""
    csr = sp.csr_matrix(matrix, dtype=np.float64, copy=True)
    csr.sum_duplicates()
    csr.sort_indices()
    digest = hashlib.sha256(np.array(csr.shape, dtype="<i8").tobytes())
    for part in (csr.indptr.astype("<i8"), csr.indices.astype("<i8"), csr.data):
        digest.update(np.ascontiguousarray(part).tobytes())
    return digest.digest()


def _tridiagonal_projections(diagonal, offdiagonal, rotated):
    """Eigenvalues (ascending) of the tridiagonal T and ZᵀY (Z its eigenvectors) by implicit QL."""
    # Imported here: numba costs 0.65 s per process (import, cached code), which commands that
    # compute no spectrum skip.
    from .tridiagonal import ql_projections

    return ql_projections(diagonal, offdiagonal, rotated)


def _tridiagonal_projections_mrrr(diagonal, offdiagonal, rotated):
    """Same as _tridiagonal_projections with the eigenvectors formed by ``dstemr`` (N×N)."""
    offdiagonal = np.append(offdiagonal, 0.0)     # dstemr wants length N
    lwork, liwork, info = lapack.dstemr_lwork(diagonal, offdiagonal, 0, 0.0, 0.0, 0, 0)
    check_info(info, "dstemr_lwork")
    m, eigenvalues, vectors, info = lapack.dstemr(
        diagonal, offdiagonal, 0, 0.0, 0.0, 0, 0, lwork=int(lwork), liwork=int(liwork))
    check_info(info, "dstemr")
    return eigenvalues[:m], vectors[:, :m].T @ rotated
