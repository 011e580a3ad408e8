"""Pooled correlations: one correlation over all the stimuli of a group of rows, beside the
per-object ones (docs/human-rated-datasets.md (Pooled correlations)).

The mesh-quality literature reports, besides (or instead of) a correlation per source object,
the correlation over every stimulus of the dataset at once — with few stimuli per object (5 in
TSMD) a per-object SROCC is coarse. A pooled correlation also compares scores across objects,
so it asks more of a metric: its values must be on one scale for every object.

- A *group* (:class:`Group`) selects rows of the stimulus table (:func:`stimulus_table`: one
  row per metric and stimulus with a value and a score): every stimulus (``all``), one kind, a
  named set of kinds, one viewing condition, … The correlations of a metric in a group are taken
  over the group's rows of that metric, so a group can also leave a metric out of a kind.
- Criteria and their n/a rules are the per-object ones (:mod:`.correlation`): PLCC, SROCC,
  KROCC (tau-b) and PLCC after the VQEG logistic fit of the goodness to the scores.
- Bootstrap: the stimuli of each object are resampled with replacement (objects are strata, so
  every resample keeps each object's count), the same per-object resamples as the per-object
  intervals (seeded by seed, object and count); 95 % percentile interval over the resamples
  where the correlation is defined, when at least half are. ``plcc_logistic`` gets no interval,
  as per object. Resamples are scored many at once, in chunks of bounded memory; their ranks
  come from counts of the original values (no sort per resample), Kendall's tau-b from counts
  and matrix products up to a thousand stimuli, above from scipy's O(n log n) algorithm.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import pandas as pd

from .correlation import (BOOTSTRAP_CRITERIA, CRITERIA, MIN_MESHES, NA_CONSTANT, NA_FEW, NA_FIT,
                          ROWS, Benchmark, kendall_rows, pearson_rows, plcc_logistic,
                          resample_indices)

COLUMNS = ["group", "metric", "criterion", "value", "n", "n_objects", "ci_low", "ci_high",
           "note"]
STIMULUS_COLUMNS = ["metric", "object", "kind", "level", "goodness", "human"]
ALL = "all"
CHUNK_ELEMENTS = 4_000_000    # resample values scored at once (x and y: 64 MB in float64)
COUNTS_KENDALL_MAX = 1000     # stimuli up to which resampled_kendall is the faster (bench_pooled)


@dataclass(frozen=True)
class Group:
    """Stimuli pooled into one correlation per metric: ``name`` (as tables show it) and
    ``select``, a function of the stimulus table giving a boolean mask over its rows."""

    name: str
    select: Callable[[pd.DataFrame], np.ndarray]


def stimulus_table(bench: Benchmark) -> pd.DataFrame:
    """One row per metric and stimulus that has both a value and a human score.

    Parameters
    ----------
    bench : Benchmark
        The per-object benchmark (``shape_grading.benchmark.correlation.Benchmark``) of the
        measure table and the human scores.

    Returns
    -------
    pandas.DataFrame
        Columns metric, object, kind, level, goodness (the signed metric value, higher =
        better) and human (miu), in the benchmark's metric and object order. Metrics
        unavailable on an object contribute nothing.

    Examples
    --------
    >>> import pandas as pd
    >>> from shape_grading.benchmark.correlation import Benchmark
    >>> from shape_grading.benchmark.pooled import kind_groups, pooled, stimulus_table
    >>> rows = [("ball", "whiteNoise", 1, 0.001, 4.6), ("ball", "whiteNoise", 2, 0.003, 3.2),
    ...         ("ball", "smoothness", 1, 0.002, 4.1), ("ball", "smoothness", 2, 0.008, 1.9),
    ...         ("box", "whiteNoise", 1, 0.002, 4.4), ("box", "whiteNoise", 2, 0.006, 2.8),
    ...         ("box", "smoothness", 1, 0.001, 4.0), ("box", "smoothness", 2, 0.004, 2.5)]
    >>> meshes = pd.DataFrame(rows, columns=["object", "kind", "level", "value", "miu"])
    >>> bench = Benchmark(meshes.assign(metric="chamfer"), meshes, {"chamfer": True}, n_boot=0)
    >>> stimulus_table(bench).head(3)
        metric object        kind  level  goodness  human
    0  chamfer   ball  whiteNoise      1    -0.001    4.6
    1  chamfer   ball  whiteNoise      2    -0.003    3.2
    2  chamfer   ball  smoothness      1    -0.002    4.1
    """
    parts = []
    for (metric, obj), cell in bench.cells.items():
        if cell.unavailable or not cell.x.size:
            continue
        levels = [int(k.rsplit("_", 1)[1]) for k in cell.keys]
        parts.append(pd.DataFrame({"metric": metric, "object": obj, "kind": cell.kinds,
                                   "level": levels, "goodness": cell.x, "human": cell.y}))
    if not parts:
        return pd.DataFrame(columns=STIMULUS_COLUMNS)
    return pd.concat(parts, ignore_index=True)[STIMULUS_COLUMNS]


def kind_groups(stimuli: pd.DataFrame) -> list[Group]:
    """The default groups: ``all``, then one group per distortion kind (in table order) when
    there are several.

    Parameters
    ----------
    stimuli : pandas.DataFrame
        A ``stimulus_table``.

    Returns
    -------
    list of Group
        Each with its ``name`` and ``select`` (the stimulus table → a boolean mask of its rows).

    Examples
    --------
    >>> import pandas as pd
    >>> from shape_grading.benchmark.correlation import Benchmark
    >>> from shape_grading.benchmark.pooled import kind_groups, pooled, stimulus_table
    >>> rows = [("ball", "whiteNoise", 1, 0.001, 4.6), ("ball", "whiteNoise", 2, 0.003, 3.2),
    ...         ("ball", "smoothness", 1, 0.002, 4.1), ("ball", "smoothness", 2, 0.008, 1.9),
    ...         ("box", "whiteNoise", 1, 0.002, 4.4), ("box", "whiteNoise", 2, 0.006, 2.8),
    ...         ("box", "smoothness", 1, 0.001, 4.0), ("box", "smoothness", 2, 0.004, 2.5)]
    >>> meshes = pd.DataFrame(rows, columns=["object", "kind", "level", "value", "miu"])
    >>> bench = Benchmark(meshes.assign(metric="chamfer"), meshes, {"chamfer": True}, n_boot=0)
    >>> [group.name for group in kind_groups(stimulus_table(bench))]
    ['all', 'whiteNoise', 'smoothness']
    """
    groups = [Group(ALL, lambda t: np.ones(len(t), bool))]
    kinds = list(dict.fromkeys(stimuli["kind"]))
    if len(kinds) > 1:
        groups += [Group(kind, lambda t, k=kind: (t["kind"] == k).to_numpy()) for kind in kinds]
    return groups


def _point(x: np.ndarray, y: np.ndarray, criterion: str) -> tuple[float, str]:
    if x.size < MIN_MESHES:
        return float("nan"), NA_FEW
    if criterion == "plcc_logistic":
        value = plcc_logistic(x, y)
        constant = np.ptp(x) == 0 or np.ptp(y) == 0
        return value, ("" if np.isfinite(value) else NA_CONSTANT if constant else NA_FIT)
    value = float(ROWS[criterion](x[None], y[None])[0])
    return value, ("" if np.isfinite(value) else NA_CONSTANT)


def stratified_indices(objects: np.ndarray, n_boot: int, seed: int) -> np.ndarray:
    """(n_boot, n) indices into rows grouped by ``objects``: each object's rows resampled with
    replacement among themselves (:func:`.correlation.resample_indices`, seeded by seed, object
    and count)."""
    parts = []
    for obj in dict.fromkeys(objects):
        rows = np.flatnonzero(objects == obj)
        parts.append(rows[resample_indices(seed, str(obj), rows.size, n_boot)])
    return np.concatenate(parts, axis=1)


def resampled_ranks(values: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """The average ranks (1-based, ties share their mean rank, as ``scipy.stats.rankdata``)
    of ``values[idx]`` within each row of ``idx``, from counts: O(n) per row, no sort."""
    unique, codes = np.unique(values, return_inverse=True)
    m = unique.size
    b = idx.shape[0]
    code = codes.reshape(-1)[idx]
    counts = np.bincount((code + m * np.arange(b)[:, None]).ravel(),
                         minlength=b * m).reshape(b, m)
    average = (np.cumsum(counts, axis=1) - counts) + (counts + 1) / 2.0
    return np.take_along_axis(average, code, axis=1)


def resampled_kendall(x: np.ndarray, y: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Kendall's tau-b of ``(x[idx], y[idx])`` for each row of ``idx``, from the counts ``w``
    of each stimulus in the resample: w·S·w / √(w·Ax·w · w·Ay·w) with S = sign(Δx)·sign(Δy),
    Ax = |sign(Δx)|, Ay = |sign(Δy)| over the stimulus pairs (copies of one stimulus are tied
    in both). Matrix products instead of n² pair signs per resample; NaN where constant."""
    n, b = x.size, idx.shape[0]
    w = np.bincount((idx + n * np.arange(b)[:, None]).ravel(),
                    minlength=b * n).reshape(b, n).astype(float)
    sx, sy = np.sign(x[:, None] - x[None, :]), np.sign(y[:, None] - y[None, :])
    num, dx, dy = (((w @ m) * w).sum(axis=1) for m in (sx * sy, np.abs(sx), np.abs(sy)))
    with np.errstate(invalid="ignore", divide="ignore"):
        tau = num / np.sqrt(dx * dy)
    tau[(dx == 0) | (dy == 0)] = np.nan
    return np.clip(tau, -1.0, 1.0)


def _boot(x: np.ndarray, y: np.ndarray, objects: np.ndarray, n_boot: int, seed: int
          ) -> dict[str, np.ndarray]:
    """criterion → the correlation on each resample (NaN where undefined). SROCC is the PLCC
    of the resamples' ranks, which come from counts (:func:`resampled_ranks`); KROCC comes from
    counts too up to ``COUNTS_KENDALL_MAX`` stimuli (:func:`resampled_kendall`), above from
    scipy's O(n log n) tau-b per resample (:func:`.correlation.kendall_rows`)."""
    out = {c: np.empty(n_boot) for c in BOOTSTRAP_CRITERIA}
    idx = stratified_indices(objects, n_boot, seed)
    step = max(1, CHUNK_ELEMENTS // max(1, x.size))
    for start in range(0, n_boot, step):
        rows = idx[start:start + step]
        xs, ys = x[rows], y[rows]
        chunk = slice(start, start + step)
        out["plcc"][chunk] = pearson_rows(xs, ys)
        out["srocc"][chunk] = pearson_rows(resampled_ranks(x, rows), resampled_ranks(y, rows))
        out["krocc"][chunk] = (resampled_kendall(x, y, rows) if x.size <= COUNTS_KENDALL_MAX
                               else kendall_rows(xs, ys))
    return out


def pooled(stimuli: pd.DataFrame, groups: list[Group], *, n_boot: int = 1000,
           seed: int = 0) -> pd.DataFrame:
    """The tidy pooled table: one row per group × metric × criterion (``COLUMNS``).

    Parameters
    ----------
    stimuli : DataFrame
        ``stimulus_table`` (or any table with its columns).
    groups : list of Group
        The groups, in the order the tables show them.
    n_boot, seed : int
        Bootstrap resamples (0: no intervals) and their seed.

    Returns
    -------
    DataFrame
        ``value`` NaN with the reason in ``note`` where a correlation is undefined; ``n`` the
        stimuli pooled, ``n_objects`` their objects; ``ci_low``/``ci_high`` the 95 % bootstrap
        interval (NaN for ``plcc_logistic`` and without bootstrap).

    Examples
    --------
    >>> import pandas as pd
    >>> from shape_grading.benchmark.correlation import Benchmark
    >>> from shape_grading.benchmark.pooled import kind_groups, pooled, stimulus_table
    >>> rows = [("ball", "whiteNoise", 1, 0.001, 4.6), ("ball", "whiteNoise", 2, 0.003, 3.2),
    ...         ("ball", "smoothness", 1, 0.002, 4.1), ("ball", "smoothness", 2, 0.008, 1.9),
    ...         ("box", "whiteNoise", 1, 0.002, 4.4), ("box", "whiteNoise", 2, 0.006, 2.8),
    ...         ("box", "smoothness", 1, 0.001, 4.0), ("box", "smoothness", 2, 0.004, 2.5)]
    >>> meshes = pd.DataFrame(rows, columns=["object", "kind", "level", "value", "miu"])
    >>> bench = Benchmark(meshes.assign(metric="chamfer"), meshes, {"chamfer": True}, n_boot=0)
    >>> stimuli = stimulus_table(bench)
    >>> table = pooled(stimuli, kind_groups(stimuli), n_boot=200, seed=0)
    >>> srocc = table[table.criterion == "srocc"].set_index("group")
    >>> srocc[["value", "n", "n_objects"]].round(4).to_dict("index")["all"]
    {'value': 0.8675, 'n': 8, 'n_objects': 2}
    >>> srocc.loc["all", ["ci_low", "ci_high"]].round(3).tolist()
    [0.287, 1.0]
    """
    rows = []
    metrics = list(dict.fromkeys(stimuli["metric"]))
    for group in groups:
        chosen = stimuli[np.asarray(group.select(stimuli), bool)]
        for metric in metrics:
            part = chosen[chosen["metric"] == metric]
            if part.empty:
                continue
            x, y = part["goodness"].to_numpy(float), part["human"].to_numpy(float)
            objects = part["object"].to_numpy()
            boots = (_boot(x, y, objects, n_boot, seed)
                     if n_boot and x.size >= MIN_MESHES else {})
            for criterion in CRITERIA:
                value, note = _point(x, y, criterion)
                lo = hi = float("nan")
                boot = boots.get(criterion)
                if boot is not None and np.isfinite(boot).sum() >= max(1, n_boot // 2):
                    lo, hi = np.nanpercentile(boot, [2.5, 97.5])
                rows.append([group.name, metric, criterion, value, int(x.size),
                             int(len(set(objects))), float(lo), float(hi), note])
    return pd.DataFrame(rows, columns=COLUMNS)
