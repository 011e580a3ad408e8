"""Eigenvalues of a symmetric tridiagonal matrix T and ZᵀY for a few columns Y (Z the orthonormal
eigenvectors of T), in O(N²) time and O(N·k) memory, without forming Z.

LAPACK has no routine for this: ``dsteqr`` and ``dstevd`` form the N×N matrix Z (O(N³)), and
``dbdsqr`` carries only k columns but its relative-accuracy bidiagonal QR iteration takes about
4× as long as this one at N = 2,000. This is the implicit QL algorithm with Wilkinson's shift
(Bowdler, Martin, Reinsch and Wilkinson, Numer. Math. 11, 1968; in the implicit-shift form of
LAPACK's ``dsteqr``, with its splitting test), whose plane rotations are applied to the rows of
Y instead of the columns of Z. It is backward stable:
eigenvalues within a small multiple of ε·‖T‖, as dense ``eigh``. Compiled by numba on the first
call; the machine code is cached on disk (beside this file, else in the user's cache folder), so
later processes only load it; where neither can be written it is compiled once per process.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

MAX_SWEEPS = 60   # QL sweeps allowed per eigenvalue (dsteqr allows 30 on average; 2–3 are typical)


def ql_projections(diagonal: np.ndarray, offdiagonal: np.ndarray, signal: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(eigenvalues ascending, ZᵀY) of the tridiagonal T with ``diagonal`` (N) and
    ``offdiagonal`` (N−1), for Y = ``signal`` (N, k). Ties keep their QL order (stable sort).

    Raises numpy.linalg.LinAlgError if T is not finite or an eigenvalue does not converge in
    MAX_SWEEPS sweeps.
    """
    diagonal = np.asarray(diagonal, dtype=np.float64)
    offdiagonal = np.asarray(offdiagonal, dtype=np.float64)
    n = len(diagonal)
    if not (np.isfinite(diagonal).all() and np.isfinite(offdiagonal).all()):
        raise np.linalg.LinAlgError("tridiagonal matrix has non-finite entries")
    # Work on T / 2^p with ‖T / 2^p‖ near 1: exact in floating point, and the squares inside the
    # rotations can neither overflow nor underflow whatever the mesh's units.
    size = max(np.abs(diagonal).max(initial=0.0), np.abs(offdiagonal).max(initial=0.0))
    power = 2.0 ** np.round(np.log2(size)) if size > 0 else 1.0
    # QL on T reversed (PTP, P the exchange matrix) is QR on T: it deflates from T's last row up,
    # which splits exactly repeated eigenvalues of dsytrd's tridiagonal matrices of meshes 2–10×
    # less than QL from the first row (docs/saucd-conventions.md).
    d = diagonal[::-1] / power
    e = np.append(offdiagonal[::-1] / power, 0.0)[:n]
    y = np.array(np.asarray(signal)[::-1], dtype=np.float64, order="C")
    if n > 1 and _implicit_ql(d, e, y, MAX_SWEEPS) != 0:
        raise np.linalg.LinAlgError(f"tridiagonal QL did not converge in {MAX_SWEEPS} sweeps")
    order = np.argsort(d, kind="stable")     # rows of y belong to d's entries, whatever the order
    return d[order] * power, y[order]


def _compiled(function):
    """``function`` compiled by numba, its machine code cached on disk where numba finds a
    writable place (a read-only installation with no writable home has none)."""
    try:
        return njit(cache=True, nogil=True)(function)
    except RuntimeError:      # "cannot cache function ...: no locator available"
        return njit(nogil=True)(function)


@_compiled
def _implicit_ql(d, e, y, max_sweeps):
    """Implicit QL in place: ``d`` ← eigenvalues (unordered), ``e`` (T[i, i+1], e[N−1] = 0)
    destroyed, rows of ``y`` (N, k) ← ZᵀY. Returns 0, or 1 + the index of an eigenvalue that
    did not converge."""
    n = d.shape[0]
    k = y.shape[1]
    eps2 = (2.0 ** -52) ** 2
    tiny = 2.0 ** -1022
    for l in range(n):
        sweeps = 0
        while True:
            # T splits below the first m ≥ l whose off-diagonal is negligible next to its
            # diagonal neighbours (LAPACK dsteqr's test).
            m = l
            while m < n - 1 and e[m] * e[m] > eps2 * abs(d[m]) * abs(d[m + 1]) + tiny:
                m += 1
            if m == l:
                break
            sweeps += 1
            if sweeps > max_sweeps:
                return 1 + l
            # Wilkinson's shift from the leading 2×2 block, applied implicitly.
            g = (d[l + 1] - d[l]) / (2.0 * e[l])
            r = math.sqrt(g * g + 1.0)
            g = d[m] - d[l] + e[l] / (g + (r if g >= 0 else -r))
            s = c = 1.0
            p = 0.0
            split = False
            for i in range(m - 1, l - 1, -1):
                f = s * e[i]
                b = c * e[i]
                r = math.sqrt(f * f + g * g)
                e[i + 1] = r
                if r == 0.0:             # the sweep decoupled T: restart with the smaller block
                    d[i + 1] -= p
                    e[m] = 0.0
                    split = True
                    break
                s = f / r
                c = g / r
                g = d[i + 1] - p
                r = (d[i] - g) * s + 2.0 * c * b
                p = s * r
                d[i + 1] = g + p
                g = c * r - b
                for j in range(k):       # the same rotation on rows i, i+1 of y
                    f = y[i + 1, j]
                    y[i + 1, j] = s * y[i, j] + c * f
                    y[i, j] = c * y[i, j] - s * f
            if not split:
                d[l] -= p
                e[l] = g
                e[m] = 0.0
    return 0
