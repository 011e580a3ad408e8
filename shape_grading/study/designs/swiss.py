"""The paper's Swiss system (the default design): :mod:`shape_grading.study.tournament`."""
from __future__ import annotations

import numpy as np

from ..tournament import SwissTournament as Session
from .observer import choose, tally

__all__ = ["Session", "play"]


def play(quality, noise: float, seeds, rounds: int, rng: np.random.Generator) -> np.ndarray:
    """Sessions (one per seed) played at once; pairs exactly as :class:`Session` draws them."""
    quality = np.asarray(quality, float)
    n = len(quality)
    order = np.stack([np.random.default_rng(int(s)).permutation(n) for s in seeds])
    points = np.zeros(order.shape, int)
    counts = np.zeros((len(order), n, n))
    rows = np.arange(len(order))[:, None]
    for _ in range(rounds):
        a, b = order[:, 0:n - 1:2], order[:, 1:n:2]
        a_wins = choose(quality[a], quality[b], noise, rng)
        tally(counts, a, b, a_wins)
        points[rows, np.where(a_wins, a, b)] += 1
        key = np.take_along_axis(points, order, axis=1)
        order = np.take_along_axis(order, np.argsort(key, axis=1, kind="stable"), axis=1)
    return counts
