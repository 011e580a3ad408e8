"""``shape-grading measure``: every metric for every distorted mesh against its reference.

A reference stimulus of an imported dataset (the reference rated as a stimulus, once per kind)
is the reference against itself: measured once per object, its cells given to each of them.

Outputs (default folder ``DATASET/measure/``; ``--out FILE`` names the metrics CSV and the other
files go beside it):

- ``metrics.csv`` / ``metrics.parquet``: one row per cell, columns ``object, kind, level, metric,
  value, seconds, error, warning``, sorted by (object, kind, level, metric). ``error`` is ``""``
  when the value is fine; otherwise ``value`` is NaN and ``error`` holds the message —
  ``"unavailable: ..."`` for a metric that cannot run here (ssfid without its weights) and
  ``"n/a: ..."`` for a metric that is not defined for that pair (``metrics.MetricNotApplicable``,
  e.g. ``dihedral_error`` when the distorted mesh has another connectivity), neither of which is
  a failure. ``warning`` is ``""`` unless a SAUCD cell's test or reference spectrum looks
  ill-conditioned (``metrics.Conditioning.warning``), e.g. ``"test: smallest face 2.7e-25 x mean
  face area"``; the value is still computed.
  ``seconds`` is the cell's wall time in its worker, including preparation shared with later
  cells of the same mesh (surface samples and KD-trees are built by the first distance metric,
  the mesh's spectrum by the first SAUCD metric).
- ``knot_masses.csv`` / ``.parquet``: the 20 SAUCD knot masses B_k (docs/saucd.md §8) of every mesh,
  columns ``object, kind, level, k, value``.
- ``measure.json``: the metrics and their direction, the settings each metric's values depend on,
  the SAUCD weights used (``"all ones"`` when none), software versions, elapsed seconds.

Resumable: cells already in the table without an error, computed with the same settings, are
kept and not recomputed. The tables are rewritten atomically every few seconds and at the end, so
a killed run loses at most the last few seconds of work. Exit status 1 if any cell failed (an
unavailable or n/a metric does not count), else 0.

Each reference's SAUCD spectra (one per operator and convention the metrics need) are computed
once per run, in one task per reference; metrics that share a spectrum (saucd, saucd_weighted,
saucd_lowpass; saucd_authors, saucd_weighted_authors) compute it once per mesh; the small (λ, F)
arrays are passed to every task of that object's distorted meshes.
The spectrum disk cache (``DATASET/cache/spectra``, env ``SHAPE_GRADING_CACHE``) keeps them
across runs. The meshes of an object go out in the order of :func:`reuse_order`, so that a worker
still holds its reference's topology reductions when the meshes of that connectivity come.
"""
from __future__ import annotations

import json
import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import metrics
from metrics.plugins import bundle as plugin_bundle

from ..dataset.reader import Dataset, MeshRecord
from ..errors import ShapeGradingError
from ..executors import EXECUTORS
from ..fileio import write_json
from ..meshio import load_mesh
from .metric_calls import (CACHE_ENV, DEFAULT_SAMPLES, DEFAULT_SEED, METRICS_HELP,
                           add_plugin_argument, failure_text, load_plugins, metric_options,
                           parse_metrics, reference_spectra, saucd_spectrum, spectra_warning)
from .resumable import kept_cells, print_summary, read_table, run_record, run_resumable, \
    typed_table, write_table
from .scheduling import reuse_order

log = logging.getLogger(__name__)

COLUMNS = ["object", "kind", "level", "metric", "value", "seconds", "error", "warning"]
KNOT_COLUMNS = ["object", "kind", "level", "k", "value"]
KNOT_SPECTRUM = ("cotan", "saucd")   # the knot masses B_k are those of saucd_weighted
N_KNOTS = 20  # docs/saucd.md §8
IMPORTED = "imported table"   # the source kind of values imported by import-values


@dataclass
class MeshTask:
    """One distorted mesh: the metrics still to compute and everything the worker needs."""

    record: MeshRecord
    reference_path: Path
    metrics: list[str]
    options: dict  # metric name -> keyword options
    knots: bool  # compute the knot masses
    cache_dir: Path
    reference_spectra: dict = field(default_factory=dict)  # (operator, convention) -> Spectrum or error str
    plugins: metrics.Bundle | None = None  # the run's external metrics, for the worker
    copies: list[MeshRecord] = field(default_factory=list)  # more records of the same pair

    def operators(self) -> set[tuple[str, str]]:
        """The (operator, convention) spectra of the reference this task needs."""
        ops = {saucd_spectrum(n) for n in self.metrics} - {None}
        return (ops | {KNOT_SPECTRUM}) if self.knots else ops

    def reference_call(self, operators: list) -> tuple:
        """(function, *arguments) of the worker task computing the reference's spectra."""
        return reference_spectra, self.reference_path, operators, self.cache_dir

    def run(self) -> tuple[list[dict], list[float] | None]:
        """Measure this mesh's metrics in the worker: its rows and its knot masses."""
        return measure_mesh(self)

    def failed(self, text: str) -> tuple[list[dict], None]:
        """The result of a task whose worker died: every cell an error."""
        rec = self.record
        return [{"object": rec.object, "kind": rec.kind, "level": rec.level, "metric": n,
                 "value": np.nan, "seconds": 0.0, "error": text, "warning": ""}
                for n in self.metrics], None


def measure_mesh(task: MeshTask) -> tuple[list[dict], list[float] | None]:
    """Worker task: the cells of one distorted mesh, and its 20 knot masses (or None)."""

    rec = task.record
    key = {"object": rec.object, "kind": rec.kind, "level": rec.level}
    try:
        metrics.restore(task.plugins)
        test, reference = load_mesh(rec.path), load_mesh(task.reference_path)
    except Exception as exc:
        text = failure_text(exc)
        return [dict(key, metric=m, value=np.nan, seconds=0.0, error=text, warning="")
                for m in task.metrics], None
    test_spectra: dict = {}   # (operator, convention) -> Spectrum: each computed once per mesh

    def spectra(kind):
        ref = task.reference_spectra.get(kind)
        if isinstance(ref, str):
            raise RuntimeError(ref)
        if kind not in test_spectra:
            operator, convention = kind
            test_spectra[kind] = metrics.SpectrumCache(task.cache_dir).get_or_compute(
                test, operator, convention=convention)
        return test_spectra[kind], ref

    rows = []
    for name in task.metrics:
        metric = metrics.get(name)
        options = dict(task.options.get(name, {}))
        start = time.perf_counter()
        warning = ""
        try:
            if metric.spectrum is not None:
                pair = spectra(metric.spectrum)
                options["test_spectrum"], options["reference_spectrum"] = pair
                warning = spectra_warning(*pair)
            value, error = metric(test, reference, **options), ""
        except Exception as exc:
            value, error = np.nan, failure_text(exc)
        rows.append(dict(key, metric=name, value=value, seconds=time.perf_counter() - start,
                         error=error, warning=warning))
    knots = None
    if task.knots:
        try:
            knots = [float(b) for b in metrics.knot_masses(*spectra(KNOT_SPECTRUM))]
        except Exception as exc:
            log.warning("%s: no knot masses (%s)", rec.name, failure_text(exc))
    return rows, knots


def _finished(csv: Path, info_path: Path, settings: dict) -> tuple[dict, dict]:
    """Cells (key → row) of an earlier run without error and with the same settings, and its
    complete knot-mass sets (key → 20 values)."""
    cells = kept_cells(csv, info_path, settings, COLUMNS, ["object", "kind", "level", "metric"])
    knots = {}
    old_knots = read_table(csv.parent.joinpath("knot_masses.parquet"), KNOT_COLUMNS)
    for (obj, kind, level), group in old_knots.groupby(["object", "kind", "level"]):
        if len(group) == N_KNOTS:
            knots[(obj, kind, int(level))] = group.sort_values("k")["value"].tolist()
    return cells, knots


def imported_metrics(info: dict) -> dict:
    """metric → its ``measure.json`` record, for the metrics whose values were imported
    (``import-values``) into the table ``info`` describes."""
    return {n: r for n, r in info.get("metrics", {}).items()
            if (r.get("source") or {}).get("kind") == IMPORTED}


def measure(dataset_dir, metrics="default", out=None, jobs=None, executor="local", scheduler=None,
            saucd_weights=None, ssfid_weights=None, samples=None, seed=DEFAULT_SEED,
            cache_dir=None, progress=True, pool=None, metric_modules=()) -> Path:
    """Measure a dataset folder; returns the path of the metrics CSV (see module docstring).

    ``pool``: a running local executor of ``jobs`` workers to measure on (``run`` shares one
    between its steps) instead of starting one.

    Metric settings: the metrics' defaults, under those of the dataset's manifest profile (its
    ``measure`` entry: ``samples`` and per-metric options), under ``samples`` when given.

    ``metric_modules``: modules or ``.py`` files registering metrics of one's own, loaded after
    the installed plugins (docs/your-metric.md).

    The table holds the metrics asked for: cells of other metrics from an earlier run into the
    same folder are dropped, finished cells of the asked ones are kept, and so are the values
    imported by ``import-values``."""
    started = time.perf_counter()
    dataset = Dataset(dataset_dir)
    load_plugins(metric_modules)
    names = parse_metrics(metrics)
    if executor not in EXECUTORS:
        raise ShapeGradingError(
            f"unknown executor {executor!r} (choose from {', '.join(EXECUTORS)})")
    if scheduler and executor != "dask":
        raise ShapeGradingError("--scheduler needs --executor dask")
    profile = dict((dataset.info.get("manifest") or {}).get("measure") or {})
    samples = samples if samples is not None else profile.pop("samples", DEFAULT_SAMPLES)
    profile.pop("samples", None)
    if not samples >= 1:
        raise ShapeGradingError(f"--samples must be at least 1, got {samples}")
    csv = Path(out) if out else dataset.root / "measure" / "metrics.csv"
    cache_dir = Path(cache_dir or os.environ.get(CACHE_ENV) or dataset.root / "cache" / "spectra")
    ssfid_weights = ssfid_weights or os.environ.get("SHAPE_GRADING_SSFID_WEIGHTS") or None
    options, settings = metric_options(names, samples, seed, saucd_weights, ssfid_weights,
                                       profile, dataset.root / "dataset.json")
    info_path = csv.parent / "measure.json"
    previous = json.loads(info_path.read_text()) if info_path.is_file() else {}
    imported = imported_metrics(previous)
    for name in sorted(set(imported) & set(names)):
        raise ShapeGradingError(f"{info_path}: {name!r} holds values imported from "
                                f"{imported[name]['source'].get('table')}, and a registered "
                                "metric has that name; import them again under another --name")
    kept = {**settings, **{n: previous.get("settings", {}).get(n) for n in imported}}
    cells, knot_rows = _finished(csv, info_path, kept)
    plugins = plugin_bundle(names)

    want_knots = any(saucd_spectrum(n) for n in names)
    tasks, self_pairs = [], {}
    for rec in dataset.meshes:
        todo = [n for n in names if (rec.object, rec.kind, rec.level, n) not in cells]
        knots = want_knots and (rec.object, rec.kind, rec.level) not in knot_rows
        if not (todo or knots):
            continue
        if rec.reference and rec.object in self_pairs:    # the reference against itself again
            self_pairs[rec.object].copies.append(rec)
            continue
        task = MeshTask(rec, dataset.reference_path(rec.object), names if rec.reference else todo,
                        {n: options[n] for n in (names if rec.reference else todo)},
                        want_knots if rec.reference else knots, cache_dir, plugins=plugins)
        tasks.append(task)
        if rec.reference:
            self_pairs[rec.object] = task

    tasks = reuse_order(dataset.info, tasks)

    def write(complete: bool) -> None:
        table = typed_table(list(cells.values()), COLUMNS, ["object", "kind", "level", "metric"])
        knot_table = typed_table([{"object": o, "kind": k, "level": lv, "k": i, "value": b}
                             for (o, k, lv), bs in knot_rows.items() for i, b in enumerate(bs)],
                            KNOT_COLUMNS, ["object", "kind", "level", "k"])
        write_table(table, csv)
        write_table(knot_table, csv.parent / "knot_masses.csv")
        run = run_record(names, settings, cache_dir, executor, scheduler, jobs, table, "cells",
                         started)
        run["metrics"].update(imported)
        run["settings"].update({n: kept[n] for n in imported})
        write_json(info_path, {
            "format": "shape-grading-measure/1",
            "dataset": str(dataset.root),
            "complete": complete,
            "saucd_weights": str(saucd_weights) if saucd_weights is not None else "all ones",
            "ssfid_weights": str(ssfid_weights) if ssfid_weights is not None else None,
            **run,
        })

    def record(task, result):
        rows, knots = result
        for rec in [task.record, *task.copies]:
            for row in rows:
                cells[(rec.object, rec.kind, rec.level, row["metric"])] = dict(
                    row, kind=rec.kind, level=rec.level)
            if knots is not None:
                knot_rows[(rec.object, rec.kind, rec.level)] = knots

    run_resumable(tasks, record, write, executor, jobs, scheduler, "measure", "mesh", progress,
                  pool)
    return csv


def add_arguments(parser) -> None:
    """The options of ``shape-grading measure``, added to ``parser``."""
    parser.add_argument("--dataset", required=True, help="dataset folder (with dataset.json)")
    parser.add_argument("--metrics", default="default", help=METRICS_HELP)
    parser.add_argument("--out", help="metrics CSV path (default DATASET/measure/metrics.csv)")
    parser.add_argument("--jobs", type=int, help="worker processes (default: all cores)")
    parser.add_argument("--executor", choices=EXECUTORS, default="local")
    parser.add_argument("--scheduler", help="Dask scheduler address tcp://host:port (--executor dask)")
    parser.add_argument("--saucd-weights",
                        help="weights for saucd_weighted and saucd_weighted_authors: a weights "
                             "JSON or an authors' .pth checkpoint (default all ones)")
    parser.add_argument("--ssfid-weights",
                        help="Clsshapenet_128.pth for ssfid (or env SHAPE_GRADING_SSFID_WEIGHTS)")
    parser.add_argument("--samples", type=int,
                        help="surface samples per mesh for the distance metrics (default: the "
                             f"dataset profile's, else {DEFAULT_SAMPLES})")
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED, help="sampling seed")
    add_plugin_argument(parser)


def main(args) -> int:
    """``shape-grading measure`` with the parsed ``args``; returns the exit status."""
    if args.jobs is not None and args.jobs < 1:
        raise ShapeGradingError("--jobs must be at least 1")
    csv = measure(args.dataset, metrics=args.metrics, out=args.out, jobs=args.jobs,
                  executor=args.executor, scheduler=args.scheduler,
                  saucd_weights=args.saucd_weights, ssfid_weights=args.ssfid_weights,
                  samples=args.samples, seed=args.seed, metric_modules=args.metric_module)
    return print_summary(csv, "cells", lambda row: f"{row.object}_{row.kind}_{row.level}")
