"""The simulated observer shared by every design's ``play``: the larger of quality + noise wins."""
from __future__ import annotations

import numpy as np


def choose(qa: np.ndarray, qb: np.ndarray, noise: float, rng: np.random.Generator) -> np.ndarray:
    """True where the first mesh wins: each mesh gets an independent N(0, noise^2) draw per
    comparison (as ``simulate``); exact ties are a fair coin."""
    a = qa + noise * rng.standard_normal(np.shape(qa))
    b = qb + noise * rng.standard_normal(np.shape(qb))
    return (a > b) | ((a == b) & (rng.random(np.shape(qa)) < 0.5))


def tally(counts: np.ndarray, a: np.ndarray, b: np.ndarray, a_wins: np.ndarray) -> None:
    """Add one win per row of pairs (sessions x pairs) into ``counts`` (sessions x n x n)."""
    s = np.broadcast_to(np.arange(len(counts))[:, None], a.shape)
    np.add.at(counts, (s, np.where(a_wins, a, b), np.where(a_wins, b, a)), 1)
