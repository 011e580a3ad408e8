"""Pooled correlations: one correlation over all the stimuli of a group of rows, beside the
per-object ones (docs/human-rated-datasets.md (Pooled correlations)).

The mesh-quality literature reports, besides (or instead of) a correlation per source object,
the correlation over every stimulus of the dataset at once — with few stimuli per object (5 in
TSMD) a per-object SROCC is coarse. A pooled correlation also compares scores across objects,
so it asks more of a metric: its values must be on one scale for every object.

- A *group* (:class:`Group`) selects rows of the stimulus table (:func:`stimulus_table`: one
  row per metric and stimulus — and viewing condition, when the scores have them — with a value
  and a score): every stimulus (``all``), one kind, a named set of kinds (:class:`KindSet`), in
  one viewing condition or over all of them (:func:`table_groups`). The correlations of a
  metric in a group are taken over the group's rows of that metric, so a group can also leave a
  metric out of a kind; and a metric that is not applicable on every rated mesh of a kind
  (``n/a`` cells: DAME on simplified meshes) is n/a in every group that holds that kind.
- Criteria and their n/a rules are the per-object ones (:mod:`.correlation`): PLCC, SROCC,
  KROCC (tau-b) and PLCC after the VQEG logistic fit of the goodness to the scores.
- Bootstrap (95 % percentile interval over the resamples where the correlation is defined,
  when at least half are; ``plcc_logistic`` gets none, as per object), with one of two units:
  ``objects`` (default): the objects are resampled with replacement, each drawn object bringing
  all its rows of the group — the interval says how the pooled correlation would vary with
  another sample of source objects, which is what varies most between pooled correlations;
  ``stimuli``: the rows of each object are resampled among themselves (objects are strata and
  keep their counts; the per-object intervals' resamples). A resample is a weight per row (how
  many times it is drawn); PLCC and SROCC are weighted (ranks from counts of the original
  values, no sort per resample), Kendall's tau-b comes from counts and matrix products up to a
  thousand rows, above from scipy's O(n log n) algorithm on the resample written out.
"""
from __future__ import annotations

import warnings
import zlib
from dataclasses import dataclass
from typing import Callable

import numpy as np
import pandas as pd
from scipy.stats import kendalltau

from ..errors import ShapeGradingError
from ..outputs import REFERENCE_LEVEL
from .correlation import (BOOTSTRAP_CRITERIA, CRITERIA, MIN_MESHES, NA_CONSTANT, NA_FEW, NA_FIT,
                          NOT_APPLICABLE, ROWS, Benchmark, plcc_logistic, resample_indices)

COLUMNS = ["condition", "group", "metric", "criterion", "value", "n", "n_objects", "ci_low",
           "ci_high", "note"]
STIMULUS_COLUMNS = ["metric", "object", "kind", "level", "condition", "goodness", "human"]
ALL = "all"
UNITS = ("objects", "stimuli")      # what the pooled bootstrap resamples
CHUNK_ELEMENTS = 4_000_000    # resample weights scored at once (64 MB of float64 per array)
COUNTS_KENDALL_MAX = 1000     # rows up to which resampled_kendall is the faster (bench_pooled)


@dataclass(frozen=True)
class Group:
    """Stimuli pooled into one correlation per metric: ``name`` (as tables show it), ``select``,
    a function of the stimulus table giving a boolean mask over its rows, and the viewing
    ``condition`` it belongs to ("" without conditions, ``all`` for every condition pooled)."""

    name: str
    select: Callable[[pd.DataFrame], np.ndarray]
    condition: str = ""


@dataclass(frozen=True)
class KindSet:
    """A named set of kinds pooled as one group: ``kinds`` listed, or every kind but
    ``excluded`` (``noSimp=-Simp``)."""

    name: str
    kinds: tuple[str, ...] = ()
    excluded: tuple[str, ...] = ()

    @classmethod
    def parse(cls, text: str) -> "KindSet":
        """``NAME=KIND,KIND`` (those kinds) or ``NAME=-KIND,-KIND`` (every kind but those)."""
        name, eq, spec = text.partition("=")
        items = [k.strip() for k in spec.split(",") if k.strip()]
        if not eq or not name.strip() or not items:
            raise ShapeGradingError(f"--kind-set {text!r}: expected NAME=KIND,KIND or "
                                    "NAME=-KIND (every kind but KIND)")
        excluded = tuple(k[1:] for k in items if k.startswith("-"))
        kinds = tuple(k for k in items if not k.startswith("-"))
        if kinds and excluded:
            raise ShapeGradingError(f"--kind-set {text!r}: list kinds, or exclude them with "
                                    "'-', not both")
        return cls(name.strip(), kinds, excluded)

    def members(self, kinds: list[str]) -> list[str]:
        """The set's kinds among ``kinds`` (in their order); a ShapeGradingError naming a kind
        the scores do not have, or a name that is already a kind's."""
        unknown = [k for k in self.kinds + self.excluded if k not in kinds]
        if unknown or self.name in kinds or self.name == ALL:
            what = (f"no kind {', '.join(map(repr, unknown))}" if unknown else
                    f"{self.name!r} already names a group")
            raise ShapeGradingError(f"--kind-set {self.name}: {what} (the kinds: "
                                    f"{', '.join(kinds)})")
        return [k for k in kinds if (k in self.kinds if self.kinds else k not in self.excluded)]


def stimulus_table(bench: Benchmark) -> pd.DataFrame:
    """One row per metric and stimulus (and condition) that has both a value and a human score:
    metric, object, kind, level, condition ("" without conditions), goodness (the signed metric
    value, higher = better) and human (miu); in the benchmark's metric and object order.
    Metrics unavailable on an object contribute nothing."""
    parts = []
    for (metric, obj), cell in bench.cells.items():
        if cell.unavailable or not cell.x.size:
            continue
        conditions = cell.conditions if cell.conditions is not None else ""
        parts.append(pd.DataFrame({"metric": metric, "object": obj, "kind": cell.kinds,
                                   "level": cell.levels, "condition": conditions,
                                   "goodness": cell.x, "human": cell.y}))
    if not parts:
        return pd.DataFrame(columns=STIMULUS_COLUMNS)
    return pd.concat(parts, ignore_index=True)[STIMULUS_COLUMNS]


def rated_kinds(stimuli: pd.DataFrame, order: list[str] | None = None) -> list[str]:
    """The kinds of the rated meshes, in ``order`` (e.g. the dataset's) or else in table order
    (a kind of reference stimuli only, such as a hidden reference's ``Ref``, is none)."""
    present = list(dict.fromkeys(stimuli.loc[stimuli["level"] != REFERENCE_LEVEL, "kind"]))
    return [k for k in order if k in set(present)] if order is not None else present


def kind_groups(stimuli: pd.DataFrame, kind_sets: tuple[KindSet, ...] = (),
                order: list[str] | None = None) -> list[Group]:
    """``all``, then one group per distortion kind (in ``order``, else table order) when there
    are several, then each named set of kinds."""
    groups = [Group(ALL, lambda t: np.ones(len(t), bool))]
    kinds = rated_kinds(stimuli, order)
    if len(kinds) > 1:
        groups += [Group(kind, lambda t, k=kind: (t["kind"] == k).to_numpy()) for kind in kinds]
    for chosen in kind_sets:
        members = chosen.members(kinds)
        groups.append(Group(chosen.name, lambda t, ks=tuple(members):
                            t["kind"].isin(ks).to_numpy()))
    return groups


def table_groups(stimuli: pd.DataFrame, kind_sets: tuple[KindSet, ...] = (),
                 order: list[str] | None = None) -> list[Group]:
    """The groups of a published table: :func:`kind_groups` in each viewing condition and over
    all conditions (``all``) when the scores have several; the kind groups alone without."""
    kinds = kind_groups(stimuli, kind_sets, order)
    conditions = [c for c in dict.fromkeys(stimuli["condition"]) if c != ""]
    if not conditions:
        return kinds
    scopes = conditions + ([ALL] if len(conditions) > 1 else [])
    return [Group(g.name, lambda t, g=g, c=c: g.select(t) & (
        np.ones(len(t), bool) if c == ALL else (t["condition"] == c).to_numpy()), c)
        for c in scopes for g in kinds]


def headline(tidy: pd.DataFrame) -> pd.DataFrame:
    """The rows of the scope a report leads with: over all conditions (``all``) when there are
    several, else its one condition (or none)."""
    conditions = list(dict.fromkeys(tidy["condition"]))
    return tidy[tidy["condition"] == (ALL if ALL in conditions else conditions[0])] \
        if conditions else tidy


def not_applicable_kinds(measure: pd.DataFrame) -> dict[str, dict[str, str]]:
    """metric → kind → reason, for the kinds on whose every rated mesh (level above 0) a
    metric is not applicable (measure's ``n/a: …`` cells on every object)."""
    rated = measure[measure["level"] != REFERENCE_LEVEL]
    out: dict[str, dict[str, str]] = {}
    for (metric, kind), part in rated.groupby(["metric", "kind"], sort=False):
        errors = part["error"].astype(str)
        if len(part) and errors.str.startswith("n/a").all():
            out.setdefault(metric, {})[kind] = errors.iloc[0][len("n/a:"):].strip()
    return out


def _point(x: np.ndarray, y: np.ndarray, criterion: str) -> tuple[float, str]:
    if x.size < MIN_MESHES:
        return float("nan"), NA_FEW
    if criterion == "plcc_logistic":
        value = plcc_logistic(x, y)
        constant = np.ptp(x) == 0 or np.ptp(y) == 0
        return value, ("" if np.isfinite(value) else NA_CONSTANT if constant else NA_FIT)
    value = float(ROWS[criterion](x[None], y[None])[0])
    return value, ("" if np.isfinite(value) else NA_CONSTANT)


# ---------------------------------------------------------------- resamples as weights

def stratified_indices(objects: np.ndarray, n_boot: int, seed: int) -> np.ndarray:
    """(n_boot, n) indices into rows grouped by ``objects``: each object's rows resampled with
    replacement among themselves (:func:`.correlation.resample_indices`, seeded by seed, object
    and count)."""
    parts = []
    for obj in dict.fromkeys(objects):
        rows = np.flatnonzero(objects == obj)
        parts.append(rows[resample_indices(seed, str(obj), rows.size, n_boot)])
    return np.concatenate(parts, axis=1)


def counts(idx: np.ndarray, n: int) -> np.ndarray:
    """(b, n) weights: how many times each of ``n`` rows is in each row of ``idx``."""
    b = idx.shape[0]
    return np.bincount((idx + n * np.arange(b)[:, None]).ravel(),
                       minlength=b * n).reshape(b, n).astype(float)


def object_weights(objects: np.ndarray, n_boot: int, seed: int) -> np.ndarray:
    """(n_boot, n) weights of a resample of the objects: k objects drawn with replacement
    (seeded by seed and k), each row weighted by how many times its object was drawn."""
    order = {o: i for i, o in enumerate(dict.fromkeys(objects))}   # table order
    codes = np.array([order[o] for o in objects], dtype=int)
    k = len(order)
    rng = np.random.default_rng([seed, zlib.crc32(b"objects"), k])
    drawn = counts(rng.integers(0, k, size=(n_boot, k)), k)
    return drawn[:, codes]


def resample_weights(objects: np.ndarray, n_boot: int, seed: int, unit: str) -> np.ndarray:
    """(n_boot, n) weights of the bootstrap resamples of rows grouped by ``objects``, resampling
    the ``unit`` (``objects`` or ``stimuli`` within objects, :data:`UNITS`)."""
    if unit == "objects":
        return object_weights(objects, n_boot, seed)
    if unit == "stimuli":
        return counts(stratified_indices(objects, n_boot, seed), objects.size)
    raise ShapeGradingError(f"pooled bootstrap unit {unit!r}: one of {', '.join(UNITS)}")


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


def _boot(x: np.ndarray, y: np.ndarray, objects: np.ndarray, n_boot: int, seed: int,
          unit: str) -> dict[str, np.ndarray]:
    """criterion → the correlation on each resample (NaN where undefined)."""
    out = {c: np.empty(n_boot) for c in BOOTSTRAP_CRITERIA}
    weights = resample_weights(objects, n_boot, seed, unit)
    step = max(1, CHUNK_ELEMENTS // max(1, x.size))
    for start in range(0, n_boot, step):
        w = weights[start:start + step]
        chunk = slice(start, start + step)
        constant = _constant(np.broadcast_to(x, w.shape), w) | _constant(
            np.broadcast_to(y, w.shape), w)
        out["plcc"][chunk] = weighted_pearson(x, y, w, constant)
        out["srocc"][chunk] = weighted_pearson(resampled_ranks(x, w), resampled_ranks(y, w), w,
                                               constant)
        out["krocc"][chunk] = (resampled_kendall(x, y, w) if x.size <= COUNTS_KENDALL_MAX
                               else _kendall_written_out(x, y, w))
    return out


# ---------------------------------------------------------------- the table

def _left_out(group_kinds: set[str], metric: str, not_applicable: dict) -> str:
    """The note of a metric not applicable on a kind of the group, "" when none is."""
    kinds = {k: r for k, r in not_applicable.get(metric, {}).items() if k in group_kinds}
    if not kinds:
        return ""
    reason = next(iter(kinds.values()))
    return f"{NOT_APPLICABLE} on {', '.join(kinds)}" + (f": {reason}" if reason else "")


def pooled(stimuli: pd.DataFrame, groups: list[Group], *, n_boot: int = 1000,
           seed: int = 0, unit: str = "objects",
           not_applicable: dict[str, dict[str, str]] | None = None) -> pd.DataFrame:
    """The tidy pooled table: one row per group × metric × criterion (:data:`COLUMNS`).

    Parameters
    ----------
    stimuli : DataFrame
        :func:`stimulus_table` (or any table with its columns).
    groups : list of Group
        The groups, in the order the tables show them.
    n_boot, seed : int
        Bootstrap resamples (0: no intervals) and their seed.
    unit : str
        What the bootstrap resamples: ``objects`` or ``stimuli`` within objects.
    not_applicable : dict, optional
        metric → kind → reason (:func:`not_applicable_kinds`): the metric is n/a in every group
        that holds such a kind.

    Returns
    -------
    DataFrame
        ``value`` NaN with the reason in ``note`` where a correlation is undefined; ``n`` the
        stimuli pooled, ``n_objects`` their objects; ``ci_low``/``ci_high`` the 95 % bootstrap
        interval (NaN for ``plcc_logistic`` and without bootstrap).
    """
    if unit not in UNITS:
        raise ShapeGradingError(f"pooled bootstrap unit {unit!r}: one of {', '.join(UNITS)}")
    rows = []
    metrics = list(dict.fromkeys(stimuli["metric"]))
    for group in groups:
        chosen = stimuli[np.asarray(group.select(stimuli), bool)]
        group_kinds = set(chosen.loc[chosen["level"] != REFERENCE_LEVEL, "kind"])
        for metric in metrics:
            part = chosen[chosen["metric"] == metric]
            left_out = _left_out(group_kinds, metric, not_applicable or {})
            if part.empty and not left_out:
                continue
            x, y = part["goodness"].to_numpy(float), part["human"].to_numpy(float)
            objects = part["object"].to_numpy()
            boots = (_boot(x, y, objects, n_boot, seed, unit)
                     if n_boot and x.size >= MIN_MESHES and not left_out else {})
            for criterion in CRITERIA:
                value, note = (float("nan"), left_out) if left_out else _point(x, y, criterion)
                lo = hi = float("nan")
                boot = boots.get(criterion)
                if boot is not None and np.isfinite(boot).sum() >= max(1, n_boot // 2):
                    lo, hi = np.nanpercentile(boot, [2.5, 97.5])
                rows.append([group.condition, group.name, metric, criterion, value,
                             int(x.size), int(len(set(objects))), float(lo), float(hi), note])
    return pd.DataFrame(rows, columns=COLUMNS)
