"""``shape-grading measure``: every metric for every distorted mesh against its reference.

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
import sys
import time
from collections import deque
from concurrent.futures import FIRST_COMPLETED, wait
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from tqdm import tqdm

import metrics

from ..dataset.reader import Dataset, MeshRecord
from ..errors import ShapeGradingError
from ..executors import EXECUTORS, default_jobs, make_executor
from ..fileio import atomic_path, sha256_file, write_json
from ..meshio import load_mesh
from ..versions import versions

log = logging.getLogger(__name__)

COLUMNS = ["object", "kind", "level", "metric", "value", "seconds", "error", "warning"]
KNOT_COLUMNS = ["object", "kind", "level", "k", "value"]
KNOT_SPECTRUM = ("cotan", "saucd")   # the knot masses B_k are those of saucd_weighted
UNAVAILABLE = "unavailable:"
NOT_APPLICABLE = "n/a:"
DEFAULT_SAMPLES = 30_000
DEFAULT_SEED = 0
CACHE_ENV = "SHAPE_GRADING_CACHE"
N_KNOTS = 20  # docs/saucd.md §8
_WRITE_EVERY = 2.0  # seconds between table rewrites
# packages whose versions measure.json and results.json record
VERSIONED = ("shape-grading", "numpy", "scipy", "trimesh", "pandas", "torch", "distributed")


def parse_metrics(spec) -> list[str]:
    """``"default"`` (every metric but the opt-in ones, such as ``emd``), ``"all"`` or ``"a,b"``
    (or a list) → registry names in registry order, validated."""
    if spec is None or spec == "default":
        return [name for name, metric in metrics.METRICS.items() if not metric.opt_in]
    if spec == "all":
        return list(metrics.METRICS)
    names = [n.strip() for n in spec.split(",")] if isinstance(spec, str) else list(spec)
    for name in names:
        try:
            metrics.get(name)
        except metrics.UnknownMetric as exc:
            raise ShapeGradingError(f"--metrics: {exc}") from None
    return [n for n in metrics.METRICS if n in names]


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

    def operators(self) -> set[tuple[str, str]]:
        """The (operator, convention) spectra of the reference this task needs."""
        ops = {saucd_spectrum(n) for n in self.metrics} - {None}
        return (ops | {KNOT_SPECTRUM}) if self.knots else ops

    def reference_call(self, operators: list) -> tuple:
        """(function, *arguments) of the worker task computing the reference's spectra."""
        return reference_spectra, self.reference_path, operators, self.cache_dir

    def run(self) -> tuple[list[dict], list[float] | None]:
        return measure_mesh(self)

    def failed(self, text: str) -> tuple[list[dict], None]:
        """The result of a task whose worker died: every cell an error."""
        rec = self.record
        return [{"object": rec.object, "kind": rec.kind, "level": rec.level, "metric": n,
                 "value": np.nan, "seconds": 0.0, "error": text, "warning": ""}
                for n in self.metrics], None


def failure_text(exc: BaseException) -> str:
    if isinstance(exc, metrics.MetricUnavailable):
        return f"{UNAVAILABLE} {exc}"
    if isinstance(exc, metrics.MetricNotApplicable):
        return f"{NOT_APPLICABLE} {exc}"
    return f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__


def saucd_spectrum(name: str) -> tuple[str, str] | None:
    """The (operator, convention) of a SAUCD metric's spectra, None for other metrics."""
    return metrics.get(name).spectrum


def reference_spectra(path: Path, operators: list, cache_dir: Path, prepare=None,
                      max_vertices: int | None = None) -> dict:
    """Worker task: the reference's spectrum for each (operator, convention) (an error string
    where it failed), of ``prepare(mesh)`` when given (a picklable mesh → mesh function)."""

    try:
        mesh = load_mesh(path)
        mesh = prepare(mesh) if prepare is not None else mesh
    except Exception as exc:
        return {op: f"reference {path.name}: {failure_text(exc)}" for op in operators}
    cache = metrics.SpectrumCache(cache_dir)
    out = {}
    for operator, convention in operators:
        try:
            out[operator, convention] = cache.get_or_compute(
                mesh, operator, max_vertices=max_vertices, convention=convention)
        except Exception as exc:
            out[operator, convention] = (f"reference {operator} ({convention}) spectrum: "
                                         f"{failure_text(exc)}")
    return out


def spectra_warning(test, reference) -> str:
    """The cell's ``warning``: the conditioning warnings of its test and reference spectra."""
    parts = [f"{role}: {spec.conditioning.warning}" for role, spec in
             (("test", test), ("reference", reference))
             if spec.conditioning is not None and spec.conditioning.warning]
    return " | ".join(parts)


def measure_mesh(task: MeshTask) -> tuple[list[dict], list[float] | None]:
    """Worker task: the cells of one distorted mesh, and its 20 knot masses (or None)."""

    rec = task.record
    key = {"object": rec.object, "kind": rec.kind, "level": rec.level}
    try:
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


def _fingerprint(path) -> str | None:
    return None if path is None else f"sha256:{sha256_file(path)}"


def _read_table(path: Path, columns: list[str]) -> pd.DataFrame:
    if path.is_file():
        try:
            table = pd.read_parquet(path)
            if list(table.columns) == columns:
                return table
        except Exception as exc:
            log.warning("%s: ignoring unreadable previous table (%s)", path, exc)
    return pd.DataFrame(columns=columns)


def typed_table(rows: list[dict], columns: list[str], sort: list[str]) -> pd.DataFrame:
    table = pd.DataFrame(rows, columns=columns)
    types = {"object": str, "kind": str, "level": "int64", "metric": str, "value": "float64",
             "seconds": "float64", "error": str, "warning": str, "k": "int64", "name": str, "test": str,
             "reference": str, "diagnostics": str}
    table = table.astype({c: types[c] for c in columns})
    return table.sort_values(sort, kind="mergesort").reset_index(drop=True)


def write_table(table: pd.DataFrame, csv: Path) -> None:
    with atomic_path(csv) as tmp:
        table.to_csv(tmp, index=False)
    with atomic_path(csv.with_suffix(".parquet")) as tmp:
        table.to_parquet(tmp, index=False)


def metric_options(names, samples, seed, saucd_weights, ssfid_weights,
                   profile=None, source="") -> tuple[dict, dict]:
    """Per-metric keyword options, and the settings each metric's values depend on (for resume;
    weights files are identified by their sha256). ``profile``: metric name → options set by the
    dataset's profile (the ``measure`` entry of its manifest, read from ``source``), over the
    metrics' defaults."""
    weights = None
    if saucd_weights is not None:
        if not Path(saucd_weights).is_file():
            raise ShapeGradingError(f"{saucd_weights}: SAUCD weights file not found")
        try:
            weights = np.asarray(metrics.load_weights(saucd_weights), dtype=np.float64)
        except Exception as exc:
            raise ShapeGradingError(f"{saucd_weights}: not a weights file ({exc})") from None
    sampling = {"samples": int(samples), "seed": int(seed)}
    options = {n: {} for n in names}
    settings = {n: {} for n in names}
    for name in names:    # the sampled metrics take samples and seed
        options[name] = settings[name] = metrics.get(name).accepted(sampling)
    for name, chosen in (profile or {}).items():
        if name not in metrics.METRICS:
            raise ShapeGradingError(f"{source}: measure.{name}: unknown metric")
        known = metrics.METRICS[name].options
        unknown = sorted(set(chosen) - set(known))
        if unknown:
            raise ShapeGradingError(f"{source}: measure.{name}.{unknown[0]}: not an option of "
                                    f"{name} (its options: {', '.join(known)})")
        if name in options:
            options[name] = settings[name] = {**options[name], **chosen}
    for name in names:
        revision = metrics.get(name).revision
        if revision:          # values of an earlier definition are not resumed
            settings[name] = {**settings[name], "revision": revision}
    if "ssfid" in names:
        if ssfid_weights is not None and not Path(ssfid_weights).is_file():
            raise ShapeGradingError(f"{ssfid_weights}: SSFID weights file not found "
                                    "(--ssfid-weights or SHAPE_GRADING_SSFID_WEIGHTS)")
        options["ssfid"] = {} if ssfid_weights is None else {"weights": str(ssfid_weights)}
        settings["ssfid"] = {"weights": _fingerprint(ssfid_weights)}
    for name in set(names) & {"saucd_weighted", "saucd_weighted_authors"}:
        options[name] = {} if weights is None else {"weights": weights}
        settings[name] = {"weights": _fingerprint(saucd_weights)}
    return options, settings


def kept_cells(csv: Path, info_path: Path, settings: dict, columns: list[str],
               key: list[str]) -> dict:
    """Cells (tuple of the ``key`` columns → row) of an earlier run's table without error (or
    n/a: a metric not defined for that pair stays so), of metrics whose settings (as recorded in
    ``info_path``) equal ``settings[metric]``."""
    previous = json.loads(info_path.read_text()) if info_path.is_file() else {}
    same = [n for n in settings if previous.get("settings", {}).get(n) == settings[n]]
    old = _read_table(csv.with_suffix(".parquet"), columns)
    errors = old["error"].fillna("")
    old = old[old["metric"].isin(same) & ((errors == "") | errors.str.startswith(NOT_APPLICABLE))]
    return {tuple(row[k] for k in key): row for row in old.to_dict("records")}


def _finished(csv: Path, info_path: Path, settings: dict) -> tuple[dict, dict]:
    """Cells (key → row) of an earlier run without error and with the same settings, and its
    complete knot-mass sets (key → 20 values)."""
    cells = kept_cells(csv, info_path, settings, COLUMNS, ["object", "kind", "level", "metric"])
    knots = {}
    old_knots = _read_table(csv.parent.joinpath("knot_masses.parquet"), KNOT_COLUMNS)
    for (obj, kind, level), group in old_knots.groupby(["object", "kind", "level"]):
        if len(group) == N_KNOTS:
            knots[(obj, kind, int(level))] = group.sort_values("k")["value"].tolist()
    return cells, knots


def run_tasks(tasks, pool, limit: int, on_result) -> None:
    """Reference spectra first (one worker task per reference file, for every operator its tasks
    need), then the tasks with those spectra attached; at most ``limit`` tasks in flight.

    A task has ``reference_path``, ``operators()``, ``reference_call(operators)``, a
    ``reference_spectra`` dict (set here), ``run()`` (in the worker) and ``failed(text)`` (the
    result when the worker died). ``on_result(task, result)`` is called in the caller's process
    as each task finishes."""
    operators: dict = {}  # reference path -> spectrum operators its tasks need
    for task in tasks:
        operators.setdefault(task.reference_path, set()).update(task.operators())
    waiting: dict = {}  # reference path -> its tasks, until the reference spectra arrive
    ready = deque()
    for task in tasks:
        if operators[task.reference_path]:
            waiting.setdefault(task.reference_path, []).append(task)
        else:
            ready.append(task)
    running = {}
    for ref, group in waiting.items():
        fn, *args = group[0].reference_call(sorted(operators[ref]))
        running[pool.submit(fn, *args)] = ("reference", ref)
    while running or ready:
        while ready and len(running) - len(waiting) < limit:
            task = ready.popleft()
            running[pool.submit(task.run)] = task
        done, _ = wait(running, return_when=FIRST_COMPLETED)
        for future in done:
            item = running.pop(future)
            if isinstance(item, tuple):  # a reference's spectra
                ref = item[1]
                try:
                    spectra = future.result()
                except Exception as exc:
                    text = f"reference spectra: {failure_text(exc)}"
                    spectra = {op: text for op in operators[ref]}
                for task in waiting[ref]:
                    task.reference_spectra = spectra
                ready.extend(waiting.pop(ref))
                continue
            try:
                result = future.result()
            except Exception as exc:  # the worker died, or the task could not be sent
                result = item.failed(f"worker: {failure_text(exc)}")
            on_result(item, result)


def measure(dataset_dir, metrics="default", out=None, jobs=None, executor="local", scheduler=None,
            saucd_weights=None, ssfid_weights=None, samples=None, seed=DEFAULT_SEED,
            cache_dir=None, progress=True, pool=None) -> Path:
    """Measure a dataset folder; returns the path of the metrics CSV (see module docstring).

    ``pool``: a running local executor of ``jobs`` workers to measure on (``run`` shares one
    between its steps) instead of starting one.

    Metric settings: the metrics' defaults, under those of the dataset's manifest profile (its
    ``measure`` entry: ``samples`` and per-metric options), under ``samples`` when given.

    The table holds the metrics asked for: cells of other metrics from an earlier run into the
    same folder are dropped, finished cells of the asked ones are kept."""
    started = time.perf_counter()
    dataset = Dataset(dataset_dir)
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
    cells, knot_rows = _finished(csv, csv.parent / "measure.json", settings)

    want_knots = any(saucd_spectrum(n) for n in names)
    tasks = []
    for rec in dataset.meshes:
        todo = [n for n in names if (rec.object, rec.kind, rec.level, n) not in cells]
        knots = want_knots and (rec.object, rec.kind, rec.level) not in knot_rows
        if todo or knots:
            tasks.append(MeshTask(rec, dataset.reference_path(rec.object), todo,
                                  {n: options[n] for n in todo}, knots, cache_dir))

    tasks = reuse_order(dataset.info, tasks)

    def write(complete: bool) -> None:
        table = typed_table(list(cells.values()), COLUMNS, ["object", "kind", "level", "metric"])
        knot_table = typed_table([{"object": o, "kind": k, "level": lv, "k": i, "value": b}
                             for (o, k, lv), bs in knot_rows.items() for i, b in enumerate(bs)],
                            KNOT_COLUMNS, ["object", "kind", "level", "k"])
        write_table(table, csv)
        write_table(knot_table, csv.parent / "knot_masses.csv")
        write_json(csv.parent / "measure.json", {
            "format": "shape-grading-measure/1",
            "dataset": str(dataset.root),
            "complete": complete,
            "saucd_weights": str(saucd_weights) if saucd_weights is not None else "all ones",
            "ssfid_weights": str(ssfid_weights) if ssfid_weights is not None else None,
            **run_record(names, settings, cache_dir, executor, scheduler, jobs, table, "cells",
                         started),
        })

    def record(task, result):
        rows, knots = result
        rec = task.record
        for row in rows:
            cells[(rec.object, rec.kind, rec.level, row["metric"])] = row
        if knots is not None:
            knot_rows[(rec.object, rec.kind, rec.level)] = knots

    run_resumable(tasks, record, write, executor, jobs, scheduler, "measure", "mesh", progress,
                  pool)
    return csv


def reuse_order(info: dict, tasks: list) -> list:
    """The tasks grouped by object, each object's meshes that may share its reference's
    connectivity first (the reference's vertex and face counts), then larger ones (the reference
    with additions, such as floating spheres), then the rest: so a worker still holds the
    reference's kept reductions (:mod:`metrics.spectrum`) when those meshes arrive. Order only
    changes the speed, never a value."""
    sizes = {m.get("name"): (m.get("vertices"), m.get("faces")) for m in info.get("meshes", [])}
    objects = list(info.get("objects", {}))

    def key(task):
        rec = task.record
        ref = info.get("objects", {}).get(rec.object, {})
        size, ref_size = sizes.get(rec.name, (None, None)), (ref.get("vertices"), ref.get("faces"))
        if None in size or None in ref_size:
            group = 2
        else:
            group = 0 if size == ref_size else 1 if size[0] > ref_size[0] else 2
        return (objects.index(rec.object) if rec.object in objects else len(objects), group)

    return sorted(tasks, key=key)


def run_record(names, settings, cache_dir, executor, scheduler, jobs, table, noun: str,
               started: float) -> dict:
    """The fields that ``measure.json`` and ``results.json`` share: each metric's direction and
    description, the settings its values depend on, where and how the run ran, the counts of
    ``noun`` (cells or rows) in all, failed and unavailable, and the versions that made them."""
    return {
        "metrics": {n: {"lower_is_better": metrics.get(n).lower_is_better,
                        "description": metrics.get(n).description} for n in names},
        "settings": settings,
        "spectrum_cache": str(cache_dir),
        "executor": executor,
        "scheduler": scheduler,
        "jobs": jobs or (None if scheduler else default_jobs()),
        noun: int(len(table)),
        f"failed_{noun}": int(len(failed_cells(table))),
        f"unavailable_{noun}": int(table["error"].str.startswith(UNAVAILABLE).sum()),
        f"not_applicable_{noun}": int(table["error"].str.startswith(NOT_APPLICABLE).sum()),
        "elapsed_seconds": round(time.perf_counter() - started, 3),
        "worker_seconds": {n: round(float(table.loc[table["metric"] == n, "seconds"].sum()), 3)
                           for n in names},
        "versions": versions(VERSIONED),
    }


def run_resumable(tasks, record, write, executor="local", jobs=None, scheduler=None,
                  desc="run", unit="task", progress=True, pool=None) -> None:
    """:func:`run_tasks` with a progress bar: ``record(task, result)`` stores each result as it
    arrives, ``write(complete)`` rewrites the tables first (so they and their settings agree
    before any new cell lands), every few seconds, when interrupted, and at the end."""
    write(complete=not tasks)
    if not tasks:
        return
    bar = tqdm(total=len(tasks), desc=desc, unit=unit, disable=not progress, file=sys.stderr)
    last_write = time.perf_counter()

    def on_result(task, result):
        nonlocal last_write
        record(task, result)
        bar.update(1)
        if time.perf_counter() - last_write > _WRITE_EVERY:
            write(complete=False)
            last_write = time.perf_counter()

    # the local pool and the in-process runner get 2 tasks per worker at a time (so results
    # and table rewrites arrive as work finishes); Dask schedules the whole run itself
    limit = len(tasks) if executor == "dask" else 2 * (jobs or default_jobs())
    try:
        with make_executor(executor, jobs, scheduler, pool) as running:
            run_tasks(tasks, running, limit, on_result)
    except BaseException:  # interrupted or failed: keep what is finished
        write(complete=False)
        raise
    finally:
        bar.close()
    write(complete=True)


def failed_cells(table: pd.DataFrame) -> pd.DataFrame:
    """Rows whose error is a failure (not empty, not "unavailable: ..." and not "n/a: ...")."""
    errors = table["error"].fillna("")
    return table[(errors != "") & ~errors.str.startswith(UNAVAILABLE)
                 & ~errors.str.startswith(NOT_APPLICABLE)]


METRICS_HELP = ("'default' (every metric but the slow opt-in ones: "
                + ", ".join(n for n, m in metrics.METRICS.items() if m.opt_in)
                + "), 'all', or a comma-separated list")


def add_arguments(parser) -> None:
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


def main(args) -> int:
    if args.jobs is not None and args.jobs < 1:
        raise ShapeGradingError("--jobs must be at least 1")
    csv = measure(args.dataset, metrics=args.metrics, out=args.out, jobs=args.jobs,
                  executor=args.executor, scheduler=args.scheduler,
                  saucd_weights=args.saucd_weights, ssfid_weights=args.ssfid_weights,
                  samples=args.samples, seed=args.seed)
    return print_summary(csv, "cells", lambda row: f"{row.object}_{row.kind}_{row.level}")


def print_summary(csv: Path, noun: str, label) -> int:
    """Print a finished table's counts and its first failures (``label(row)`` names a row's
    subject); the exit status: 1 if any cell failed, else 0."""
    table = pd.read_parquet(csv.with_suffix(".parquet"))
    failed = failed_cells(table)
    unavailable = table["error"].str.startswith(UNAVAILABLE).sum()
    not_applicable = table["error"].str.startswith(NOT_APPLICABLE).sum()
    print(f"{csv}: {len(table)} {noun}, {len(failed)} failed, {unavailable} unavailable, "
          f"{not_applicable} n/a")
    for row in failed.head(10).itertuples(index=False):
        print(f"  {label(row)} {row.metric}: {row.error}", file=sys.stderr)
    return 1 if len(failed) else 0
