"""``shape-grading check-metric NAME``: the properties a metric should have, checked on a dataset
(by default the quick profile's, built into ``out/quick/dataset`` when absent).

Each property gives a row of a table (docs/your-metric.md):

- **best on itself** (required): each reference against a copy of itself gives the metric's
  declared best value (``Metric.best_value``), within its tolerance;
- **a number on every pair** (required): a finite value on every distorted mesh, or the metric's
  own n/a reason (``MetricNotApplicable``); a metric that cannot run here
  (``MetricUnavailable``) is reported as unavailable and checked no further;
- **same value twice** (required): one mesh of each kind, computed again in a new worker process
  with this process's thread settings (so that no cache of this one answers), gives the same
  value exactly;
- **vertex and face order**, **rigid motion** (required where the metric declares itself
  invariant, else shown for information): the same meshes with their vertex and face order
  permuted (one permutation for both meshes when they share their connectivity), and both moved
  by one rotation and translation, give the same value within the declared relative tolerance;
- **direction** (a warning, never a failure): per distortion kind, the Spearman correlation of the
  metric's badness with the level, averaged over objects; the declared ``lower_is_better`` looks
  reversed when the average over kinds is negative;
- **seconds per pair**: median and largest over every pair.

Exit status 1 when a required property fails, else 0 (2 for bad input).
"""
from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh
from scipy.stats import spearmanr
from tqdm import tqdm

import metrics

from ..dataset.build import build_dataset
from ..dataset.reader import Dataset
from ..errors import ShapeGradingError
from ..executors import fresh_processes
from ..meshio import load_mesh
from .metric_calls import (DEFAULT_SAMPLES, DEFAULT_SEED, add_plugin_argument, failure_text,
                           load_plugins, metric_options)

DEFAULT_DATASET = Path("out", "quick", "dataset")   # where ``run --profile quick`` builds it
PERMUTATION_SEED = 7
ABS_TOLERANCE = 1e-12   # values this close are the same whatever their size
# the rigid motion: a rotation of 0.7 rad about (1, 2, 3), then a shift by 0.3 of the bbox diagonal
ROTATION_AXIS, ROTATION_ANGLE, SHIFT = (1.0, 2.0, 3.0), 0.7, (0.3, -0.2, 0.1)


@dataclass
class Row:
    """One property: ``status`` is pass, FAIL, warning, info, not declared, or n/a."""
    name: str
    status: str
    detail: str
    required: bool = True


@dataclass
class Check:
    """The outcome of :func:`check_metric`: the property rows and the per-kind direction."""
    metric: str
    dataset: Path
    pairs: int
    rows: list[Row] = field(default_factory=list)
    kinds: dict = field(default_factory=dict)   # kind -> mean Spearman of badness with level

    @property
    def failed(self) -> list[Row]:
        """The required properties that failed."""
        return [r for r in self.rows if r.required and r.status == "FAIL"]

    def table(self) -> str:
        """The table as Markdown, then the direction per kind."""
        m = metrics.get(self.metric)
        origin = f"external: {m.source.label()}" if m.external else "built-in"
        lines = [f"check-metric {self.metric} ({'lower' if m.lower_is_better else 'higher'} "
                 f"is better, {origin}) on {self.dataset}: {self.pairs} pairs", "",
                 "| property | result | detail |", "|---|---|---|"]
        lines += [f"| {r.name} | {r.status} | {r.detail} |" for r in self.rows]
        if self.kinds:
            lines += ["", "| kind | Spearman of badness with level |", "|---|---|"]
            lines += [f"| {k} | {_number(v)} |" for k, v in self.kinds.items()]
        return "\n".join(lines)


def _number(value) -> str:
    return "n/a" if value is None or not math.isfinite(value) else f"{value:+.3f}"


def permuted(mesh: trimesh.Trimesh, vertex_order, face_order) -> trimesh.Trimesh:
    """``mesh`` with its vertices in ``vertex_order`` and its faces in ``face_order``."""
    inverse = np.empty_like(vertex_order)
    inverse[vertex_order] = np.arange(len(vertex_order))
    faces = inverse[np.asarray(mesh.faces)][face_order]
    return trimesh.Trimesh(np.asarray(mesh.vertices)[vertex_order], faces, process=False)


def permuted_pair(test, reference, seed: int = PERMUTATION_SEED):
    """Both meshes reordered: one permutation for both when they share their connectivity."""
    rng = np.random.default_rng(seed)
    orders = {}
    for label, mesh in (("test", test), ("reference", reference)):
        orders[label] = (rng.permutation(len(mesh.vertices)), rng.permutation(len(mesh.faces)))
    if len(test.vertices) == len(reference.vertices) and np.array_equal(test.faces,
                                                                         reference.faces):
        orders["test"] = orders["reference"]
    return permuted(test, *orders["test"]), permuted(reference, *orders["reference"])


def moved_pair(test, reference):
    """Both meshes rotated by ROTATION_ANGLE about ROTATION_AXIS and shifted by SHIFT times the
    reference's bounding-box diagonal."""
    diagonal = float(np.linalg.norm(np.ptp(np.asarray(reference.vertices), axis=0)))
    motion = trimesh.transformations.rotation_matrix(ROTATION_ANGLE, ROTATION_AXIS)
    motion[:3, 3] = np.asarray(SHIFT) * diagonal
    out = []
    for mesh in (test, reference):
        v = np.asarray(mesh.vertices) @ motion[:3, :3].T + motion[:3, 3]
        out.append(trimesh.Trimesh(v, np.asarray(mesh.faces), process=False))
    return tuple(out)


def relative_change(a: float, b: float) -> float:
    """|a − b| relative to the larger magnitude (0 for equal values, infinite ones included)."""
    if a == b or abs(a - b) <= ABS_TOLERANCE:
        return 0.0
    if not (math.isfinite(a) and math.isfinite(b)):
        return math.inf
    return abs(a - b) / max(abs(a), abs(b))


def evaluate(name: str, test, reference, options: dict) -> tuple[float | None, str, float]:
    """(value or None, error text or "", seconds) of one call."""
    start = time.perf_counter()
    try:
        value, error = metrics.get(name)(test, reference, **options), ""
    except Exception as exc:
        value, error = None, failure_text(exc)
    return value, error, time.perf_counter() - start


def values_in_new_process(plugins, name: str, options: dict, pairs: list) -> list:
    """Worker task: the values of ``pairs`` ((test path, reference path)) in this process."""
    metrics.restore(plugins)
    return [evaluate(name, load_mesh(t), load_mesh(r), options)[:2] for t, r in pairs]


def quick_dataset(folder: Path = DEFAULT_DATASET) -> Path:
    """The quick profile's dataset in ``folder``, built there first when absent."""
    if not (folder / "dataset.json").is_file():
        print(f"check-metric: building the quick dataset in {folder}", file=sys.stderr)
        build_dataset(folder, profile="quick", jobs=1, progress=True)
    return folder


def check_metric(name: str, dataset=None, objects=None, metric_modules=(), pool=None,
                 progress: bool = True) -> Check:
    """Check the metric ``name`` on ``dataset`` (default: the quick dataset); ``objects``: a
    subset of its objects; ``pool``: an executor whose worker processes compute the repeated
    values (default: one new process). See the module docstring for the properties."""
    load_plugins(metric_modules)
    try:
        metric = metrics.get(name)
    except metrics.UnknownMetric as exc:
        raise ShapeGradingError(str(exc)) from None
    ds = Dataset(dataset if dataset is not None else quick_dataset())
    chosen = ds.objects if objects is None else [o for o in ds.objects if o in objects]
    profile = dict((ds.info.get("manifest") or {}).get("measure") or {})
    samples = profile.pop("samples", DEFAULT_SAMPLES)
    options, _ = metric_options([name], samples, DEFAULT_SEED, None,
                                os.environ.get("SHAPE_GRADING_SSFID_WEIGHTS") or None,
                                {k: v for k, v in profile.items() if k == name},
                                ds.root / "dataset.json")
    options = options[name]
    meshes = [m for m in ds.meshes if m.object in chosen]
    check = Check(name, ds.root, len(meshes))
    references = {o: load_mesh(ds.reference_path(o)) for o in chosen}
    bar = tqdm(total=len(chosen) + len(meshes), desc=f"check {name}", unit="pair",
               disable=not progress, file=sys.stderr)

    best = []
    for obj, ref in references.items():
        best.append((obj, *evaluate(name, ref, ref.copy(), options)[:2]))
        bar.update()
    unavailable = next((e for _, _, e in best if e.startswith("unavailable:")), None)
    if unavailable:
        bar.close()
        check.rows.append(Row("available here", "n/a", unavailable.replace("|", "/"), False))
        return check
    wrong = [f"{o}: {e or repr(v)}" for o, v, e in best
             if e or relative_change(v, metric.best_value) > metric.tolerance]
    check.rows.append(Row("best on itself", "FAIL" if wrong else "pass",
                          (f"declared best {metric.best_value!r}; got " + "; ".join(wrong))
                          if wrong else f"{metric.best_value!r} on {', '.join(references)}"))

    values, seconds, failures, not_applicable = {}, [], [], 0
    for rec in meshes:
        test = load_mesh(rec.path)
        value, error, took = evaluate(name, test, references[rec.object], options)
        seconds.append(took)
        bar.update()
        if error.startswith("n/a:"):
            not_applicable += 1
        elif error or value is None or math.isnan(value):
            failures.append(f"{rec.name}: {error or value}")
        else:
            values[rec] = value
    bar.close()
    check.rows.append(Row("a number on every pair", "FAIL" if failures else "pass",
                          "; ".join(failures[:3]) + (f" (and {len(failures) - 3} more)"
                                                     if len(failures) > 3 else "")
                          if failures else f"{len(values)} values, {not_applicable} n/a"))

    sample = _one_per_kind(list(values))
    _repeat(check, name, options, sample, values, pool,
            {o: ds.reference_path(o) for o in chosen})
    for label, invariance, change in (("vertex and face order", "permutation", permuted_pair),
                                      ("rigid motion", "rigid", moved_pair)):
        worst = 0.0
        for rec in sample:
            moved = change(load_mesh(rec.path), references[rec.object])
            value, error, _ = evaluate(name, *moved, options)
            worst = max(worst, math.inf if error else relative_change(value, values[rec]))
        declared = invariance in metric.invariant
        ok = worst <= metric.tolerance
        status = ("pass" if ok else "FAIL") if declared else "not declared"
        check.rows.append(Row(label, status, f"largest relative change {worst:.2g} over "
                              f"{len(sample)} pairs (tolerance {metric.tolerance:g})",
                              declared))
    _direction(check, metric, values)
    check.rows.append(Row("seconds per pair", "info",
                          f"median {np.median(seconds):.3g} s, largest {max(seconds):.3g} s",
                          False))
    return check


def _one_per_kind(records: list) -> list:
    """The first object's mesh of each kind, levels taken in turn (1, 2, 3, 4, 1, ...)."""
    if not records:
        return []
    first = records[0].object
    kinds = list(dict.fromkeys(r.kind for r in records if r.object == first))
    out = []
    for i, kind in enumerate(kinds):
        of_kind = [r for r in records if r.object == first and r.kind == kind]
        out.append(next((r for r in of_kind if r.level == i % 4 + 1), of_kind[0]))
    return out


def _repeat(check: Check, name: str, options: dict, sample: list, values: dict, pool,
            references: dict) -> None:
    pairs = [(str(r.path), str(references[r.object])) for r in sample]
    call = (values_in_new_process, metrics.bundle([name]), name, options, pairs)
    if pool is not None:
        again = pool.submit(*call).result()
    else:
        with fresh_processes(1, same_threads=True) as fresh:   # as this process computes
            again = fresh.submit(*call).result()
    differ = [f"{r.name}: {values[r]!r} then {v!r}{' ' + e if e else ''}"
              for r, (v, e) in zip(sample, again) if v != values[r]]
    check.rows.append(Row("same value twice", "FAIL" if differ else "pass",
                          "; ".join(differ[:2]) if differ else
                          f"{len(sample)} pairs, again in another process"))


def _direction(check: Check, metric, values: dict) -> None:
    """Per kind: mean over objects of the Spearman correlation of badness with level."""
    sign = 1.0 if metric.lower_is_better else -1.0
    groups: dict = {}
    for rec, value in values.items():
        groups.setdefault(rec.kind, {}).setdefault(rec.object, []).append((rec.level, value))
    for kind, by_object in groups.items():
        rhos = []
        for pairs in by_object.values():
            levels, vals = zip(*sorted(pairs))
            if len(set(vals)) > 1 and len(set(levels)) > 1:
                rhos.append(float(spearmanr(levels, sign * np.asarray(vals)).statistic))
            else:
                rhos.append(0.0)   # a constant value says nothing of the level
        check.kinds[kind] = float(np.mean(rhos))
    if not check.kinds:
        check.rows.append(Row("direction", "n/a", "no values", False))
        return
    mean = float(np.mean(list(check.kinds.values())))
    worse = sum(v > 0 for v in check.kinds.values())
    detail = (f"worse with the level on {worse} of {len(check.kinds)} kinds (mean Spearman "
              f"{mean:+.2f})")
    if mean < 0:
        detail += (f"; the declared lower_is_better={metric.lower_is_better} looks reversed")
    check.rows.append(Row("direction", "pass" if mean > 0 else "warning", detail, False))


def add_arguments(parser) -> None:
    """The options of ``shape-grading check-metric``, added to ``parser``."""
    parser.add_argument("name", help="the registered metric to check")
    parser.add_argument("--dataset", help="dataset folder (default: the quick profile's, "
                        f"built into {DEFAULT_DATASET} when absent)")
    add_plugin_argument(parser)


def main(args) -> int:
    """``shape-grading check-metric`` with the parsed ``args``; returns the exit status."""
    check = check_metric(args.name, args.dataset, metric_modules=args.metric_module)
    print(check.table())
    for row in check.failed:
        print(f"check-metric {args.name}: {row.name} failed: {row.detail}", file=sys.stderr)
    return 1 if check.failed else 0
