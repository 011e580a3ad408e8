"""JOD scaling of pairwise comparisons: Thurstone Case V maximum likelihood, as pwcmp's ``pw_scale``.

pwcmp (Perez-Ortiz & Mantiuk, "A practical guide and software for analysing pairwise comparison
experiments", 2017; github.com/mantiuk/pwcmp, MIT) scales a comparison matrix ``D`` (``D[i, j]`` =
times condition i was chosen over j) into *just-objectionable differences*: the probability that i
is chosen over j is ``Phi((q_i - q_j) / SIGMA)`` with ``SIGMA = 1.4826``, so a difference of 1 JOD
means 75 % of answers prefer the better condition. This module reimplements that estimator from
the paper and the documented behaviour of ``pw_scale.m``; ``tests/test_jod.py`` checks it against
values computed by ``pw_scale.m`` itself in GNU Octave (``tests/fixtures/pwcmp``).

The objective (minimised from all zeros, by Newton's method here and by quasi-Newton ``fminunc`` in
pwcmp) is, summed over every *ordered* pair (i, j) that was compared at least once:

- ``-log p_ij`` with ``p_ij = P_ij^D_ij (1 - P_ij)^D_ji``, ``P_ij = Phi((q_i - q_j) / SIGMA)``;
- ``prior="gaussian"``: ``-log(prior_ij + 0.1)``, where ``prior_ij`` is the normalised sum over
  all compared pairs (k, l) of the binomial likelihood of (k, l)'s answers at the distance of
  (i, j), with unanimous answers first moved one vote towards a tie; ``prior="none"``: nothing;
- ``regularization="mean0"``: ``+ 0.01 mean(q)^2`` (all N scores free; nothing else depends on
  the mean, so the minimum is the ``fix0`` one shifted to mean 0, and is computed so);
  ``"fix0"``: ``q_0 = 0``, the first condition is the reference and is not optimised.

A comparison graph in several pieces (a condition never compared is a piece of its own) is
joined as pwcmp does: the best condition of each piece, by the ISO 20462 initial estimate, is
tied once with the best of every other piece, and a :class:`JODWarning` says so. With
``prior="none"`` a maximum likelihood exists only if every split of the conditions into two
groups has answers both ways (the graph of wins is strongly connected); otherwise some scores
run off to infinity and :func:`jod_scale` refuses (pwcmp returns wherever its optimiser stops).
With the gaussian prior the posterior can lack a maximum too (see :func:`_minimise`): then the
scores are where the optimiser stopped, and a :class:`JODWarning` says so.
"""
from __future__ import annotations

import math
import threading
import warnings

import numpy as np
from scipy import linalg, sparse, special
from scipy.sparse.csgraph import connected_components

from ..errors import ShapeGradingError

SIGMA = 1.4826  # Phi(1 / SIGMA) = 0.75: 1 JOD = 75 % preference
PRIORS = ("gaussian", "none")
REGULARIZATIONS = ("mean0", "fix0")
PRIOR_FLOOR = 0.1
STEP_TOLERANCE = 1e-10  # JOD: the Newton step after the last one taken (the error left)
FULL_STEP = 0.1         # JOD: Newton steps up to this size are taken whole
F_TOLERANCE = 1e-15     # relative change of the value below which the optimiser stops
GRADIENT_TOLERANCE = 1e-9  # largest gradient component below which it stops
DIVERGED = 1e-3         # JOD: a last step this large means there was no minimum to reach
MAX_STEPS = 200
NEGLIGIBLE = math.log(1e-30)  # prior terms below this share of their class's largest are raised to
                              # it: no sum changes (the largest is 1), and no slow subnormal numbers


class JODWarning(UserWarning):
    """Some JOD values are only guesses: the comparison graph is disconnected (as pwcmp warns), or
    the posterior has no maximum."""


def _components(graph: np.ndarray) -> np.ndarray:
    """Component label per condition, numbered in order of each component's first condition."""
    _, labels = connected_components(graph, directed=False)
    first = {}
    for lab in labels:
        first.setdefault(lab, len(first))
    return np.array([first[lab] for lab in labels])


def _initial_quality(D: np.ndarray) -> np.ndarray:
    """pwcmp's ISO 20462 initial estimate (used only to pick each component's best condition)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        M = D / (D + D.T)
    M[np.isnan(M)] = 0.5
    return (-(12 / math.pi * np.arcsin(np.sqrt(M)) - 3) / 2).sum(axis=0)


def _joined(D: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(D with pwcmp's links between disconnected components, unanimous-pair mask before linking)."""
    compared = (D + D.T) > 0
    unanimous = compared & ~((D > 0) & (D.T > 0))
    labels = _components(compared)
    n_groups = labels.max() + 1
    if n_groups > 1:
        q0 = _initial_quality(D)
        best = [int(np.flatnonzero((labels == g) & (q0 == q0[labels == g].max()))[0])
                for g in range(n_groups)]
        warnings.warn(f"the comparison graph has {n_groups} disconnected components; as pwcmp "
                      f"does, their best conditions {best} are tied once with each other, so "
                      "scores across components are not measured", JODWarning, stacklevel=3)
        D = D.copy()
        for a in range(n_groups):
            for b in range(a + 1, n_groups):
                D[best[a], best[b]] = D[best[b], best[a]] = 1
    return D, unanimous


def _check_counts(counts) -> np.ndarray:
    D = np.asarray(counts, dtype=float)
    if D.ndim != 2 or D.shape[0] != D.shape[1]:
        raise ShapeGradingError(f"jod_scale: the comparison matrix must be square, got shape {D.shape}")
    if len(D) < 2:
        raise ShapeGradingError("jod_scale: at least 2 conditions are needed")
    if not np.all(np.isfinite(D)) or np.any(D < 0) or np.any(D != np.floor(D)):
        raise ShapeGradingError("jod_scale: the comparison matrix must hold non-negative integer counts")
    return D


class _Objective:
    """pwcmp's negative log posterior as a function of the free scores ``q[1:]`` (``q[0] = 0``),
    with its gradient and exact Hessian.

    pwcmp sums over ordered pairs, and (i, j) and (j, i) contribute equal terms: the likelihood
    of D_ij and D_ji at opposite distances, and the prior because the experiment's (n, k)
    combinations come in mirrored couples (n, k), (n, n − k) of equal count. So each unordered
    pair is summed once and doubled. The prior is computed in log space from the combinations
    present (one column each): for a pair at distance z and a combination (n, k),
    ``k log Phi(z) + (n − k) log Phi(−z)``, shifted by the largest value of its couple before
    ``exp`` (the prior is a ratio within each couple, so the shift cancels, and nothing
    underflows however often a pair was compared)."""

    def __init__(self, D: np.ndarray, unanimous: np.ndarray, prior: str):
        total = D + D.T
        self.rows, self.cols = np.nonzero(np.triu(total > 0, 1))   # each compared pair once
        self.won, self.lost = D[self.rows, self.cols], D[self.cols, self.rows]
        index = np.arange(len(self.rows))
        B = np.zeros((len(self.rows), len(D)))
        B[index, self.rows], B[index, self.cols] = 1 / SIGMA, -1 / SIGMA
        self.B = B[:, 1:]                                            # dz / dq[1:], pairs × free
        self.BT = sparse.csr_matrix(self.B.T)                        # two entries per pair
        self.prior = prior == "gaussian"
        if self.prior:
            shifted = D.copy()
            shifted[unanimous & (D == 0)] = 1
            shifted[unanimous & (D != 0)] -= 1
            r, c = np.nonzero(total > 0)                             # every ordered pair
            n, k = total[r, c].astype(np.int64), shifted[r, c].astype(np.int64)
            base = int(n.max()) + 1                                  # (n, k) as one integer
            codes, count = np.unique(n * base + k, return_counts=True)
            n, k = codes // base, codes % base
            mirror = np.searchsorted(codes, n * base + n - k)
            couples = np.flatnonzero(np.arange(len(codes)) < mirror)
            singles = np.flatnonzero(np.arange(len(codes)) == mirror)    # k = n − k
            # columns: a combination of each couple, the singles, then the couples' mirrors
            columns = np.concatenate([couples, singles, mirror[couples]])
            self.km = np.stack([k[columns], n[columns] - k[columns]]).astype(float)
            self.n_couples = len(couples)
            # per class: pwcmp's weight, the number of ordered pairs with the combination (a
            # single combination stands for both orientations of its pairs: half its count)
            self.weight = np.concatenate([count[couples], count[singles] / 2])

    def _fold(self, x: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Columns (the last axis of ``x``) summed into their class, in ``out``."""
        np.copyto(out, x[..., :len(self.weight)])
        out[..., :self.n_couples] += x[..., len(self.weight):]
        return out

    def _unfold(self, x: np.ndarray) -> np.ndarray:
        """A per-class array (first axis) repeated onto the class's columns."""
        return np.concatenate([x, x[:self.n_couples]])

    def _weighted(self, E: np.ndarray, vectors: list[np.ndarray], powers) -> np.ndarray:
        """``E @ (k^a m^b v)`` for each per-class ``v`` and each (a, b) of ``powers``, in one
        product (pairs × vectors × powers)."""
        k, m = self.km
        out = E @ np.stack([k ** a * m ** b * self._unfold(v) for v in vectors
                            for a, b in powers], axis=1)
        return out.reshape(len(E), len(vectors), len(powers))

    def __call__(self, free: np.ndarray, hessian: bool = True) -> tuple:
        """(value, gradient, Hessian) at ``q = [0, *free]``; (value, gradient) without ``hessian``."""
        q = np.concatenate([[0.0], free])
        z = (q[self.rows] - q[self.cols]) / SIGMA
        log_p, log_1p = special.log_ndtr(z), special.log_ndtr(-z)
        log_pdf = -0.5 * z * z - 0.5 * math.log(2 * math.pi)
        r1, r0 = np.exp(log_pdf - log_p), np.exp(log_pdf - log_1p)  # d log P/dz, -d log(1-P)/dz
        c1, c0 = r1 * (z + r1), r0 * (r0 - z)                        # -d r1/dz, d r0/dz
        won, lost, B = self.won, self.lost, self.B
        value = -2 * np.sum(won * log_p + lost * log_1p)
        gz = -2 * (won * r1 - lost * r0)                             # d value / dz, per pair
        hz = 2 * (won * c1 + lost * c0)                              # d² value / dz²
        if self.prior:
            w, n_w, (k, m) = self.weight, len(self.weight), self.km
            columns, classes = (len(z), self.km.shape[1]), (len(z), n_w)
            E = np.matmul(np.stack([log_p, log_1p], axis=1), self.km,
                          out=_workspace("E", columns))              # the logs, pairs × columns
            top = E.max(axis=0)
            top[:self.n_couples] = np.maximum(top[:self.n_couples], top[n_w:])
            E -= self._unfold(top[:n_w])
            np.maximum(E, NEGLIGIBLE, out=E)
            np.exp(E, out=E)
            folded = self._fold(E, _workspace("folded", classes))
            S = folded.sum(axis=0)                                   # normaliser, per class
            alpha = w / S
            prior = folded @ alpha                                   # per pair
            inv = 1.0 / (prior + PRIOR_FLOOR)
            eps = inv @ folded
            beta = w * eps / S ** 2
            # against a per-class v, the prior's z-derivative is F v = r1 E(k v) - r0 E(m v),
            # its second G v = r1² E(k² v) - 2 r1 r0 E(k m v) + r0² E(m² v) - c1 E(k v) - c0 E(m v)
            powers = [(1, 0), (0, 1)] + ([(2, 0), (1, 1), (0, 2)] if hessian else [])
            X = self._weighted(E, [alpha, beta], powers)
            f_alpha, f_beta = (r1 * X[:, i, 0] - r0 * X[:, i, 1] for i in (0, 1))
            value -= 2 * np.sum(np.log(prior + PRIOR_FLOOR))
            gz -= 2 * (inv * f_alpha - f_beta)
        grad = self.BT @ gz
        if not hessian:
            return value, grad
        H = (B.T * hz) @ B
        if self.prior:
            g_alpha, g_beta = (r1 * r1 * X[:, i, 2] - 2 * r1 * r0 * X[:, i, 3]
                               + r0 * r0 * X[:, i, 4] - c1 * X[:, i, 0] - c0 * X[:, i, 1]
                               for i in (0, 1))
            F = np.multiply(r1[:, None], k, out=_workspace("F", columns))
            F -= np.multiply(r0[:, None], m, out=_workspace("scratch", columns))
            F *= E
            F = self._fold(F, _workspace("F folded", classes))        # d folded / dz
            BF = self.BT @ F                                         # free × classes
            BrF = self.BT @ np.multiply(inv[:, None], F, out=_workspace("scratch", classes))
            D2BF = (w / S ** 2)[:, None] * BF.T                       # classes × free
            JB = f_alpha[:, None] * B - folded @ D2BF                 # d prior / d free
            Y = BrF @ D2BF
            T = ((B.T * (inv * g_alpha - g_beta)) @ B - Y - Y.T
                 + 2 * (BF * (w * eps / S ** 3)) @ BF.T)
            H += 2 * ((JB.T * inv ** 2) @ JB - T)
        return value, grad, H


_local = threading.local()


def _workspace(name: str, shape: tuple[int, int]) -> np.ndarray:
    """This thread's reusable work array ``name`` of ``shape`` (contents undefined). The prior's
    pairs × combinations arrays are megabytes at a few hundred subjects, and a fresh one costs
    more in page faults than the arithmetic done on it."""
    arrays = _local.__dict__.setdefault("arrays", {})
    size = shape[0] * shape[1]
    if name not in arrays or arrays[name].size < size:
        arrays[name] = np.empty(size)
    return arrays[name][:size].reshape(shape)


def _strongly_connected(D: np.ndarray) -> bool:
    return connected_components(D > 0, directed=True, connection="strong")[0] == 1


def _newton_step(grad: np.ndarray, hess: np.ndarray) -> tuple[np.ndarray, bool]:
    """(the Newton step, whether the Hessian is positive definite); where it is not, the step
    of its absolute eigenvalues (floored), which still descends."""
    try:
        return linalg.cho_solve(linalg.cho_factor(hess), -grad), True
    except linalg.LinAlgError:
        values, vectors = linalg.eigh(hess)
        values = np.maximum(np.abs(values), 1e-8 * max(np.abs(values).max(), 1e-300))
        return -vectors @ ((vectors.T @ grad) / values), False


def _minimise(objective: _Objective, x: np.ndarray) -> tuple[np.ndarray, int]:
    """Newton's method with a backtracking line search; (minimiser, objective evaluations).

    Converged after a step whose successor, predicted from the quadratic convergence of the last
    two whole steps (or measured), is below ``STEP_TOLERANCE``. It also stops where the gradient
    is below ``GRADIENT_TOLERANCE`` (L-BFGS-B's test as we ran it) or the value no longer changes
    by more than ``F_TOLERANCE`` relative (L-BFGS's and fminunc's): at a minimum, after one more
    Newton step; far from one, the posterior has none. Then the scores of some group of
    conditions grow without bound (e.g. a group that won all its comparisons with the rest, each
    pair compared once, where the prior is flat), and they are where the optimiser stopped, as
    pwcmp's are; a :class:`JODWarning` says so, as it does after ``MAX_STEPS`` steps.
    """
    value, grad, hess = objective(x)
    evaluations, last = 1, None          # last: the size of the previous step if it was whole
    for _ in range(MAX_STEPS):
        step, positive = _newton_step(grad, hess)
        size = np.abs(step).max()
        if size <= STEP_TOLERANCE or (last is not None and size ** 3 / last ** 2 <= STEP_TOLERANCE):
            return x + step, evaluations
        if np.abs(grad).max() <= GRADIENT_TOLERANCE:
            converged = positive and size <= DIVERGED
            return (x + step if converged else _unbounded(x)), evaluations
        t, slope = 1.0, grad @ step
        if not (positive and size <= FULL_STEP):   # far from the minimum: check the value falls
            while (trial := objective(x + t * step, hessian=False)[0]) > value + 1e-4 * t * slope:
                evaluations += 1
                t /= 2
                if t * size < STEP_TOLERANCE:
                    return x, evaluations
            evaluations += 1
        x, last = x + t * step, size if t == 1 else None
        previous, (value, grad, hess) = value, objective(x)
        evaluations += 1
        if abs(previous - value) <= F_TOLERANCE * max(abs(previous), abs(value), 1.0):
            return (_unbounded(x) if t * size > DIVERGED else x), evaluations
    warnings.warn(f"jod_scale: Newton's method stopped after {MAX_STEPS} steps", JODWarning,
                  stacklevel=3)
    return x, evaluations


def _unbounded(x: np.ndarray) -> np.ndarray:
    warnings.warn("the JOD posterior has no maximum: the scores of some conditions grow without "
                  "bound (e.g. they won every comparison with the rest); they are where the "
                  "optimiser stopped", JODWarning, stacklevel=4)
    return x


def jod_scale(counts, prior: str = "gaussian", regularization: str = "mean0",
              initial=None) -> np.ndarray:
    """JOD scores of N conditions from their pairwise comparisons, as pwcmp's ``pw_scale``.

    Thurstone Case V maximum likelihood (a posterior maximum with the prior): the probability
    that i is chosen over j is Phi((q_i − q_j) / 1.4826), so 1 JOD means 75 % of answers prefer
    the better condition (module docstring; docs/pairwise.md).

    Parameters
    ----------
    counts : array_like, shape (N, N)
        ``counts[i, j]``: how many times i was chosen over j (non-negative integers).
    prior : {"gaussian", "none"}
        pwcmp's default prior, or none (pure maximum likelihood).
    regularization : {"mean0", "fix0"}
        A small penalty holds the mean at 0, or the first condition is 0.
    initial : array_like, shape (N,), optional
        Starting scores (default all zeros, as pwcmp).

    Returns
    -------
    numpy.ndarray, shape (N,)
        The scores, in JOD.

    Raises
    ------
    shape_grading.errors.ShapeGradingError
        A matrix that is not square counts, fewer than 2 conditions, an unknown prior or
        regularization, or (``prior="none"``) comparisons with no finite maximum.

    Warns
    -----
    JODWarning
        A disconnected comparison graph (joined as pwcmp does), or a posterior without a maximum.

    Examples
    --------
    >>> import numpy as np
    >>> from shape_grading.study.jod import jod_scale
    >>> counts = np.array([[0, 8, 9],      # condition 0 chosen 8 times over 1, 9 over 2
    ...                    [2, 0, 7],
    ...                    [1, 3, 0]])
    >>> jod_scale(counts).round(3)
    array([ 1.036, -0.149, -0.887])
    >>> jod_scale(counts, regularization="fix0").round(3)
    array([ 0.   , -1.185, -1.923])
    """
    return jod_fit(counts, prior, regularization, initial)[0]


def jod_fit(counts, prior: str = "gaussian", regularization: str = "mean0",
            initial=None) -> tuple[np.ndarray, int]:
    """:func:`jod_scale` and the number of objective evaluations it took."""
    if prior not in PRIORS:
        raise ShapeGradingError(f"jod_scale: prior must be one of {', '.join(PRIORS)}, got {prior!r}")
    if regularization not in REGULARIZATIONS:
        raise ShapeGradingError(f"jod_scale: regularization must be one of "
                                f"{', '.join(REGULARIZATIONS)}, got {regularization!r}")
    D, unanimous = _joined(_check_counts(counts))
    if prior == "none" and not _strongly_connected(D):
        raise ShapeGradingError(
            "jod_scale: with prior='none' these comparisons have no finite maximum-likelihood "
            "scale: some group of conditions was never chosen over the rest (e.g. a unanimous "
            "pair); use prior='gaussian'")
    x0 = np.zeros(len(D) - 1)
    if initial is not None:
        initial = np.asarray(initial, float)
        x0 = initial[1:] - initial[0]
    free, evaluations = _minimise(_Objective(D, unanimous, prior), x0)
    if not np.all(np.isfinite(free)):
        raise ShapeGradingError("jod_scale: the optimiser failed (non-finite scores)")
    q = np.concatenate([[0.0], free])
    return (q if regularization == "fix0" else q - q.mean()), evaluations
