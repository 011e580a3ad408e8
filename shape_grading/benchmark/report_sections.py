"""The sections of the report page: one context builder per section (docs/report.md).

The page (``index.html``) is the list :data:`SECTIONS`, in order. Each entry is a *builder*: a
function of the :class:`Assembled` report (everything :mod:`shape_grading.benchmark.report`
computed) that returns the sections it contributes, each a :class:`Section`: an ``id`` (the
anchor), a ``title`` (its ``<h2>`` and its line in the contents; None for none), the name of its
template partial under ``templates/sections/`` and its ``context``, a plain dict that the
partial reads as ``c``. A builder returns ``[]`` to leave its section out (no learned weights,
no figures) and several sections to repeat one partial (one table per criterion).

Extension points:

- a new section: write ``templates/sections/NAME.html`` (it sees ``c``, its context, and
  ``page``, the page-wide context: the contents list and the observers' note) and a builder
  here, and put the builder in :data:`SECTIONS` where the section belongs;
- a new per-metric attribute: a field of :class:`~shape_grading.benchmark.report_metrics.
  MetricRecord`; the partials show a metric through the ``metric`` macro of
  ``templates/macros.html`` (label, the external badge, its notes as a tooltip);
- more data for the builders: a field of :class:`Assembled`, filled by the report's assembly.

Rendering (templates to HTML) is :mod:`shape_grading.benchmark.report_page`'s.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd

from ..dataset import quality
from ..dataset.reader import Dataset
from . import pooled, pooled_tables, tables
from .correlation import CRITERIA
from .ranking import LEVEL
from .report_metrics import MetricRecord


@dataclass(frozen=True)
class Section:
    """One section of the page: see the module docstring."""
    id: str
    title: str | None
    template: str
    context: dict


@dataclass(frozen=True)
class Assembled:
    """Everything the report computed, as the section builders read it.

    ``summary`` is ``report.json``; ``records`` the per-metric records (table order);
    ``ranked`` the metrics with an average SROCC, best first; ``tested``: whether the paired
    tests ran (bootstrap replicates); ``groups`` the (first, last) positions in ``ranked`` of
    the groups the tests cannot separate and ``peers`` the metrics they cannot separate from the
    best (:mod:`shape_grading.benchmark.ranking`); ``not_nested`` kind → why its levels are not nested
    (:mod:`shape_grading.benchmark.levels`); ``observers`` the provenance line
    (``{"kind", "line"}``); ``written`` criterion → format → table file; ``drawn`` the objects
    that have per-object figures (none when ``draw`` is false: no figures); ``figures`` name → (width, height) in pixels of the
    report-wide figures drawn; ``pooled`` the pooled correlations (:mod:`shape_grading.
    benchmark.pooled`) and ``pooled_written`` criterion → format → their table files."""
    out: Path
    dataset: Dataset
    records: dict[str, MetricRecord]
    tidy: pd.DataFrame
    kinds: pd.DataFrame
    paired: pd.DataFrame
    ranked: list[str]
    tested: bool
    groups: list[tuple[int, int]]
    peers: list[str]
    monotonicity: pd.DataFrame
    not_applicable: pd.DataFrame
    warned: pd.DataFrame
    not_nested: dict[str, str]
    written: dict[str, dict[str, Path]]
    summary: dict
    observers: dict
    simulation: dict | None
    weights: dict | None
    note: str | None
    scope: str | None
    draw: bool
    drawn: list[str]
    contact_sheets: bool
    figures: dict[str, tuple[int, int]] = field(default_factory=dict)
    pooled: pd.DataFrame | None = None
    pooled_written: dict[str, dict[str, Path]] = field(default_factory=dict)
    spectra: bool = True
    reference: str | None = None


def _figure(a: Assembled, name: str, alt: str) -> dict | None:
    """An image of ``figures/``: name, alt text and its pixel size when known; None when the
    report draws no figures."""
    if not a.draw:
        return None
    size = a.figures.get(name)
    return {"name": name, "alt": alt, "width": size[0] if size else None,
            "height": size[1] if size else None}


def _value(value) -> float | None:
    return float(value) if value is not None and np.isfinite(value) else None


def overview(a: Assembled) -> list[Section]:
    """The first screen: the simulated-observers banner, the provenance line, the ranking
    figure and what it says."""
    average = a.tidy[(a.tidy["object"] == "average") & (a.tidy["criterion"] == "srocc")]
    rows = average.set_index("metric")
    boot = a.summary["bootstrap"]

    def entry(m):
        return {"record": a.records[m], "value": _value(rows.at[m, "value"]),
                "low": _value(rows.at[m, "ci_low"]), "high": _value(rows.at[m, "ci_high"])}

    conditions = a.summary.get("conditions") or {}
    return [Section("overview", None, "overview.html", {
        "note": a.note,
        "levels_oracle": (a.simulation or {}).get("oracle") == "levels",
        "observers": a.observers,
        "scope": a.scope,
        "conditions": conditions.get("line"),
        "parent": conditions.get("parent"),
        "reference": a.reference,
        "figure": _figure(a, "average_srocc", "Average SROCC of each metric over the objects, "
                          "best first, with 95 % bootstrap intervals; bars on the right join "
                          "consecutive metrics the paired tests cannot separate"),
        "ranking": [dict(entry(m), group=", ".join(str(k + 1) for k, (i, j)
                                                     in enumerate(a.groups) if i <= n <= j))
                    for n, m in enumerate(a.ranked)],
        "best": entry(a.ranked[0]) if a.ranked else None,
        "peers": [a.records[m] for m in a.peers],
        "tested": a.tested,
        "level": LEVEL, "replicates": boot["replicates"], "seed": boot["seed"],
        "pairs": len(a.paired) // 2,
        "not_shown": [a.records[m] for m in average["metric"] if m not in set(a.ranked)],
    })]


def metrics(a: Assembled) -> list[Section]:
    """The dataset, where the scores came from, and every metric's record and counts."""
    counts = a.summary["counts"]
    return [Section("metrics", "Metrics and scores", "metrics.html", {
        "dataset": str(a.dataset.root), "n_objects": len(a.dataset.objects),
        "n_meshes": sum(not m.reference for m in a.dataset.meshes),
        "n_references": sum(m.reference for m in a.dataset.meshes),
        "scores_source": a.summary.get("scores_source"),
        "screening": a.summary.get("screening"),
        "n_a": counts["n_a"],
        "unavailable": counts["unavailable_metrics"],
        "missing": {m: n for m, n in counts["missing_meshes"].items() if n},
        "not_applicable": counts.get("not_applicable", {}),
        "records": list(a.records.values()),
    })]


def criterion_tables(a: Assembled) -> list[Section]:
    """One table per criterion, with links to its Markdown, LaTeX and CSV files."""
    return [Section(criterion, tables.TITLES[criterion], "criterion.html", {
        "note": a.note, "records": a.records,
        "table": tables.page_table(a.tidy, criterion, a.scope),
        "files": [{"format": fmt, "href": str(path.relative_to(a.out))}
                  for fmt, path in a.written[criterion].items()],
    }) for criterion in CRITERIA]


def direction(a: Assembled) -> list[Section]:
    """The one-line warning when most metrics correlate negatively with imported scores."""
    line = a.summary.get("direction_warning")
    return [Section("direction", None, "direction.html", {"line": line})] if line else []


def pooled_correlations(a: Assembled) -> list[Section]:
    """The pooled correlations: one table per criterion, metrics × groups of stimuli."""
    if a.pooled is None or not len(a.pooled):
        return []
    unit = a.summary["conventions"]["pooled_bootstrap"]
    return [Section("pooled", "Pooled correlations", "pooled.html", {
        "note": a.note, "records": a.records, "reference": a.reference,
        "figure": _figure(a, "pooled_srocc", "Pooled SROCC of each metric in each group of "
                          "stimuli (each distortion kind, the named sets of kinds, all), with "
                          "95 % bootstrap intervals")
        if "pooled_srocc" in a.figures else None,
        "caption": pooled_tables.caption(a.pooled, a.summary["bootstrap"]["replicates"], unit),
        "tables": [{"title": tables.TITLES[criterion],
                    "table": pooled_tables.page_table(a.pooled, criterion),
                    "files": [{"format": fmt, "href": str(path.relative_to(a.out))}
                              for fmt, path in a.pooled_written.get(criterion, {}).items()]}
                   for criterion in CRITERIA]})]


def viewing_conditions(a: Assembled) -> list[Section]:
    """For scores with viewing conditions: which ones the report covers, each condition's
    pooled SROCC over all its stimuli beside the one over all conditions, and the links to the
    per-condition reports."""
    conditions = a.summary.get("conditions")
    if not conditions or a.pooled is None or not len(a.pooled):
        return []
    part = a.pooled[(a.pooled["group"] == pooled.ALL) & (a.pooled["criterion"] == "srocc")]
    scopes = list(dict.fromkeys(part["condition"]))
    if len(scopes) < 2:             # one condition's report: the overview says which
        return []
    grid = part.pivot(index="metric", columns="condition", values="value").reindex(
        index=list(dict.fromkeys(part["metric"])), columns=scopes)
    links = {r["condition"]: r["href"] for r in conditions.get("reports") or []}
    return [Section("conditions", "Viewing conditions", "conditions.html", {
        "line": conditions["line"], "parent": conditions.get("parent"),
        "columns": [{"name": "all conditions" if c == pooled.ALL else c, "href": links.get(c)}
                    for c in scopes],
        "rows": [{"record": a.records[m], "cells": [_value(grid.at[m, c]) for c in scopes]}
                 for m in grid.index]})]


def shared_geometry(a: Assembled) -> list[Section]:
    """How many rated meshes each geometry stands for, when some share one."""
    geometry = a.summary.get("geometry") or {}
    rows = geometry.get("per_object", [])
    if not any(r["distinct"] < r["stimuli"] or r["identical_to_reference"] for r in rows):
        return []
    return [Section("geometry", "Meshes that share a geometry", "geometry.html", {
        "rows": rows, "stimuli": geometry["stimuli"], "distinct": geometry["distinct"],
        "rows_note": geometry["rows"], "collapsed": geometry["distinct_geometry"]})]


def paired_tests(a: Assembled) -> list[Section]:
    """The matrix of one-sided p-values of the paired bootstrap tests."""
    order = list(dict.fromkeys(a.paired["a"]))
    p = {(r.a, r.b): r.p_value for r in a.paired.itertuples()}
    return [Section("paired", "Paired bootstrap tests (average SROCC)", "paired.html", {
        "metrics": [a.records[m] for m in order],
        "rows": [{"record": a.records[m],
                  "cells": [None if m == b else p.get((m, b)) for b in order]} for m in order],
    })]


def levels_unknown(a: Assembled) -> list[Section]:
    """Why the per-kind and monotonicity tables are left out (an imported table without
    levels); nothing when they are shown."""
    reason = a.summary.get("omitted")
    if not reason:
        return []
    return [Section("kinds", "Per distortion kind and monotonicity", "omitted.html",
                    {"reason": reason})]


def per_kind(a: Assembled) -> list[Section]:
    """The per-kind SROCC table and heat map; kinds whose levels are not nested are marked."""
    if a.summary.get("omitted"):
        return []
    srocc = a.kinds[a.kinds["criterion"] == "srocc"]
    grid = srocc.pivot(index="metric", columns="kind", values="value").reindex(
        index=list(dict.fromkeys(srocc["metric"])))
    na = srocc.pivot(index="metric", columns="kind", values="n_na").reindex(grid.index)
    return [Section("kinds", "Per distortion kind (SROCC)", "kinds.html", {
        "kinds": [{"name": k, "not_nested": k in a.not_nested} for k in grid.columns],
        "rows": [{"record": a.records[m],
                  "cells": [{"value": _value(grid.at[m, k]), "n_na": int(np.nan_to_num(na.at[m, k]))}
                            for k in grid.columns]} for m in grid.index],
        "not_nested": a.not_nested,
        "figure": (_figure(a, "kinds_srocc", "Heat map of the per-kind SROCC: one row per "
                           "metric, one column per distortion kind, averaged over objects")
                   if len(srocc) else None),
    })]


def monotonicity(a: Assembled) -> list[Section]:
    """Per metric and kind, the Spearman of badness with the distortion level."""
    if a.summary.get("omitted"):
        return []
    summary = a.monotonicity
    kinds = [c for c in summary.columns if c not in ("all", "n_a")]
    skipped = [{"record": a.records[m], "kinds": list(g["kind"]), "reason": g["reason"].iloc[0]}
               for m, g in a.not_applicable.groupby("metric", sort=False)]
    return [Section("monotonicity", "Monotonicity with distortion level", "monotonicity.html", {
        "kinds": [{"name": k, "not_nested": k in a.not_nested} for k in kinds],
        "rows": [{"record": a.records[m],
                  "cells": [_value(summary.at[m, k]) for k in kinds],
                  "all": _value(summary.at[m, "all"]), "n_a": int(summary.at[m, "n_a"])}
                 for m in summary.index],
        "skipped": skipped, "not_nested": a.not_nested,
    })]


def spectra_warnings(a: Assembled) -> list[Section]:
    """The meshes whose SAUCD spectra look ill-conditioned."""
    return [Section("warnings", f"Ill-conditioned spectra ({len(a.warned)} warnings)",
                    "warnings.html", {"rows": [
                        {"mesh": f"{r.object}_{r.kind}_{r.level}", "warning": r.warning,
                         "metrics": r.metrics} for r in a.warned.itertuples()]})]


def human_scores(a: Assembled) -> list[Section]:
    """The per-mesh human scores: mean points, Bradley-Terry and JOD with 95 % intervals
    (imported scores have their own section)."""
    if a.summary.get("imported_scores") is not None:
        return []
    def cell(row, name):
        low, high = row.get(f"{name}_ci_low"), row.get(f"{name}_ci_high")
        return {"value": row.get(name), "low": low, "high": high}

    return [Section("human", "Human scores", "human_scores.html", {"rows": [
        {"object": r["object"], "kind": r["kind"], "level": r["level"],
         "cells": [cell(r, name) for name in ("miu", "bt", "jod")]}
        for r in a.summary["human_scores"]]})]


def imported_scores(a: Assembled) -> list[Section]:
    """Scores imported from a table: what it held (MOS or DMOS, column, scale and range,
    direction, the tables with their sha256, where kinds and levels came from) and each mesh's
    score as the table gives it."""
    imported = a.summary.get("imported_scores")
    if imported is None:
        return []
    rows: dict[tuple, dict] = {}
    conditions: list[str] = []
    for r in a.summary["human_scores"]:
        row = rows.setdefault((r["object"], r["kind"], r["level"]), {
            "object": r["object"], "kind": r["kind"], "level": r["level"],
            "stimulus": r.get("stimulus"), "scores": {}, "n_rows": 0})
        condition = r.get("condition") or ""
        if condition not in conditions:
            conditions.append(condition)
        row["scores"][condition] = r.get("score")
        row["n_rows"] += int(r.get("n_rows") or 0)
    return [Section("human", "Human scores", "imported_scores.html", dict(
        imported, conditions=[c for c in conditions if c],
        rows=[dict(r, scores=[r["scores"].get(c) for c in conditions]) for r in rows.values()]))]


def learned_weights(a: Assembled) -> list[Section]:
    """The learned SAUCD weights and each leave-one-object-out fold's held-out SROCC."""
    if a.weights is None:
        return []
    folds = [{"object": obj, "weighted": (fold.get("heldout") or {}).get("srocc"),
              "plain": (fold.get("heldout_saucd") or {}).get("srocc")}
             for obj, fold in a.weights.get("looo", {}).items()]
    return [Section("weights", "Learned weights (human-adjusted SAUCD)", "weights.html", {
        "figure": _figure(a, "weights", "Learned SAUCD weight at each knot: the fit on all "
                          "objects and every leave-one-object-out fold"),
        "folds": folds})]


def dataset(a: Assembled) -> list[Section]:
    """The mesh-quality table of the dataset and the contact sheets."""
    frame = quality.table(a.dataset.info)
    return [Section("dataset", "Dataset", "dataset.html", {
        "columns": list(quality.COLUMNS.values()),
        "rows": [{"mesh": str(row["mesh"]),
                  "cells": [quality.cell_text(c, row[c]) for c in quality.COLUMNS]}
                 for _, row in frame.iterrows()],
        "contact_sheets": [_figure(a, f"contact_{obj}", f"{obj}: the reference and its "
                                   "distorted meshes, one row per distortion kind, levels 1 "
                                   "to 4") for obj in a.dataset.objects]
        if a.contact_sheets else []})]


def per_object(a: Assembled) -> list[Section]:
    """Each scored object's scatter plots and spectra."""
    if not a.drawn:
        return []
    return [Section("objects", "Per object", "objects.html", {"objects": [
        {"name": obj,
         "scatter": _figure(a, f"scatter_{obj}", f"{obj}: each metric's value against the "
                            "human score, one panel per metric, coloured by distortion kind"),
         "spectra": _figure(a, f"spectra_{obj}", f"{obj}: normalized spectrum of the "
                            "reference against one mesh of each distortion kind at level 2")
         if a.spectra else None}
        for obj in a.drawn]})]


def files(a: Assembled) -> list[Section]:
    """The figures that could not be drawn and the machine-readable files."""
    return [Section("files", None, "files.html",
                    {"problems": a.summary["figure_problems"]})]


SECTIONS: list[Callable[[Assembled], list[Section]]] = [
    overview, direction, viewing_conditions, metrics, criterion_tables, pooled_correlations,
    shared_geometry,
    paired_tests, levels_unknown, per_kind, monotonicity, spectra_warnings, human_scores,
    imported_scores, learned_weights, dataset, per_object, files]


def sections(a: Assembled) -> list[Section]:
    """Every section of the page, in order."""
    return [section for builder in SECTIONS for section in builder(a)]
