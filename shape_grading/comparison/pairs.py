"""``shape-grading compare --pairs pairs.csv --out results.csv``: many (test, reference) pairs.

``pairs.csv`` has the columns ``test`` and ``reference`` (mesh paths, relative ones taken from
the CSV's folder) and an optional ``name`` (default: the test file's stem). Outputs, written
atomically every few seconds and at the end:

- ``results.csv`` / ``results.parquet``: one row per (pair, metric), columns ``name, test,
  reference, metric, value, seconds, error, diagnostics``; ``error`` is ``""`` when the value is
  fine, ``"unavailable: ..."`` for a metric that cannot run here, ``"n/a: ..."`` for one not
  defined for that pair (neither is a failure), else the failure (a missing or
  broken mesh marks every metric of its row). ``diagnostics`` (spectral metrics) gives the vertex
  counts the spectra used and any conditioning warning.
- ``results.json``: metrics, directions, the settings each metric depends on (including
  ``saucd_resolution``), executor, elapsed seconds.

Resumable like ``measure`` (same machinery, :mod:`shape_grading.benchmark.resumable`): rows already in the
table without error, with the same settings, are kept. Each reference's spectra are computed
once per run, in one task per reference file. Exit status 1 if any row failed.
"""
from __future__ import annotations

import functools
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

import metrics
from metrics.plugins import bundle as plugin_bundle

from ..benchmark.metric_calls import (CACHE_ENV, failure_text, load_plugins, metric_options,
                                      parse_metrics, reference_spectra, saucd_spectrum)
from ..benchmark.resumable import kept_cells, run_record, run_resumable, typed_table, write_table
from ..errors import ShapeGradingError
from ..executors import EXECUTORS
from ..fileio import write_json
from ..meshio import load_mesh
from .api import is_spectral, score_pair, spectral_mesh, spectral_note

COLUMNS = ["name", "test", "reference", "metric", "value", "seconds", "error", "diagnostics"]
KEY = ["name", "test", "reference", "metric"]


@dataclass
class PairTask:
    """One row of pairs.csv: the metrics still to compute and everything the worker needs."""

    name: str
    test: str  # as written in pairs.csv
    reference: str
    test_path: Path
    reference_path: Path
    metrics: list[str]
    options: dict  # metric name -> keyword options
    resolution: int | None
    max_vertices: int | None
    cache_dir: Path
    reference_spectra: dict = field(default_factory=dict)  # (operator, convention) -> Spectrum or error str
    plugins: metrics.Bundle | None = None  # the batch's external metrics, for the worker

    def operators(self) -> set[tuple[str, str]]:
        """The (operator, convention) of every spectrum the pair's metrics need."""
        return {saucd_spectrum(n) for n in self.metrics} - {None}

    def reference_call(self, operators: list) -> tuple:
        """The call that computes the reference's spectra for ``operators`` (function and
        arguments), shared by the pairs of one reference."""
        prepare = functools.partial(spectral_mesh, resolution=self.resolution,
                                    max_vertices=self.max_vertices,
                                    label="reference mesh")
        return (reference_spectra, self.reference_path, operators, self.cache_dir, prepare,
                self.max_vertices)

    def row(self, metric: str, value=np.nan, seconds=0.0, error="", diagnostics="") -> dict:
        """One output row of this pair for ``metric``."""
        return {"name": self.name, "test": self.test, "reference": self.reference,
                "metric": metric, "value": np.nan if value is None else value,
                "seconds": seconds, "error": error, "diagnostics": diagnostics}

    def failed(self, text: str) -> list[dict]:
        """Every metric's row with the error ``text`` (the pair could not be scored)."""
        return [self.row(m, error=text) for m in self.metrics]

    def run(self) -> list[dict]:
        """Score the pair in the worker: one row per metric."""
        try:
            metrics.restore(self.plugins)
            test, reference = load_mesh(self.test_path), load_mesh(self.reference_path)
        except Exception as exc:
            return self.failed(failure_text(exc))
        given = self.reference_spectra if self.operators() else None
        result = score_pair(test, reference, self.metrics, self.options, self.resolution,
                            self.max_vertices, self.cache_dir, given)
        note = spectral_note(result)
        return [self.row(n, result["values"][n], result["seconds"][n], result["errors"].get(n, ""),
                         note if is_spectral(n) else "")
                for n in self.metrics]


def read_pairs(path: Path) -> list[tuple[str, str, str, str]]:
    """(name, test, reference, problem) per row; ``problem`` is "" for a usable row."""
    if not path.is_file():
        raise ShapeGradingError(f"{path}: pairs file not found")
    try:
        table = pd.read_csv(path, dtype=str, keep_default_na=False)
    except Exception as exc:
        raise ShapeGradingError(f"{path}: not a CSV file ({exc})") from None
    missing = [c for c in ("test", "reference") if c not in table.columns]
    if missing:
        raise ShapeGradingError(f"{path}: missing column(s) {', '.join(missing)} "
                                "(expected test, reference and optional name)")
    rows = []
    for i, r in enumerate(table.to_dict("records"), start=2):  # line 1 is the header
        test, reference = r["test"].strip(), r["reference"].strip()
        name = r.get("name", "").strip() or Path(test).stem or f"row{i}"
        empty = [c for c, v in (("test", test), ("reference", reference)) if not v]
        rows.append((name, test, reference, f"line {i}: empty {' and '.join(empty)}" if empty else ""))
    return rows


def compare_pairs(pairs, out, metrics="default", jobs=None, executor="local", scheduler=None,
                  samples=30_000, seed=0, saucd_weights=None, ssfid_weights=None,
                  saucd_resolution=None, max_vertices=None, cache_dir=None,
                  progress=True, metric_modules=()) -> Path:
    """Compare every pair of ``pairs`` (a CSV path) into ``out`` (see module docstring);
    ``metric_modules``: modules or ``.py`` files registering metrics of one's own."""
    started = time.perf_counter()
    pairs, csv = Path(pairs), Path(out)
    load_plugins(metric_modules)
    names = parse_metrics(metrics)
    if executor not in EXECUTORS:
        raise ShapeGradingError(f"unknown executor {executor!r} (choose from {', '.join(EXECUTORS)})")
    if scheduler and executor != "dask":
        raise ShapeGradingError("--scheduler needs --executor dask")
    rows = read_pairs(pairs)
    ssfid_weights = ssfid_weights or os.environ.get("SHAPE_GRADING_SSFID_WEIGHTS") or None
    options, settings = metric_options(names, samples, seed, saucd_weights, ssfid_weights)
    for name in names:
        if is_spectral(name):
            settings[name] = {**settings[name], "saucd_resolution": saucd_resolution,
                              "max_vertices": max_vertices}
    info_path = csv.with_suffix(".json")
    cells = kept_cells(csv, info_path, settings, COLUMNS, KEY)
    cache_dir = Path(cache_dir or os.environ.get(CACHE_ENV) or csv.parent / "cache" / "spectra")
    plugins = plugin_bundle(names)

    tasks = []
    for name, test, reference, problem in rows:
        todo = [m for m in names if (name, test, reference, m) not in cells]
        if not todo:
            continue
        task = PairTask(name, test, reference, pairs.parent / test, pairs.parent / reference,
                        todo, {m: options[m] for m in todo}, saucd_resolution, max_vertices,
                        cache_dir, plugins=plugins)
        if problem:  # an unusable row is an error row at once
            for row in task.failed(problem):
                cells[tuple(row[k] for k in KEY)] = row
        else:
            tasks.append(task)

    def write(complete: bool) -> None:
        table = typed_table(list(cells.values()), COLUMNS, KEY)
        write_table(table, csv)
        write_json(info_path, {
            "format": "shape-grading-compare/1",
            "pairs": str(pairs),
            "complete": complete,
            "saucd_resolution": saucd_resolution,
            **run_record(names, settings, cache_dir, executor, scheduler, jobs, table, "rows",
                         started),
        })

    def record(task, result):
        for row in result:
            cells[tuple(row[k] for k in KEY)] = row

    run_resumable(tasks, record, write, executor, jobs, scheduler, "compare", "pair", progress)
    return csv
