"""JOD scaling of pairwise comparisons: Thurstone Case V maximum likelihood, as pwcmp's ``pw_scale``.

pwcmp (Perez-Ortiz & Mantiuk, "A practical guide and software for analysing pairwise comparison
experiments", 2017; github.com/mantiuk/pwcmp, MIT) scales a comparison matrix ``D`` (``D[i, j]`` =
times condition i was chosen over j) into *just-objectionable differences*: the probability that i
is chosen over j is ``Phi((q_i - q_j) / SIGMA)`` with ``SIGMA = 1.4826``, so a difference of 1 JOD
means 75 % of answers prefer the better condition. This module reimplements that estimator from
the paper and the documented behaviour of ``pw_scale.m``; ``tests/test_jod.py`` checks it against
values computed by ``pw_scale.m`` itself in GNU Octave (``tests/fixtures/pwcmp``).

The objective (minimised from all zeros by quasi-Newton, as pwcmp's ``fminunc``) is, summed over
every *ordered* pair (i, j) that was compared at least once:

- ``-log p_ij`` with ``p_ij = P_ij^D_ij (1 - P_ij)^D_ji``, ``P_ij = Phi((q_i - q_j) / SIGMA)``;
- ``prior="gaussian"``: ``-log(prior_ij + 0.1)``, where ``prior_ij`` is the normalised sum over
  all compared pairs (k, l) of the binomial likelihood of (k, l)'s answers at the distance of
  (i, j), with unanimous answers first moved one vote towards a tie; ``prior="none"``: nothing;
- ``regularization="mean0"``: ``+ 0.01 mean(q)^2`` (all N scores free);
  ``"fix0"``: ``q_0 = 0``, the first condition is the reference and is not optimised.

A comparison graph in several pieces (a condition never compared is a piece of its own) is
joined as pwcmp does: the best condition of each piece, by the ISO 20462 initial estimate, is
tied once with the best of every other piece, and a :class:`JODWarning` says so. With
``prior="none"`` a maximum likelihood exists only if every split of the conditions into two
groups has answers both ways (the graph of wins is strongly connected); otherwise some scores
run off to infinity and :func:`jod_scale` refuses (pwcmp returns wherever its optimiser stops).
"""
from __future__ import annotations

import math
import warnings

import numpy as np
from scipy import optimize, special
from scipy.sparse.csgraph import connected_components

from ..errors import ShapeGradingError

SIGMA = 1.4826  # Phi(1 / SIGMA) = 0.75: 1 JOD = 75 % preference
PRIORS = ("gaussian", "none")
REGULARIZATIONS = ("mean0", "fix0")
MEAN0_WEIGHT = 0.01
PRIOR_FLOOR = 0.1


class JODWarning(UserWarning):
    """The comparison graph is disconnected: some JOD values are only guesses (as pwcmp warns)."""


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
    """pwcmp's negative log posterior and its gradient in the free scores."""

    def __init__(self, D: np.ndarray, unanimous: np.ndarray, prior: str, regularization: str):
        n = len(D)
        total = D + D.T
        self.rows, self.cols = np.nonzero(total > 0)             # every ordered compared pair
        self.won = D[self.rows, self.cols]
        self.lost = D[self.cols, self.rows]
        self.n, self.prior, self.fix0 = n, prior, regularization == "fix0"
        if prior == "gaussian":
            shifted = D.copy()
            shifted[unanimous & (D == 0)] = 1
            shifted[unanimous & (D != 0)] -= 1
            pairs = np.stack([total[self.rows, self.cols], shifted[self.rows, self.cols]], axis=1)
            # the prior sums over compared pairs; pairs with equal (n, k) give equal terms
            (n_k, self.weight) = np.unique(pairs, axis=0, return_counts=True)
            self.k, self.n_minus_k = n_k[:, 1].astype(int), (n_k[:, 0] - n_k[:, 1]).astype(int)
            self.powers = np.arange(int(n_k[:, 0].max()) + 1)

    def __call__(self, free: np.ndarray) -> tuple[float, np.ndarray]:
        q = np.concatenate([[0.0], free]) if self.fix0 else free
        z = (q[self.rows] - q[self.cols]) / SIGMA
        log_p, log_1p = special.log_ndtr(z), special.log_ndtr(-z)
        log_pdf = -0.5 * z * z - 0.5 * math.log(2 * math.pi)
        r1, r0 = np.exp(log_pdf - log_p), np.exp(log_pdf - log_1p)   # d log P / dz, -d log(1-P) / dz
        value = -np.sum(self.won * log_p + self.lost * log_1p)
        g = -(self.won * r1 - self.lost * r0)                        # d value / dz per pair
        if self.prior == "gaussian":
            k, m = self.k, self.n_minus_k
            p_pow = np.exp(np.outer(log_p, self.powers))                     # pairs x powers
            q_pow = np.exp(np.outer(log_1p, self.powers))
            aux = p_pow[:, k] * q_pow[:, m]                                   # pairs x (n, k)
            daux = aux * (np.outer(r1, k) - np.outer(r0, m))                  # d aux / dz
            s = aux.sum(axis=0)
            prior = aux @ (self.weight / s)
            w = 1.0 / (prior + PRIOR_FLOOR)
            value -= np.sum(np.log(prior + PRIOR_FLOOR))
            g -= w * (daux @ (self.weight / s)) - daux @ (self.weight * (w @ aux) / s ** 2)
        grad = (np.bincount(self.rows, g, self.n) - np.bincount(self.cols, g, self.n)) / SIGMA
        if not self.fix0:
            mean = q.mean()
            value += MEAN0_WEIGHT * mean ** 2
            grad = grad + 2 * MEAN0_WEIGHT * mean / self.n
        return value, grad[1:] if self.fix0 else grad


def _strongly_connected(D: np.ndarray) -> bool:
    return connected_components(D > 0, directed=True, connection="strong")[0] == 1


def jod_scale(counts, prior: str = "gaussian", regularization: str = "mean0",
              initial=None) -> np.ndarray:
    """N JOD values from an N x N count matrix (``counts[i, j]`` = times i was chosen over j).

    ``prior``: "gaussian" (pwcmp's default) or "none"; ``regularization``: "mean0" (a small
    penalty holds the mean near 0) or "fix0" (the first condition is 0). ``initial``: starting
    scores (default all zeros, as pwcmp). Unit: JOD (1 = 75 % preference).
    """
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
    objective = _Objective(D, unanimous, prior, regularization)
    n_free = len(D) - 1 if regularization == "fix0" else len(D)
    x0 = np.zeros(n_free) if initial is None else np.asarray(initial, float)[-n_free:]
    res = optimize.minimize(objective, x0, jac=True, method="L-BFGS-B",
                            options={"ftol": 1e-15, "gtol": 1e-9, "maxiter": 10000})
    if not np.all(np.isfinite(res.x)):
        raise ShapeGradingError(f"jod_scale: the optimiser failed ({res.message})")
    return np.concatenate([[0.0], res.x]) if regularization == "fix0" else res.x
