"""Active sampling (ASAP, Mikhailiuk et al., ICPR 2020), batch mode, written from the paper.

Scores follow a Thurstone Case V model in probit units: ``P(i over j) = Phi(s_i - s_j)``, with a
Gaussian prior ``s ~ N(0, PRIOR_VAR I)``. Before each round the posterior is recomputed from all
answers so far (its mode by Newton's method, its covariance from the Hessian there: a Laplace
approximation, standing in for the paper's message passing). For every pair the *expected
information gain* of one more comparison is the expected Kullback-Leibler divergence between the
posterior after the answer and the current one, the expectation taken over the two answers with
their predicted probabilities; for a Gaussian posterior updated by moment matching on the one
difference ``s_i - s_j`` it is the KL divergence of that difference's marginal, in closed form.
A round (batch) is the spanning tree of the pairs that maximises the summed gain (a minimum
spanning tree on 1 / gain, as the paper's batch mode): n - 1 pairs, shown in decreasing gain. A
session ends after the same number of judgments as a Swiss session (``designs.budget``); its last
round is cut to the pairs with the largest gain. Equal gains (the first round) are broken by a
jitter drawn from ``default_rng([seed, round])``.
"""
from __future__ import annotations

import numpy as np
from scipy import special
from scipy.sparse.csgraph import minimum_spanning_tree

from ..tournament import SwissTournament
from . import budget
from .observer import choose, tally

PRIOR_VAR = 1.0


def _log_pdf(z):
    return -0.5 * z * z - 0.5 * np.log(2 * np.pi)


def posterior(counts: np.ndarray, start=None, iterations: int = 50) -> tuple[np.ndarray, np.ndarray]:
    """Mode and covariance (Laplace) of the scores given ``counts[i, j]`` = times i beat j."""
    n = len(counts)
    rows, cols = np.nonzero(counts)
    w = counts[rows, cols]
    s = np.zeros(n) if start is None else np.array(start, float)

    def value(s):
        return -np.sum(w * special.log_ndtr(s[rows] - s[cols])) + s @ s / (2 * PRIOR_VAR)

    def gradient_hessian(s):
        d = s[rows] - s[cols]
        lam = np.exp(_log_pdf(d) - special.log_ndtr(d))            # -d log Phi(d) / dd = -lam
        g = -w * lam
        grad = np.bincount(rows, g, n) - np.bincount(cols, g, n) + s / PRIOR_VAR
        h = w * lam * (lam + d)
        H = np.eye(n) / PRIOR_VAR
        np.add.at(H, (rows, rows), h)
        np.add.at(H, (cols, cols), h)
        np.add.at(H, (rows, cols), -h)
        np.add.at(H, (cols, rows), -h)
        return grad, H

    f = value(s)
    for _ in range(iterations):
        grad, H = gradient_hessian(s)
        step = np.linalg.solve(H, grad)
        t = 1.0
        while value(s - t * step) > f + 1e-12 and t > 1e-8:
            t /= 2
        s = s - t * step
        f_new = value(s)
        done = f - f_new < 1e-12
        f = f_new
        if done:
            break
    return s, np.linalg.inv(gradient_hessian(s)[1])


def _kl_after(mu, v, sign):
    """KL(updated || current) of the difference's marginal after answer ``sign`` (+1: i wins)."""
    c = np.sqrt(1 + v)
    z = sign * mu / c
    lam = np.exp(_log_pdf(z) - special.log_ndtr(z))
    mu_new = mu + sign * v / c * lam
    v_new = v - v * v / (1 + v) * lam * (lam + z)
    ratio = v_new / v
    return 0.5 * (ratio + (mu_new - mu) ** 2 / v - 1 - np.log(ratio))


def information_gain(mean: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """Expected information gain (nats) of comparing i with j, for every i < j (else 0)."""
    i, j = np.triu_indices(len(mean), 1)
    mu = mean[i] - mean[j]
    v = cov[i, i] + cov[j, j] - 2 * cov[i, j]
    p = special.ndtr(mu / np.sqrt(1 + v))
    gain = np.zeros((len(mean), len(mean)))
    gain[i, j] = p * _kl_after(mu, v, 1) + (1 - p) * _kl_after(mu, v, -1)
    return gain


def batch(counts: np.ndarray, rng: np.random.Generator, start=None) -> tuple[list, np.ndarray]:
    """(Pairs (i, j) of the max-gain spanning tree in decreasing gain, posterior mode)."""
    mean, cov = posterior(counts, start)
    gain = information_gain(mean, cov)
    i, j = np.nonzero(np.triu(np.ones_like(gain, bool), 1))
    g = gain[i, j] * (1 + 1e-9 * rng.random(len(i)))           # break exact ties reproducibly
    weights = np.zeros_like(gain)
    weights[i, j] = 1.0 / np.maximum(g, 1e-300)
    tree = minimum_spanning_tree(weights).tocoo()
    pairs = sorted(zip(tree.row.tolist(), tree.col.tolist()), key=lambda p: -gain[min(p), max(p)])
    return pairs, mean


class Session(SwissTournament):
    """An ASAP session: rounds are batches drawn from this session's own answers."""

    design = "asap"

    def __init__(self, stimuli, rounds: int = 6, seed: int = 0):
        super().__init__(stimuli, rounds=rounds, seed=seed)
        self.budget = budget(len(self.stimuli), self.rounds)
        self._mean = None
        self._draw()

    def _draw(self) -> None:
        n = len(self.stimuli)
        index = {m: k for k, m in enumerate(self.stimuli)}
        counts = np.zeros((n, n))
        for _, a, b, winner in self.history:
            loser = b if winner == a else a
            counts[index[winner], index[loser]] += 1
        pairs, self._mean = batch(counts, np.random.default_rng([self.seed, self.round]), self._mean)
        self._batch = [(self.stimuli[i], self.stimuli[j]) for i, j in pairs]
        self._start = len(self.history)

    @property
    def complete(self) -> bool:
        """True once the session has made its budget of judgments."""
        return len(self.history) >= self.budget

    def pairs(self):
        """The pairs of the current batch still to judge, within the budget (empty once complete)."""
        if self.complete:
            return []
        return self._batch[:self.budget - self._start]

    def bye(self):
        """None: ASAP gives no mesh a bye."""
        return None

    def _next_round(self) -> None:
        self.round += 1
        self._judged = {}
        if not self.complete:
            self._draw()


def play(quality, noise: float, seeds, rounds: int, rng: np.random.Generator,
         pooled: bool = False) -> np.ndarray:
    """Sessions played one after another; ``pooled``: each batch is drawn from all sessions'
    answers so far (the paper's setting) instead of the session's own."""
    quality = np.asarray(quality, float)
    n = len(quality)
    total = budget(n, rounds)
    counts = np.zeros((len(seeds), n, n))
    for k, seed in enumerate(seeds):
        done, rnd, mean = 0, 1, None
        while done < total:
            seen = counts.sum(axis=0) if pooled else counts[k]
            pairs, mean = batch(seen, np.random.default_rng([int(seed), rnd]), mean)
            pairs = np.array(pairs[:total - done])
            a, b = pairs[:, 0][None], pairs[:, 1][None]
            tally(counts[k:k + 1], a, b, choose(quality[a], quality[b], noise, rng))
            done += len(pairs)
            rnd += 1
    return counts
