"""Spectrum AUC Difference (docs/saucd.md §5–4.8): pruning, normalization, area difference, weights.

All steps act on ``Spectrum`` objects (metrics.spectrum) and are vectorized over eigenvalues and
grid segments. Frequencies after normalization (λ') are dimensionless. SAUCD ∈ [0, 2] (both
curves have unit area), except for the sliver the discretization adds where a curve drops
linearly from its last amplitude to 0 at the next grid point beyond its range.

Spectra of the authors' convention (``Spectrum.convention == "authors"``) go through the same
steps with their differences: their cut is at the start of their ordering (the highest
frequencies), their weights are piecewise-constant bins (metrics.authors.bin_masses) and the
result is clamped to [0, 2]. ``prune`` and ``lowest`` are this project's robust variants, not the
paper's: the paper prunes ``prune=0.001``.
"""

from __future__ import annotations

import numpy as np

from . import authors
from .spectrum import Spectrum
from .spectrum_cache import spectrum
from .weights import KNOTS, N_KNOTS, validate_weights

PAPER_PRUNE = 0.001      # drop int(0.001·N) highest-frequency eigenpairs (docs/saucd.md §5, their cut)


def kept_count(n: int, prune: float = PAPER_PRUNE, lowest: int | None = None) -> int:
    """How many of n eigenpairs survive pruning: n − int(prune·n), at most ``lowest``."""
    if not 0 <= prune < 1:
        raise ValueError(f"prune must be a fraction in [0, 1), got {prune}")
    if lowest is not None and (isinstance(lowest, bool) or int(lowest) != lowest or lowest < 2):
        raise ValueError(f"lowest must be an integer ≥ 2, got {lowest!r}")
    keep = n - int(prune * n)
    return keep if lowest is None else min(keep, int(lowest))


def pruned(spec: Spectrum, prune: float = PAPER_PRUNE, lowest: int | None = None
           ) -> tuple[np.ndarray, np.ndarray]:
    """(λ, F) without the int(prune·N) highest-frequency eigenpairs (the largest λ; for the
    authors' convention the first of their ordering); with ``lowest=K``, at most the K
    lowest-frequency eigenpairs that remain."""
    n = len(spec.eigenvalues)
    keep = kept_count(n, prune, lowest)
    kept = slice(n - keep, n) if spec.convention == "authors" else slice(0, keep)
    return spec.eigenvalues[kept], spec.amplitudes[kept]


def normalized(eigenvalues: np.ndarray, amplitudes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(λ/a², a·F) with a = ∫F dλ (trapezoid): a spectrum of unit area."""
    area = float(np.trapezoid(amplitudes, eigenvalues))
    if not np.isfinite(area) or area <= 0:
        raise ValueError(f"spectrum has no area (a = {area}); is the mesh degenerate?")
    return eigenvalues / area**2, amplitudes * area


def normalized_spectrum(spec: Spectrum, prune: float = PAPER_PRUNE, lowest: int | None = None
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Pruned, then normalized (λ', F') of a spectrum (docs/saucd.md §5–4.6)."""
    return normalized(*pruned(spec, prune, lowest))


def difference_on_grid(test: Spectrum, reference: Spectrum, prune: float = PAPER_PRUNE,
                       lowest: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Merged sorted grid of both λ' sets and H = F̂' − F'_gt on it (docs/saucd.md §7).

    Each spectrum is linearly interpolated inside its own range and 0 outside; at its own grid
    points it takes its own values (seed Eqs. 5, 7). Equal λ' values (a vertical stretch of a
    curve, e.g. several exact zeros) are matched by their order of occurrence, so identical
    spectra give H = 0 everywhere and swapping the spectra only flips the sign of H.
    """
    if test.convention != reference.convention:
        raise ValueError(f"cannot compare a {test.convention!r} spectrum with a "
                         f"{reference.convention!r} one")
    lam_t, amp_t = normalized_spectrum(test, prune, lowest)
    lam_r, amp_r = normalized_spectrum(reference, prune, lowest)
    order, occurrence = merged_order(lam_t, lam_r)
    grid = np.concatenate([lam_t, lam_r])[order]
    return grid, _values_at(grid, occurrence, lam_t, amp_t) - _values_at(grid, occurrence, lam_r, amp_r)


def merged_order(lam_test: np.ndarray, lam_reference: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sorting permutation of concatenate([λ'_test, λ'_ref]) into the merged grid, and each grid
    point's occurrence among equal λ' of its own spectrum. Equal values sort by occurrence, then
    test before reference."""
    merged = np.concatenate([lam_test, lam_reference])
    occurrence = np.concatenate([_occurrence(lam_test), _occurrence(lam_reference)])
    source = np.repeat([0, 1], [len(lam_test), len(lam_reference)])
    order = np.lexsort((source, occurrence, merged))
    return order, occurrence[order]


def _occurrence(eigenvalues: np.ndarray) -> np.ndarray:
    """0 for the first of equal eigenvalues, 1 for the second, ... (eigenvalues ascending)."""
    return np.arange(len(eigenvalues)) - np.searchsorted(eigenvalues, eigenvalues, side="left")


def _values_at(grid: np.ndarray, occurrence: np.ndarray, eigenvalues: np.ndarray,
               amplitudes: np.ndarray) -> np.ndarray:
    """The spectrum's polyline at the grid points: linear interpolation, 0 outside its range;
    where a grid point equals some of its λ', the equal point of the same occurrence (clipped)."""
    values = np.interp(grid, eigenvalues, amplitudes, left=0.0, right=0.0)
    index, tied = grid_brackets(grid, occurrence, eigenvalues)
    values[tied] = amplitudes[index[tied]]
    return values


def grid_brackets(grid: np.ndarray, occurrence: np.ndarray,
                  eigenvalues: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where a spectrum's polyline is read at each grid point: (index, tied).

    ``tied``: the grid point equals some of its λ'; ``index`` is the equal point of the same
    occurrence (clipped to the last equal one). Otherwise the grid point lies strictly between
    points ``index`` and ``index + 1`` (index −1: before the first point, len − 1: after the last;
    the value is 0 there)."""
    first = np.searchsorted(eigenvalues, grid, side="left")
    count = np.searchsorted(eigenvalues, grid, side="right") - first
    tied = count > 0
    return np.where(tied, first + np.minimum(occurrence, count - 1), first - 1), tied


def segment_areas(grid: np.ndarray, difference: np.ndarray) -> np.ndarray:
    """Exact area of |H| over each grid segment, H linear between grid points (docs/saucd.md §7).

    Same sign: ½|H_i + H_{i−1}|·Δλ; opposite signs (two triangles):
    (H_i² + H_{i−1}²)/(2|H_i − H_{i−1}|)·Δλ. Returns len(grid) − 1 areas.
    """
    width = np.diff(grid)
    left, right = difference[:-1], difference[1:]
    same_sign = left * right >= 0
    trapezoid = 0.5 * np.abs(left + right) * width
    jump = np.abs(right - left)                        # > 0 wherever the signs differ
    triangles = np.divide(left**2 + right**2, 2 * jump, out=np.zeros_like(width),
                          where=~same_sign) * width
    return np.where(same_sign, trapezoid, triangles)


def knot_masses(test: Spectrum, reference: Spectrum, prune: float = PAPER_PRUNE,
                lowest: int | None = None) -> np.ndarray:
    """B_k (k = 0..19): segment areas shared among knots by the hat function of each knot at the
    segment's right end (w(λ) linear between knots, constant beyond), so that the weighted SAUCD
    is ``knot_masses(test, reference) @ weights``. For the authors' convention, the areas of their
    20 bins (metrics.authors.bin_masses; their score is these @ |w|, clamped to [0, 2])."""
    grid, difference = difference_on_grid(test, reference, prune, lowest)
    areas = segment_areas(grid, difference)
    if test.convention == "authors":
        return authors.bin_masses(grid, areas)
    step = KNOTS[1] - KNOTS[0]
    position = np.clip(grid[1:], KNOTS[0], KNOTS[-1]) / step     # in knot units, 0..19
    lower = np.minimum(np.floor(position).astype(np.int64), N_KNOTS - 2)
    upper_share = position - lower                               # ∈ [0, 1]
    return (np.bincount(lower, weights=areas * (1 - upper_share), minlength=N_KNOTS)
            + np.bincount(lower + 1, weights=areas * upper_share, minlength=N_KNOTS))


def saucd_from_spectra(test: Spectrum, reference: Spectrum, weights=None,
                       prune: float = PAPER_PRUNE, lowest: int | None = None) -> float:
    """SAUCD between two spectra already computed (``metrics.spectrum``).

    The area between the two pruned, normalized spectrum curves (docs/saucd.md §5–7); with
    ``weights``, the human-adjusted SAUCD Σ_k w_k·B_k (knots of docs/saucd.md §8, or the
    authors' bins). The authors' convention clamps the result to [0, 2] (their step 11).

    Parameters
    ----------
    test, reference : metrics.Spectrum
        The spectra of the two meshes, of one convention (and in practice one operator).
    weights : array_like, optional
        20 non-negative frequency weights (``metrics.load_weights`` reads a weights file); None
        or all ones: plain SAUCD.
    prune : float
        Fraction of the highest-frequency eigenpairs dropped, int(prune·N); 0.001 is the
        paper's, larger values are this project's robust variants (``saucd_lowpass``: 0.5).
    lowest : int, optional
        Keep at most the ``lowest`` lowest-frequency eigenpairs (after ``prune``).

    Returns
    -------
    float
        ≥ 0, lower is more similar; in [0, 2] up to the discretization's sliver (docs/saucd.md).

    Raises
    ------
    ValueError
        Spectra of two conventions, a spectrum without area, ``prune`` outside [0, 1) or
        ``lowest`` below 2.
    metrics.WeightsError
        ``weights`` that are not 20 finite non-negative numbers.

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> reference = trimesh.creation.icosphere(subdivisions=2)
    >>> noise = np.random.default_rng(0).normal(0, 0.01, reference.vertices.shape)
    >>> test = trimesh.Trimesh(reference.vertices + noise, reference.faces)
    >>> import metrics
    >>> from metrics.saucd import saucd_from_spectra
    >>> test_spectrum, reference_spectrum = metrics.spectrum(test), metrics.spectrum(reference)
    >>> round(saucd_from_spectra(test_spectrum, reference_spectrum), 4)
    0.1456
    >>> round(saucd_from_spectra(test_spectrum, reference_spectrum,
    ...                          weights=np.linspace(0, 2, 20)), 4)
    0.1092
    """
    if weights is None:
        score = float(segment_areas(*difference_on_grid(test, reference, prune, lowest)).sum())
    else:
        score = float(knot_masses(test, reference, prune, lowest) @ validate_weights(weights))
    return min(max(score, 0.0), 2.0) if test.convention == "authors" else score


def saucd(test_mesh, reference_mesh, weights=None, operator: str = "cotan", cache_dir=None,
          max_vertices: int | None = None, convention: str = "saucd",
          prune: float = PAPER_PRUNE, lowest: int | None = None) -> float:
    """SAUCD, the Spectrum AUC Difference of two meshes (Luan et al., CVPR 2024).

    The exact spectrum of each mesh's Laplacian (dense, all N eigenvalues and the coordinates'
    projections on the eigenvectors), pruned and normalized, then the area between the two
    curves (docs/saucd.md). ``metrics.get("saucd")`` and its siblings call this with their
    operator, convention and pruning.

    Parameters
    ----------
    test_mesh, reference_mesh : trimesh.Trimesh or (vertices, faces)
        The two meshes; any connectivity.
    weights : array_like, optional
        20 non-negative frequency weights (the human-adjusted SAUCD); None: plain SAUCD.
    operator : {"cotan", "topology"}
        The revised cotan Laplacian (``saucd``) or the graph Laplacian (``saucd_topo``).
    cache_dir : str or path, optional
        A folder of cached spectra (default: ``SHAPE_GRADING_CACHE``, else none).
    max_vertices : int, optional
        Vertex limit of the dense solve (default: ``SHAPE_GRADING_MAX_VERTICES``, else 20,000).
    convention : {"saucd", "authors"}
        The paper's definition (docs/saucd.md) or the authors' published code, in float64
        (docs/saucd-conventions.md).
    prune : float
        Fraction of the highest-frequency eigenpairs dropped, int(prune·N); 0.001 is the
        paper's, larger values are this project's robust variants (``saucd_lowpass``: 0.5).
    lowest : int, optional
        Keep at most the ``lowest`` lowest-frequency eigenpairs (after ``prune``).

    Returns
    -------
    float
        ≥ 0, lower is more similar, 0 for the same mesh; in [0, 2] up to the discretization's
        sliver.

    Raises
    ------
    metrics.MeshTooLarge
        A mesh above the vertex limit (the message estimates memory and time).
    ValueError
        An unknown operator or convention, a degenerate mesh, or a bad ``prune``/``lowest``.

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> reference = trimesh.creation.icosphere(subdivisions=2)
    >>> noise = np.random.default_rng(0).normal(0, 0.01, reference.vertices.shape)
    >>> test = trimesh.Trimesh(reference.vertices + noise, reference.faces)
    >>> import metrics
    >>> round(metrics.saucd(test, reference), 4)
    0.1456
    >>> round(metrics.saucd(test, reference, operator="topology"), 4)
    0.1791
    >>> round(metrics.saucd(test, reference, convention="authors"), 4)
    0.1472
    >>> metrics.saucd(reference, reference)
    0.0
    """
    test, reference = (spectrum(mesh, operator, cache_dir=cache_dir, max_vertices=max_vertices,
                                convention=convention) for mesh in (test_mesh, reference_mesh))
    return saucd_from_spectra(test, reference, weights, prune, lowest)
