"""Random pairs: every round is a fresh random pairing (the Swiss system's first round, again)."""
from __future__ import annotations

import numpy as np

from ..tournament import SwissTournament
from .observer import choose, tally


def _order(seed: int, rnd: int, n: int) -> np.ndarray:
    return np.random.default_rng([seed, rnd]).permutation(n)


class Session(SwissTournament):
    """Round 1 as the Swiss system; round r > 1 pairs adjacently a permutation drawn from
    ``default_rng([seed, r])``, independent of the points."""

    design = "random"

    def _next_round(self) -> None:
        self.round += 1
        self.order = tuple(self.stimuli[i] for i in _order(self.seed, self.round, len(self.stimuli)))
        self._judged = {}


def play(quality, noise: float, seeds, rounds: int, rng: np.random.Generator) -> np.ndarray:
    """Sessions (one per seed) played at once, the pairs exactly as ``Session`` draws them;
    (sessions, n, n) win counts."""
    quality = np.asarray(quality, float)
    n = len(quality)
    counts = np.zeros((len(seeds), n, n))
    for r in range(1, rounds + 1):
        order = np.stack([np.random.default_rng(int(s)).permutation(n) if r == 1
                          else _order(int(s), r, n) for s in seeds])
        a, b = order[:, 0:n - 1:2], order[:, 1:n:2]
        tally(counts, a, b, choose(quality[a], quality[b], noise, rng))
    return counts
