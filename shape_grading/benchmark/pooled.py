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
  many times it is drawn), scored by :func:`.correlation.resampled`.
"""
from __future__ import annotations

import zlib
from dataclasses import dataclass
from typing import Callable

import numpy as np
import pandas as pd
from ..errors import ShapeGradingError
from ..outputs import REFERENCE_LEVEL
from .correlation import (CRITERIA, MIN_MESHES, NOT_APPLICABLE, Benchmark, counts, point_value,
                          resample_indices, resampled)

COLUMNS = ["condition", "group", "metric", "criterion", "value", "n", "n_objects", "ci_low",
           "ci_high", "note"]
STIMULUS_COLUMNS = ["metric", "object", "kind", "level", "condition", "goodness", "human"]
ALL = "all"
UNITS = ("objects", "stimuli")      # what the pooled bootstrap resamples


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
    """One row per metric and stimulus (and condition) that has both a value and a human score.

    Parameters
    ----------
    bench : Benchmark
        The per-object benchmark (``shape_grading.benchmark.correlation.Benchmark``) of the
        measure table and the human scores.

    Returns
    -------
    pandas.DataFrame
        Columns metric, object, kind, level, condition ("" without conditions), goodness (the
        signed metric value, higher = better) and human (miu), in the benchmark's metric and
        object order. Metrics unavailable on an object contribute nothing.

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
        metric object        kind  level condition  goodness  human
    0  chamfer   ball  whiteNoise      1              -0.001    4.6
    1  chamfer   ball  whiteNoise      2              -0.003    3.2
    2  chamfer   ball  smoothness      1              -0.002    4.1
    """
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
    """The groups: ``all``, then one group per distortion kind (in ``order``, else table order)
    when there are several, then each named set of kinds.

    Parameters
    ----------
    stimuli : pandas.DataFrame
        A ``stimulus_table``.
    kind_sets : tuple of KindSet, optional
        Named sets of kinds (``report --kind-set``), each a group after the kinds.
    order : list of str, optional
        The kinds' order (e.g. the dataset's); kinds of reference stimuli only are none.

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


def _boot(x: np.ndarray, y: np.ndarray, objects: np.ndarray, n_boot: int, seed: int,
          unit: str) -> dict[str, np.ndarray]:
    """criterion → the correlation on each resample (NaN where undefined)."""
    return resampled(x, y, resample_weights(objects, n_boot, seed, unit))


# ---------------------------------------------------------------- the table

def _left_out(group_kinds: set[str], metric: str, not_applicable: dict) -> str:
    """The note of a metric not applicable on a kind of the group, "" when none is."""
    kinds = {k: r for k, r in not_applicable.get(metric, {}).items() if k in group_kinds}
    if not kinds:
        return ""
    reason = next(iter(kinds.values()))
    return f"{NOT_APPLICABLE} on {', '.join(kinds)}" + (f": {reason}" if reason else "")


def pooled(stimuli: pd.DataFrame, groups: list[Group], *, n_boot: int = 1000,
           seed: int = 0, unit: str = "stimuli",
           not_applicable: dict[str, dict[str, str]] | None = None) -> pd.DataFrame:
    """The tidy pooled table: one row per group × metric × criterion (``COLUMNS``).

    Parameters
    ----------
    stimuli : DataFrame
        ``stimulus_table`` (or any table with its columns).
    groups : list of Group
        The groups, in the order the tables show them.
    n_boot, seed : int
        Bootstrap resamples (0: no intervals) and their seed.
    unit : str
        What the bootstrap resamples: ``objects`` or ``stimuli`` within objects.
    not_applicable : dict, optional
        metric → kind → reason (``not_applicable_kinds``): the metric is n/a in every group
        that holds such a kind.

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
                value, note = (float("nan"), left_out) if left_out else point_value(x, y, criterion)
                lo = hi = float("nan")
                boot = boots.get(criterion)
                if boot is not None and np.isfinite(boot).sum() >= max(1, n_boot // 2):
                    lo, hi = np.nanpercentile(boot, [2.5, 97.5])
                rows.append([group.condition, group.name, metric, criterion, value,
                             int(x.size), int(len(set(objects))), float(lo), float(hi), note])
    return pd.DataFrame(rows, columns=COLUMNS)
