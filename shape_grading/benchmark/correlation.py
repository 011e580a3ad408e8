"""Agreement between metrics and human scores (docs/tournament.md (From scores to the report)), with bootstrap intervals.

Conventions
- A metric's *goodness* is −value for lower-is-better metrics and value otherwise, so every
  correlation is signed: +1 means the metric orders meshes exactly as people do.
- Per object, over its meshes: PLCC (Pearson), SROCC (Spearman, average ranks for ties), KROCC
  (Kendall tau-b), and ``plcc_logistic``: PLCC after the VQEG 5-parameter logistic mapping of the
  goodness to the human score (constrained non-decreasing, so the sign is respected).
- A correlation is undefined (n/a, NaN) when either input is constant or fewer than
  ``MIN_MESHES`` meshes have both a value and a score; the logistic criterion is also n/a when its
  fit fails. In the ``average`` over objects an n/a counts as 0 (as the authors do) and
  ``n_na`` says how many there were. A metric whose values are all "unavailable: …" is reported
  as unavailable (value NaN, the reason in ``note``), its average too.
- A metric not defined for some meshes (measure's "n/a: …", ``metrics.MetricNotApplicable``,
  e.g. ``dihedral_error`` where the distorted mesh has another connectivity) is correlated on the
  meshes where it is defined, and the ``note`` says so: "defined on 12 of 28 meshes (16 not
  applicable: …)". Where it is defined on none of an object's meshes, that object's value is NaN
  with the note "not applicable: …" (not counted as an undefined correlation; 0 in the average,
  as for an unavailable object).
- Meshes missing a value (error) or a human score are left out of that correlation and counted
  in ``n_missing``; nothing is dropped silently.
- Bootstrap (beyond the paper): meshes are resampled with replacement within each object, the
  same resamples for every metric (seeded by seed, object name and mesh count), each scored from
  its weights (how many times each mesh is drawn: :func:`resampled`); the 95 % interval is the
  2.5/97.5 percentile. The average's resample value averages the objects' resample values
  (n/a → 0). Resamples in which a correlation is undefined are ignored for per-object intervals.
  ``plcc_logistic`` gets no interval (a curve fit per resample is too slow for its worth).
- Per-kind breakdown: within each (object, kind) the correlation over that kind's levels,
  averaged over objects (n/a → 0, counted). It tells whether a metric orders the severity levels
  of one distortion kind as people do.
"""
from __future__ import annotations

import warnings
import zlib
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.optimize import curve_fit
from scipy.stats import kendalltau, rankdata

from ..errors import ShapeGradingError
from ..outputs import CONDITION, error_text, metric_directions
from .metric_calls import NOT_APPLICABLE as MEASURE_NA  # measure's error prefix of an n/a cell

CRITERIA = ("plcc", "srocc", "krocc", "plcc_logistic")
BOOTSTRAP_CRITERIA = ("plcc", "srocc", "krocc")
MIN_MESHES = 3
TIDY_COLUMNS = ["metric", "object", "criterion", "value", "n", "n_missing", "n_na",
                "ci_low", "ci_high", "note"]
NA_CONSTANT = "n/a: constant input"
NA_FEW = f"n/a: fewer than {MIN_MESHES} meshes with a value and a score"
NA_FIT = "n/a: logistic fit failed"
NOT_APPLICABLE = "not applicable"   # note of a cell whose metric is not defined for its meshes
MAX_LOGISTIC_SLOPE = 20.0
DENSE_KENDALL_MAX = 128     # columns up to which kendall_rows compares all pairs at once


# ---------------------------------------------------------------- batch correlations (rows)

def pearson_rows(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Pearson r of each row pair of 2-D arrays; NaN for a constant row."""
    xc = x - x.mean(axis=1, keepdims=True)
    yc = y - y.mean(axis=1, keepdims=True)
    constant = (np.ptp(x, axis=1) == 0) | (np.ptp(y, axis=1) == 0)
    den = np.sqrt((xc * xc).sum(axis=1) * (yc * yc).sum(axis=1))
    with np.errstate(invalid="ignore", divide="ignore"):
        r = (xc * yc).sum(axis=1) / den
    r = np.clip(r, -1.0, 1.0)
    r[constant] = np.nan
    return r


def spearman_rows(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Spearman's rho of each row pair of 2-D arrays (average ranks for ties); NaN for a constant
    row."""
    return pearson_rows(rankdata(x, axis=1), rankdata(y, axis=1))


def kendall_rows(x: np.ndarray, y: np.ndarray, chunk_bytes: float = 5e7) -> np.ndarray:
    """Kendall tau-b of each row pair: Σ sx·sy / √(Σ|sx| Σ|sy|) over pairs, s = pair signs.

    Up to ``DENSE_KENDALL_MAX`` columns all pairs of a chunk of rows at once (O(n²) per row,
    vectorised); above, row by row with scipy's O(n log n) tau-b (pooled tables reach 12,000
    stimuli), which is faster there (``benchmarks/bench_pooled.py``).
    """
    b, n = x.shape
    if n > DENSE_KENDALL_MAX:
        return _kendall_sorted_rows(x, y)
    out = np.empty(b)
    step = max(1, int(chunk_bytes // (8 * n * n)))
    for start in range(0, b, step):
        xs, ys = x[start:start + step], y[start:start + step]
        sx = np.sign(xs[:, :, None] - xs[:, None, :])
        sy = np.sign(ys[:, :, None] - ys[:, None, :])
        den = np.sqrt(np.abs(sx).sum(axis=(1, 2)) * np.abs(sy).sum(axis=(1, 2)))
        with np.errstate(invalid="ignore", divide="ignore"):
            tau = (sx * sy).sum(axis=(1, 2)) / den
        tau[den == 0] = np.nan
        out[start:start + step] = np.clip(tau, -1.0, 1.0)
    return out


def _kendall_sorted_rows(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    out = np.empty(x.shape[0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")          # scipy warns on a constant row: NaN here
        for i, (xi, yi) in enumerate(zip(x, y)):
            out[i] = kendalltau(xi, yi).statistic
    return np.clip(out, -1.0, 1.0)


ROWS = {"plcc": pearson_rows, "srocc": spearman_rows, "krocc": kendall_rows}


# ---------------------------------------------------------------- resamples as weights
# A bootstrap resample of n rows is a weight per row: how many times it was drawn. The
# correlations of many resamples at once, from the weights: PLCC weighted, SROCC the weighted
# PLCC of ranks from counts of the original values (no sort per resample), Kendall's tau-b from
# counts and matrix products up to ``COUNTS_KENDALL_MAX`` rows, above from scipy's O(n log n)
# algorithm on each resample written out (benchmarks/bench_pooled.py measured the crossover).

CHUNK_ELEMENTS = 4_000_000    # resample weights scored at once (32 MB of float64 per array)
COUNTS_KENDALL_MAX = 1000     # rows up to which resampled_kendall is the faster


def counts(idx: np.ndarray, n: int) -> np.ndarray:
    """(b, n) weights: how many times each of ``n`` rows is in each row of ``idx``."""
    b = idx.shape[0]
    return np.bincount((idx + n * np.arange(b)[:, None]).ravel(),
                       minlength=b * n).reshape(b, n).astype(float)


def _constant(values: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Per resample: whether every drawn row has the same value."""
    drawn = w > 0
    return (np.where(drawn, values, np.inf).min(axis=1)
            == np.where(drawn, values, -np.inf).max(axis=1))


def weighted_pearson(x: np.ndarray, y: np.ndarray, w: np.ndarray,
                     constant: np.ndarray | None = None) -> np.ndarray:
    """Pearson r of each resample given as weights ``w`` (b, n) over rows with values ``x``,
    ``y`` (1-D, or (b, n)); NaN where one side is constant (``constant`` may be given)."""
    total = w.sum(axis=1, keepdims=True)
    xc = x - (w * x).sum(axis=1, keepdims=True) / total
    yc = y - (w * y).sum(axis=1, keepdims=True) / total
    with np.errstate(invalid="ignore", divide="ignore"):
        r = (w * xc * yc).sum(axis=1) / np.sqrt((w * xc * xc).sum(axis=1)
                                                 * (w * yc * yc).sum(axis=1))
    r = np.clip(r, -1.0, 1.0)
    if constant is None:
        constant = _constant(np.broadcast_to(x, w.shape), w) | _constant(
            np.broadcast_to(y, w.shape), w)
    r[constant] = np.nan
    return r


def resampled_ranks(values: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(b, n): the average rank (1-based; tied rows share their mean rank, as
    ``scipy.stats.rankdata`` on the resample written out) of each row in each resample given as
    weights ``w`` (b, n), from counts: O(n) per resample, no sort."""
    unique, codes = np.unique(values, return_inverse=True)
    m, b = unique.size, w.shape[0]
    code = np.broadcast_to(codes.reshape(-1), w.shape)
    per_value = np.bincount((code + m * np.arange(b)[:, None]).ravel(), weights=w.ravel(),
                            minlength=b * m).reshape(b, m)
    average = (np.cumsum(per_value, axis=1) - per_value) + (per_value + 1) / 2.0
    return np.take_along_axis(average, code, axis=1)


def resampled_kendall(x: np.ndarray, y: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Kendall's tau-b of each resample given as weights ``w`` (b, n): w·S·w / √(w·Ax·w ·
    w·Ay·w) with S = sign(Δx)·sign(Δy), Ax = |sign(Δx)|, Ay = |sign(Δy)| over the row pairs
    (copies of one row are tied in both). Matrix products instead of n² pair signs per
    resample; NaN where constant."""
    sx, sy = np.sign(x[:, None] - x[None, :]), np.sign(y[:, None] - y[None, :])
    num, dx, dy = (((w @ m) * w).sum(axis=1) for m in (sx * sy, np.abs(sx), np.abs(sy)))
    with np.errstate(invalid="ignore", divide="ignore"):
        tau = num / np.sqrt(dx * dy)
    tau[(dx == 0) | (dy == 0)] = np.nan
    return np.clip(tau, -1.0, 1.0)


def _kendall_written_out(x: np.ndarray, y: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Kendall's tau-b of each resample written out (each row repeated by its weight), by
    scipy's O(n log n) tau-b."""
    out = np.empty(w.shape[0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")          # scipy warns on a constant resample: NaN here
        for i, weights in enumerate(w.astype(int)):
            out[i] = kendalltau(np.repeat(x, weights), np.repeat(y, weights)).statistic
    return np.clip(out, -1.0, 1.0)


def resampled(x: np.ndarray, y: np.ndarray, weights: np.ndarray,
              criteria: tuple[str, ...] = BOOTSTRAP_CRITERIA) -> dict[str, np.ndarray]:
    """criterion → the correlation (of ``criteria``: PLCC, SROCC and KROCC by default) of each
    resample given as ``weights`` (b, n) over the rows (``x``, ``y``); NaN where a resample is
    constant on one side. Scored in chunks of ``CHUNK_ELEMENTS`` weights."""
    n_boot = weights.shape[0]
    out = {c: np.empty(n_boot) for c in criteria}
    step = max(1, CHUNK_ELEMENTS // max(1, x.size))
    for start in range(0, n_boot, step):
        w = weights[start:start + step]
        chunk = slice(start, start + step)
        constant = _constant(np.broadcast_to(x, w.shape), w) | _constant(
            np.broadcast_to(y, w.shape), w)
        if "plcc" in out:
            out["plcc"][chunk] = weighted_pearson(x, y, w, constant)
        if "srocc" in out:
            out["srocc"][chunk] = weighted_pearson(resampled_ranks(x, w), resampled_ranks(y, w),
                                                   w, constant)
        if "krocc" in out:
            out["krocc"][chunk] = (resampled_kendall(x, y, w) if x.size <= COUNTS_KENDALL_MAX
                                   else _kendall_written_out(x, y, w))
    return out


def point_value(x: np.ndarray, y: np.ndarray, criterion: str) -> tuple[float, str]:
    """(value, n/a reason or "") of ``criterion`` between the goodness ``x`` and the scores
    ``y``: NaN with ``NA_FEW`` under ``MIN_MESHES`` rows, ``NA_CONSTANT`` for a constant side,
    ``NA_FIT`` where the logistic fit fails."""
    if x.size < MIN_MESHES:
        return float("nan"), NA_FEW
    if criterion == "plcc_logistic":
        value = plcc_logistic(x, y)
        constant = np.ptp(x) == 0 or np.ptp(y) == 0
        return value, ("" if np.isfinite(value) else NA_CONSTANT if constant else NA_FIT)
    value = float(ROWS[criterion](x[None], y[None])[0])
    return value, ("" if np.isfinite(value) else NA_CONSTANT)


def goodness(values, lower_is_better: bool) -> np.ndarray:
    """A metric's values as goodness: −value for a lower-is-better metric, else the value."""
    values = np.asarray(values, dtype=float)
    return -values if lower_is_better else values


def correlate(values, human, lower_is_better: bool) -> dict[str, float]:
    """PLCC, SROCC and KROCC between a metric's goodness and the human scores.

    The goodness is −value for a lower-is-better metric, so +1 always means "orders the meshes
    as people do". SROCC ranks ties by their average rank; KROCC is Kendall's tau-b.

    Parameters
    ----------
    values : array_like, shape (n,)
        The metric's values on n meshes.
    human : array_like, shape (n,)
        The human scores of the same meshes (``miu``: higher = better).
    lower_is_better : bool
        The metric's direction.

    Returns
    -------
    dict
        ``{"plcc", "srocc", "krocc"}`` → float in [−1, 1]; NaN (n/a) when either input is
        constant or n < 3.

    Raises
    ------
    ValueError
        Inputs of different shapes, not 1-D, or not finite (drop and count the meshes without
        a value or a score first).

    Examples
    --------
    >>> from shape_grading.benchmark.correlation import correlate
    >>> human = [4.5, 3.9, 3.1, 2.2, 1.4, 1.0]           # miu of six meshes, higher = better
    >>> chamfer = [0.001, 0.002, 0.004, 0.003, 0.009, 0.02]
    >>> {k: round(v, 4) for k, v in correlate(chamfer, human, lower_is_better=True).items()}
    {'plcc': 0.8167, 'srocc': 0.9429, 'krocc': 0.8667}
    >>> correlate(chamfer[:2], human[:2], lower_is_better=True)
    {'plcc': nan, 'srocc': nan, 'krocc': nan}
    """
    x = goodness(values, lower_is_better)
    y = np.asarray(human, dtype=float)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(f"correlate: values {x.shape} and human {y.shape} must be equal 1-D")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise ValueError("correlate: non-finite input (drop and count missing meshes first)")
    if x.size < MIN_MESHES:
        return {c: float("nan") for c in ROWS}
    return {c: float(f(x[None], y[None])[0]) for c, f in ROWS.items()}


# ---------------------------------------------------------------- VQEG logistic

def _logistic5(x, b1, b2, b3, b4, b5):
    return b1 * (0.5 - 1.0 / (1.0 + np.exp(np.clip(b2 * (x - b3), -50, 50)))) + b4 * x + b5


def _logistic5_jac(x, b1, b2, b3, b4, b5):
    e = 1.0 / (1.0 + np.exp(np.clip(b2 * (x - b3), -50, 50)))  # logistic of -b2 (x - b3)
    slope = b1 * e * (1.0 - e)                                  # d f / d (b2 (x - b3))
    return np.stack([0.5 - e, slope * (x - b3), -slope * b2, x, np.ones_like(x)], axis=1)


def _logistic_grid_fit(z: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, float]:
    """Best (b1..b5) over a grid of (b2, b3), where the model is linear in b1, b4, b5.

    For each grid point the least squares with b1, b4 ≥ 0 (b5 free) is solved exactly: the
    unconstrained 2-column solution if it is feasible, else the better single column, else 0.
    """
    b2, b3 = np.meshgrid(np.geomspace(0.1, MAX_LOGISTIC_SLOPE, 24),
                         np.quantile(z, np.linspace(0.05, 0.95, 19)), indexing="ij")
    b2, b3 = b2.ravel(), b3.ravel()
    sig = _logistic5(z[None, :], 1.0, b2[:, None], b3[:, None], 0.0, 0.0)
    sc = sig - sig.mean(axis=1, keepdims=True)
    zc, yc = z - z.mean(), y - y.mean()
    a, b, c = (sc * sc).sum(1), sc @ zc, zc @ zc
    r1, r2, total = sc @ yc, zc @ yc, yc @ yc
    det = a * c - b * b
    with np.errstate(invalid="ignore", divide="ignore"):
        both = np.stack([(c * r1 - b * r2) / det, (a * r2 - b * r1) / det], axis=1)
        only_s = np.stack([np.maximum(r1 / a, 0.0), np.zeros_like(a)], axis=1)
    only_z = np.tile([0.0, max(r2 / c, 0.0)], (a.size, 1))
    candidates = [both, only_s, only_z]
    sse = []
    for coef in candidates:
        feasible = np.isfinite(coef).all(axis=1) & (coef >= 0).all(axis=1)
        value = total - 2 * (coef[:, 0] * r1 + coef[:, 1] * r2) + (
            coef[:, 0] ** 2 * a + 2 * coef[:, 0] * coef[:, 1] * b + coef[:, 1] ** 2 * c)
        sse.append(np.where(feasible, value, np.inf))
    sse = np.stack(sse)  # (3, grid)
    which, point = np.unravel_index(np.argmin(sse), sse.shape)
    coef = candidates[which][point]
    b5 = y.mean() - coef[0] * sig[point].mean() - coef[1] * z.mean()
    return np.array([coef[0], b2[point], b3[point], coef[1], b5]), float(sse[which, point])


def plcc_logistic(good: np.ndarray, human: np.ndarray) -> float:
    """PLCC between the human scores and the VQEG 5-parameter logistic of the goodness.

    f(z) = b1·(½ − 1/(1 + exp(b2 (z − b3)))) + b4·z + b5 on the standardized goodness z, fitted
    by least squares constrained non-decreasing (b1, b2, b4 ≥ 0) so a metric that orders meshes
    the wrong way cannot score well, with b2 ≤ ``MAX_LOGISTIC_SLOPE`` (a near step). The start is
    the best point of a (b2, b3) grid (the model is linear in b1, b4, b5 there), refined by
    bounded ``curve_fit``. NaN when the input or the fitted curve is constant.

    Parameters
    ----------
    good : array_like, shape (n,)
        The metric's goodness (−value for a lower-is-better metric).
    human : array_like, shape (n,)
        The human scores.

    Returns
    -------
    float
        In [−1, 1]; NaN when n < 6, either input is constant, or the fitted curve is.

    Examples
    --------
    >>> import numpy as np
    >>> from shape_grading.benchmark.correlation import plcc_logistic
    >>> human = [4.5, 3.9, 3.1, 2.2, 1.4, 1.0]           # miu of six meshes, higher = better
    >>> chamfer = [0.001, 0.002, 0.004, 0.003, 0.009, 0.02]
    >>> round(plcc_logistic(-np.array(chamfer), np.array(human)), 4)
    0.9484
    """
    x, y = np.asarray(good, float), np.asarray(human, float)
    if x.size < 6 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return float("nan")
    z = (x - x.mean()) / x.std()
    params, sse = _logistic_grid_fit(z, y)
    lower = [0.0, 0.0, -np.inf, 0.0, -np.inf]
    upper = [np.inf, MAX_LOGISTIC_SLOPE, np.inf, np.inf, np.inf]
    try:
        refined, _ = curve_fit(_logistic5, z, y, p0=np.clip(params, lower, upper),
                               jac=_logistic5_jac, bounds=(lower, upper), max_nfev=200)
        if np.sum((_logistic5(z, *refined) - y) ** 2) < sse:
            params = refined
    except (RuntimeError, ValueError):
        pass  # keep the grid optimum
    fitted = _logistic5(z, *params)
    if np.ptp(fitted) <= 1e-12 * max(1.0, np.abs(fitted).max()):
        return float("nan")
    return float(pearson_rows(fitted[None], y[None])[0])


# ---------------------------------------------------------------- the benchmark

@dataclass
class _Cell:
    """One metric on one object: goodness and human score of the meshes that have both."""
    x: np.ndarray
    y: np.ndarray
    kinds: np.ndarray
    keys: np.ndarray          # row keys "kind_level" ("kind_level@condition"), as x and y
    n_missing: int
    unavailable: str          # "" or the "unavailable: …" reason
    n_not_applicable: int = 0  # rows where the metric is not defined (measure's "n/a: …")
    not_applicable: str = ""   # "" or the first such reason, without the "n/a: " prefix
    levels: np.ndarray | None = None      # the rows' levels, as x and y
    conditions: np.ndarray | None = None  # the rows' conditions (None: scores without any)

    @property
    def undefined(self) -> str:
        """Why the cell has no value at all: the unavailable reason, "not applicable: …" when
        the metric is defined on none of the object's meshes, else ""."""
        if self.unavailable:
            return self.unavailable
        if self.n_not_applicable and self.x.size == 0:
            return f"{NOT_APPLICABLE}: {self.not_applicable}"
        return ""

    def coverage(self) -> str:
        """The note of a cell correlated on part of its meshes, "" when all are defined."""
        if not self.n_not_applicable or self.x.size == 0:
            return ""
        total = self.x.size + self.n_missing
        return (f"defined on {self.x.size} of {total} meshes ({self.n_not_applicable} "
                f"{NOT_APPLICABLE}: {self.not_applicable})")


def resample_indices(seed: int, obj: str, n: int, n_boot: int) -> np.ndarray:
    """(n_boot, n) bootstrap indices of an object's n meshes, seeded by ``seed``, the object's name
    and n (the same resamples for every metric)."""
    rng = np.random.default_rng([seed, zlib.crc32(obj.encode()), n])
    return rng.integers(0, n, size=(n_boot, n))


def _check_columns(df: pd.DataFrame, columns, what: str) -> None:
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise ValueError(f"{what}: missing columns {missing}")


class Benchmark:
    """Correlations of every metric with the human scores, per object and on average.

    ``measure_table``: tidy (object, kind, level, metric, value, error); ``human_scores``:
    (object, kind, level, miu), and optionally ``condition``: then every (mesh, condition) is a
    row of the correlations, with the mesh's value (scores pooled over conditions);
    ``lower_is_better``: metric → bool (defaults to the metrics registry).
    """

    def __init__(self, measure_table: pd.DataFrame, human_scores: pd.DataFrame,
                 lower_is_better: dict[str, bool] | None = None, *, n_boot: int = 1000,
                 seed: int = 0):
        _check_columns(measure_table, ["object", "kind", "level", "metric", "value"],
                       "measure table")
        _check_columns(human_scores, ["object", "kind", "level", "miu"], "human scores")
        self.n_boot, self.seed = int(n_boot), int(seed)
        table = measure_table.copy()
        table["error"] = error_text(table["error"]) if "error" in table else ""
        self.metrics = list(dict.fromkeys(table["metric"]))
        self.lower_is_better = self._directions(lower_is_better)
        self.objects = list(dict.fromkeys(list(table["object"]) + list(human_scores["object"])))
        self.cells = self._cells(table, human_scores)
        self._boot_cache: dict = {}
        self._paired_cache: dict = {}

    def _directions(self, given):
        return metric_directions(self.metrics, given)

    def _cells(self, table: pd.DataFrame, human: pd.DataFrame) -> dict:
        """(metric, object) → :class:`_Cell`: every scored row of the object (one per mesh, or
        per mesh and condition when the scores have a ``condition`` column; a mesh's value
        serves each of its conditions), then the measured meshes that have no score."""
        conditioned = CONDITION in human.columns
        human = human.assign(mesh=human["kind"].astype(str) + "_" + human["level"].astype(str))
        human["key"] = human["mesh"] + ("@" + human[CONDITION].astype(str) if conditioned
                                        else "")
        table = table.assign(mesh=table["kind"].astype(str) + "_" + table["level"].astype(str))
        cells = {}
        for obj in self.objects:
            h = human[human["object"] == obj].drop_duplicates("key")
            scored = set(h["mesh"])
            t_obj = table[table["object"] == obj]
            for m in self.metrics:
                t = t_obj[t_obj["metric"] == m].drop_duplicates("mesh").set_index("mesh")
                extra = [k for k in t.index if k not in scored]
                meshes = list(h["mesh"]) + extra
                keys = np.array(list(h["key"]) + extra)
                kinds = np.array(list(h["kind"].astype(str)) + list(t.loc[extra, "kind"]
                                                                     .astype(str)))
                levels = np.array(list(h["level"]) + list(t.loc[extra, "level"]), dtype=int)
                conditions = (np.array(list(h[CONDITION]) + [""] * len(extra))
                              if conditioned else None)
                value = t["value"].reindex(meshes).to_numpy(float)
                score = np.concatenate([h["miu"].to_numpy(float), np.full(len(extra), np.nan)])
                ok = np.isfinite(value) & np.isfinite(score)
                errors = t["error"] if len(t) else pd.Series(dtype=str)
                unavailable = ""
                if len(t) and not ok.any() and errors.str.startswith("unavailable").all():
                    unavailable = str(errors.iloc[0])
                na = errors.reindex(h["mesh"]).dropna()
                na = na[na.str.startswith(MEASURE_NA)]
                reason = str(na.iloc[0])[len(MEASURE_NA):].strip() if len(na) else ""
                cells[m, obj] = _Cell(goodness(value[ok], self.lower_is_better[m]), score[ok],
                                      kinds[ok], keys[ok], int((~ok).sum()), unavailable,
                                      int(len(na)), reason, levels[ok],
                                      None if conditions is None else conditions[ok])
        return cells

    # --------------------------------------------------------- point estimates and intervals

    def _boot(self, metric: str, obj: str, criterion: str) -> np.ndarray:
        key = (metric, obj, criterion)
        if key not in self._boot_cache:
            cell = self.cells[metric, obj]
            n = cell.x.size
            if n < MIN_MESHES or self.n_boot == 0:
                self._boot_cache[key] = np.full(self.n_boot, np.nan)
            else:
                idx = resample_indices(self.seed, obj, n, self.n_boot)
                boots = resampled(cell.x, cell.y, counts(idx, n))
                for name, values in boots.items():
                    self._boot_cache[metric, obj, name] = values
        return self._boot_cache[key]

    def point(self, cell: _Cell, criterion: str) -> tuple[float, str]:
        """(value, n/a reason or "") of one criterion on one (metric, object) cell; a cell
        correlated on part of its meshes (the metric is not defined for the others) adds that to
        the note."""
        value, note = self._point_value(cell, criterion)
        coverage = cell.coverage()
        return value, (f"{note}; {coverage}" if note and coverage else note or coverage)

    def _point_value(self, cell: _Cell, criterion: str) -> tuple[float, str]:
        if cell.undefined:
            return float("nan"), cell.undefined
        return point_value(cell.x, cell.y, criterion)

    def table(self, criteria=CRITERIA) -> pd.DataFrame:
        """The tidy table: one row per metric × (object | "average") × criterion."""
        rows = []
        for m in self.metrics:
            for criterion in criteria:
                per_object, boots = [], []
                for obj in self.objects:
                    cell = self.cells[m, obj]
                    value, note = self.point(cell, criterion)
                    lo = hi = float("nan")
                    if criterion in BOOTSTRAP_CRITERIA and not cell.undefined:
                        boot = self._boot(m, obj, criterion)
                        boots.append(np.nan_to_num(boot, nan=0.0))
                        if np.isfinite(boot).sum() >= max(1, self.n_boot // 2):
                            lo, hi = np.nanpercentile(boot, [2.5, 97.5])
                    na = int(not np.isfinite(value) and not cell.undefined)
                    per_object.append((value, cell, na))
                    rows.append([m, obj, criterion, value, cell.x.size, cell.n_missing, na,
                                 lo, hi, note])
                rows.append(self._average_row(m, criterion, per_object, boots))
        return pd.DataFrame(rows, columns=TIDY_COLUMNS)

    def _average_row(self, m, criterion, per_object, boots):
        n = sum(c.x.size for _, c, _ in per_object)
        n_missing = sum(c.n_missing for _, c, _ in per_object)
        n_na = sum(na for _, _, na in per_object)
        unavailable = [c.unavailable for _, c, _ in per_object if c.unavailable]
        undefined = [c.undefined for _, c, _ in per_object if c.undefined]
        if len(undefined) == len(per_object):
            return [m, "average", criterion, float("nan"), n, n_missing, 0, float("nan"),
                    float("nan"), undefined[0]]
        value = float(np.mean([v if np.isfinite(v) else 0.0 for v, _, _ in per_object]))
        notes = []
        if n_na:
            notes.append(f"{n_na} n/a counted as 0")
        if unavailable:
            notes.append(f"{len(unavailable)} objects unavailable, counted as 0")
        not_applicable = [c for _, c, _ in per_object if c.undefined and not c.unavailable]
        if not_applicable:
            notes.append(f"{len(not_applicable)} objects {NOT_APPLICABLE} "
                         f"({not_applicable[0].not_applicable}), counted as 0")
        partial = [c for _, c, _ in per_object if c.coverage()]
        if partial:
            total = sum(c.x.size + c.n_missing for c in partial)
            notes.append(f"defined on {sum(c.x.size for c in partial)} of {total} meshes of "
                         f"{len(partial)} objects ({sum(c.n_not_applicable for c in partial)} "
                         f"{NOT_APPLICABLE}: {partial[0].not_applicable})")
        lo = hi = float("nan")
        if boots and self.n_boot:
            avg = np.sum(boots, axis=0) / len(per_object)
            lo, hi = np.percentile(avg, [2.5, 97.5])
        return [m, "average", criterion, value, n, n_missing, n_na, lo, hi, "; ".join(notes)]

    # --------------------------------------------------------- paired test and breakdown

    def paired_test(self, a: str, b: str, criterion: str = "srocc") -> dict:
        """Does metric ``a`` beat ``b`` on the average ``criterion``? Paired bootstrap.

        Both metrics are scored on the same resamples of the meshes they share on each object.
        ``p_value`` is one-sided, (1 + #{resamples with diff ≤ 0}) / (1 + n_boot), for
        H0: a is not better than b.
        """
        diffs, observed = [], []
        for obj in self.objects:
            ca, cb = self.cells[a, obj], self.cells[b, obj]
            shared, ia, ib = np.intersect1d(ca.keys, cb.keys, return_indices=True)
            if ca.undefined or cb.undefined or shared.size < MIN_MESHES:
                raise ValueError(f"paired test {a} vs {b}: not comparable on object {obj!r}")
            (obs_a, boot_a), (obs_b, boot_b) = (self._paired_side(m, obj, shared, i, criterion)
                                                for m, i in ((a, ia), (b, ib)))
            observed.append(obs_a - obs_b)
            diffs.append(boot_a - boot_b)
        diff = np.mean(diffs, axis=0)
        lo, hi = np.percentile(diff, [2.5, 97.5])
        return {"a": a, "b": b, "criterion": criterion, "diff": float(np.mean(observed)),
                "ci_low": float(lo), "ci_high": float(hi),
                "p_value": float((1 + np.sum(diff <= 0)) / (1 + self.n_boot))}

    def _paired_side(self, metric: str, obj: str, shared: np.ndarray, index: np.ndarray,
                     criterion: str) -> tuple[float, np.ndarray]:
        """One metric's side of a paired test on one object: the criterion on the ``shared``
        meshes (at ``index`` in its cell) and on each resample of them, n/a counted as 0.
        Computed once per (metric, object, meshes) and reused by every pair it is in."""
        key = (metric, obj, criterion, shared.tobytes())
        if key not in self._paired_cache:
            cell, f = self.cells[metric, obj], ROWS[criterion]
            x, y = cell.x[index], cell.y[index]
            idx = resample_indices(self.seed, obj, shared.size, self.n_boot)
            self._paired_cache[key] = (float(np.nan_to_num(f(x[None], y[None])[0])),
                                       np.nan_to_num(resampled(x, y, counts(idx, x.size),
                                                               (criterion,))[criterion]))
        return self._paired_cache[key]

    def kind_breakdown(self) -> pd.DataFrame:
        """(metric, kind, criterion, value, n_objects, n_na): within-kind correlations, averaged."""
        rows = []
        for m in self.metrics:
            cells = [self.cells[m, o] for o in self.objects]
            if any(c.unavailable for c in cells):
                continue
            kinds = list(dict.fromkeys(k for c in cells for k in c.kinds))
            for kind in kinds:
                for criterion in BOOTSTRAP_CRITERIA:
                    values = []
                    for c in cells:
                        sel = c.kinds == kind
                        if sel.sum() < MIN_MESHES:
                            values.append(np.nan)
                            continue
                        values.append(ROWS[criterion](c.x[sel][None], c.y[sel][None])[0])
                    values = np.asarray(values, float)
                    rows.append([m, kind, criterion, float(np.nan_to_num(values).mean()),
                                 len(values), int(np.isnan(values).sum())])
        return pd.DataFrame(rows, columns=["metric", "kind", "criterion", "value", "n_objects",
                                           "n_na"])


def benchmark(measure_table: pd.DataFrame, human_scores: pd.DataFrame,
              lower_is_better: dict[str, bool] | None = None, *, n_boot: int = 1000,
              seed: int = 0) -> pd.DataFrame:
    """The tidy correlation table of every metric against the human scores, per object and on
    average over the objects (docs/tournament.md, From scores to the report).

    Parameters
    ----------
    measure_table : pandas.DataFrame
        Columns object, kind, level, metric, value (and error: measure's ``unavailable: ...``
        and ``n/a: ...`` cells), as ``measure`` writes it.
    human_scores : pandas.DataFrame
        Columns object, kind, level, miu (higher = better), as ``scores`` writes it.
    lower_is_better : dict, optional
        Metric → direction; default: the metric registry's.
    n_boot : int
        Bootstrap resamples of the meshes within each object, for the 95 % intervals (0: none).
    seed : int
        The resamples' seed (the same resamples for every metric).

    Returns
    -------
    pandas.DataFrame
        One row per metric × object (and ``average``) × criterion (plcc, srocc, krocc,
        plcc_logistic): value, n, n_missing, n_na, ci_low, ci_high, note; an undefined
        correlation is NaN with its reason in ``note``, and counts as 0 in the average.

    Raises
    ------
    ValueError
        A table without the columns it needs.

    Examples
    --------
    >>> import pandas as pd
    >>> from shape_grading.benchmark.correlation import benchmark
    >>> human = [4.5, 3.9, 3.1, 2.2, 1.4, 1.0]           # miu of six meshes, higher = better
    >>> chamfer = [0.001, 0.002, 0.004, 0.003, 0.009, 0.02]
    >>> meshes = {"object": "ball", "kind": "whiteNoise", "level": range(1, 7)}
    >>> measure = pd.DataFrame({**meshes, "metric": "chamfer", "value": chamfer})
    >>> scores = pd.DataFrame({**meshes, "miu": human})
    >>> table = benchmark(measure, scores, {"chamfer": True}, n_boot=200)
    >>> average = table[table.object == "average"].set_index("criterion")
    >>> average["value"].round(4).to_dict()
    {'plcc': 0.8167, 'srocc': 0.9429, 'krocc': 0.8667, 'plcc_logistic': 0.9484}
    >>> average.loc["srocc", ["ci_low", "ci_high"]].round(3).tolist()
    [0.515, 1.0]
    """
    return Benchmark(measure_table, human_scores, lower_is_better, n_boot=n_boot,
                     seed=seed).table()


def scored_objects(objects, human: pd.DataFrame, path, allow_missing: bool = False
                   ) -> tuple[list[str], list[str]]:
    """(scored, missing): which of ``objects`` the human scores cover.

    An object without scores would count as n/a = 0 in every average, so it is an error naming
    the objects unless ``allow_missing``, in which case averages are taken over the scored ones.
    """
    have = set(human["object"])
    scored = [o for o in objects if o in have]
    missing = [o for o in objects if o not in have]
    if missing and not allow_missing:
        raise ShapeGradingError(
            f"{path}: no human scores for object(s) {', '.join(missing)} (they would count as 0 "
            f"in every average); score them, or pass --allow-missing to average over the "
            f"{len(scored)} scored object(s)")
    return scored, missing
