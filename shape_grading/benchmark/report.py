"""``shape-grading report``: the report's assembly — correlation tables, counts, figures,
``report.json`` — and its page ``index.html`` (docs/report.md).

Inputs: the dataset folder, the measure table, the human scores and optionally the
``train-weights`` folder holding ``heldout_scores.csv``. Each defaults to where the single
commands or ``run`` put it (:func:`shape_grading.run.pipeline_path`): ``DATASET/measure/
metrics.csv``, ``DATASET/human/human_scores.csv`` and ``DATASET/weights``, or ``OUT/...`` for a
dataset that ``run`` built in ``OUT/dataset``.

What each metric's row is (its label, how its values were obtained, notes) is a record of
:mod:`shape_grading.benchmark.report_metrics` (the ``saucd_weighted`` row uses only held-out
predictions).

Outputs in ``OUT``: ``benchmark.csv`` (the tidy table, with ``observers`` and ``external``
columns),
``tables/{criterion}.md|.tex|.csv``, ``pooled.csv`` and ``tables/pooled_{criterion}.*`` (the
correlations over every stimulus, and per kind: :mod:`shape_grading.benchmark.pooled`),
``kinds.csv`` (per-kind breakdown; like ``monotonicity.csv`` not written when an imported table
gave no levels), ``paired_tests.csv``,
``dataset_quality.csv`` (the mesh-quality table of :mod:`shape_grading.dataset.quality`),
``monotonicity.csv`` (per metric, object and kind: Spearman of badness with distortion level),
``warnings.csv`` (every mesh whose SAUCD spectra measure flagged as ill-conditioned),
``figures/*.png`` with an ``.svg`` twin of each, ``report.json`` (counts and settings) and
``index.html`` (every image with alt text, linked to its SVG). When any score
came from simulated observers every table and the page say so at the top.

Every measured object must have human scores (an unscored object would count as 0 in every
average); with ``allow_missing`` the unscored objects are left out and every table says over how
many objects it averages.

Conventions of published tables (:class:`Conventions`): scores with viewing conditions are
reported per condition and pooled over them, or averaged (:mod:`.conditions`); the reference
rated as a stimulus (level 0) joins the correlations with ``reference_as_stimulus``; the pooled
tables add named sets of kinds; their bootstrap resamples objects or stimuli within objects
(:mod:`.pooled`).

This module computes; the page is a list of sections (:mod:`shape_grading.benchmark.
report_sections` builds each section's context from :class:`~shape_grading.benchmark.
report_sections.Assembled`, :mod:`shape_grading.benchmark.report_page` renders them with the
Jinja2 templates). A new result reaches the page as a field of ``Assembled`` filled here and a
section that shows it; a new ``report.json`` field is a new key of ``summary`` (the existing
ones keep their form).
"""
from __future__ import annotations

import json
import math
import time
from concurrent.futures import as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from tqdm import tqdm

from ..dataset import quality
from ..dataset.reader import Dataset
from ..errors import ShapeGradingError
from ..executors import local_executor
from ..fileio import write_json, write_text
from ..outputs import (CONDITION, MEASURE_TABLE, REFERENCE_LEVEL, SCORES_TABLE, SIMULATION_FILE,
                       WEIGHTS_DIR, pipeline_path, read_human_scores, read_measure_table,
                       recorded_directions)
from . import figures, levels, pooled, ranking, report_page, tables
from .conditions import MODES as CONDITION_MODES
from .conditions import Scope, folder, scopes
from .correlation import CRITERIA, Benchmark, scored_objects
from .distinct_geometry import collapse, geometry_counts
from .imported_scores import description as imported_description
from .imported_scores import direction_warning, missing_design
from .monotonicity import (monotonicity, monotonicity_summary, not_applicable_kinds,
                           warned_meshes)
from .pooled_tables import caption as pooled_caption
from .pooled_tables import write_pooled_tables
from .render import contact_sheet
from .report_metrics import WEIGHTED, metric_records, row_labels, with_heldout
from .report_sections import Assembled, sections
from .train import HELDOUT_FILE

def observers_note(provenance: dict, simulation: dict | None) -> str | None:
    """None for human observers, else a one-line description of the simulated observers."""
    if provenance.get("observers") != "simulated observers":
        return None
    details = []
    if simulation:
        oracle = simulation.get("oracle")
        details.append("oracle: distortion level" if oracle == "levels" else f"oracle: {oracle}")
        if "noise" in simulation:
            details.append(f"noise σ = {simulation['noise']:g}")
    n = (simulation or {}).get("subjects", provenance.get("n_subjects"))
    if n:
        details.append(f"{n} subjects")
    return "simulated observers" + (f" ({', '.join(details)})" if details else "")


def scores_source(provenance: dict) -> str | None:
    """Where human scores came from, in one line, when their sidecar says (imported tables,
    the published release); None otherwise (e.g. this project's own study)."""
    source = provenance.get("source")
    if source == "import-scores":
        mapping = provenance.get("mapping") or {}
        tables = ", ".join(f"{t.get('name')} (sha256 {str(t.get('sha256'))[:12]})"
                           for t in provenance.get("tables") or [])
        sign = ("higher is better" if provenance.get("higher_is_better", True) else
                "lower is better in the table, miu = -score")
        scale = provenance.get("scale")
        grouped = provenance.get("grouped")
        parts = [f"column {mapping.get('score')!r}", sign]
        if scale:
            parts.append(f"scale {scale[0]:g}..{scale[1]:g}")
        if grouped:
            parts.append(f"averaged over {', '.join(grouped['by'])} "
                         f"({'/'.join(map(str, grouped['rows_per_mesh']))} rows per mesh)")
        return f"imported human scores from {tables}: {'; '.join(parts)}"
    if source == "official":
        return (f"the published Shape Grading release ({provenance.get('published')}, sha256 "
                f"{str(provenance.get('published_sha256'))[:12]})")
    return None


def rejections_note(provenance: dict) -> str | None:
    """How many complete sessions each screening rule rejected, in one line, when the scores'
    sidecar says (the study's own scores); None otherwise."""
    rules = provenance.get("rejections")
    n = provenance.get("n_sessions") or {}
    if not rules:
        return None
    parts = [f"{rules['catch_trials']['sessions']} for catch trials "
             f"({rules['catch_trials']['rule']})"]
    if rules["response_time"]["rule"]:
        parts.append(f"{rules['response_time']['sessions']} for response time "
                     f"({rules['response_time']['rule']})")
    parts.append(f"{rules['error']['sessions']} by the screening error")
    return (f"{n.get('counted')} of {n.get('complete')} complete sessions counted; rejected: "
            + ", ".join(parts))


def observers_line(provenance: dict, human: pd.DataFrame) -> dict:
    """Who scored the meshes, with counts, in one line: ``{"kind", "line"}``, ``kind`` one of
    "simulated", "simulated and people", "imported MOS" (or "imported DMOS"), "people";
    ``human`` the score rows the report uses (a mesh scored in several conditions counts once;
    reference stimuli, level 0, are counted apart)."""
    keys = human[["object", "kind", "level"]].drop_duplicates()
    references = int((keys["level"] == REFERENCE_LEVEL).sum())
    meshes = (f"{len(keys) - references} meshes "
              + (f"and {references} reference stimul{'us' if references == 1 else 'i'} "
                 if references else "")
              + f"of {human['object'].nunique()} objects scored")
    if CONDITION in human:
        n = human[CONDITION].nunique()
        meshes += f", in {n} viewing condition{'s' * (n != 1)}"
    source = provenance.get("source")
    if source == "import-scores":
        names = [str(t.get("name")) for t in provenance.get("tables") or []]
        kind = f"imported {provenance.get('score_kind') or 'MOS'}"    # or DMOS
        return {"kind": kind,
                "line": f"{kind} — {len(names)} table{'s' * (len(names) != 1)} "
                        f"({', '.join(names)}), {meshes}"}
    if source == "official":
        return {"kind": "people", "line": "people — the published Shape Grading release (its "
                                          f"mean score per mesh), {meshes}"}
    n, simulated = provenance.get("n_subjects"), provenance.get("n_subjects_simulated") or 0
    kind = "people"
    if provenance.get("observers") == "simulated observers":
        kind = "simulated and people" if n and simulated < n else "simulated"
    parts = []
    if n:
        parts.append(f"{simulated} simulated and {n - simulated} human subjects"
                     if kind == "simulated and people" else
                     f"{n} {'simulated ' if kind == 'simulated' else ''}subject"
                     f"{'s' * (n != 1)}")
    sessions = provenance.get("n_sessions") or {}
    if sessions.get("counted") is not None:
        parts.append(f"{sessions['counted']} of {sessions.get('complete')} complete sessions "
                     "counted")
    return {"kind": kind, "line": f"{kind} — {', '.join(parts + [meshes])}"}


def _paired_tests(bench: Benchmark, ranked: list[str]) -> pd.DataFrame:
    """Every ordered pair of the ``ranked`` metrics that the paired test can compare."""
    rows = []
    for a in ranked:
        for b in ranked:
            if a == b or not bench.n_boot:
                continue
            try:
                rows.append(bench.paired_test(a, b, "srocc"))
            except ValueError:  # not scored on the same meshes of every object
                continue
    return pd.DataFrame(rows, columns=["a", "b", "criterion", "diff", "ci_low", "ci_high",
                                       "p_value"])


@dataclass(frozen=True)
class Conventions:
    """How a published table computed its correlations, as the report should: which viewing
    conditions (``conditions``: a mode of :data:`.conditions.MODES`; ``condition``: one
    condition alone), whether the reference rated as a stimulus counts
    (``reference_as_stimulus``), the named sets of kinds of the pooled tables (``kind_sets``)
    and what their bootstrap resamples (``pooled_unit``: ``objects`` or ``stimuli``)."""

    conditions: str = "each"
    condition: str | None = None
    reference_as_stimulus: bool = False
    kind_sets: tuple[pooled.KindSet, ...] = ()
    pooled_unit: str = "stimuli"

    def record(self) -> dict:
        """The conventions as ``report.json`` records them (its ``conventions``)."""
        return {"reference_as_stimulus": self.reference_as_stimulus,
                "kind_sets": [{"name": k.name, "kinds": list(k.kinds),
                               "excluded": list(k.excluded)} for k in self.kind_sets],
                "pooled_bootstrap": self.pooled_unit}


def report(dataset, out, measure=None, scores=None, weights_dir=None, n_boot: int = 1000,
           seed: int = 0, contact_sheets: bool = True, progress: bool = True,
           draw: bool = True, allow_missing: bool = False, jobs: int = 1, pool=None,
           distinct_geometry: bool = False, conventions: Conventions | None = None) -> Path:
    """Write the report into ``out``; return the path of its ``index.html``.

    ``draw=False`` skips every figure (tables and page only); ``contact_sheets=False`` only the
    rendered contact sheets; ``allow_missing`` averages over the objects that have scores;
    ``distinct_geometry``: meshes of one geometry count once (:mod:`.distinct_geometry`);
    ``jobs``: worker processes that draw the objects' figures while the tables are computed
    (1 = all in this process, one after another), or a running executor ``pool`` to draw on;
    ``conventions``: :class:`Conventions` (viewing conditions, the reference as a stimulus,
    sets of kinds, the pooled bootstrap). With conditions reported ``each``, one more report
    per condition is written in ``out/conditions/{name}/`` (their per-object figures are the
    scatter plots only: the spectra and contact sheets do not change with the condition).
    """
    conventions = conventions or Conventions()
    if conventions.pooled_unit not in pooled.UNITS:
        raise ShapeGradingError(f"--pooled-bootstrap {conventions.pooled_unit!r}: one of "
                                f"{', '.join(pooled.UNITS)}")
    src = _inputs(dataset, measure, scores, weights_dir, conventions.reference_as_stimulus)
    top, per_condition = scopes(src.human, conventions.conditions, conventions.condition,
                                src.scores)
    out = Path(out)
    links = [{"condition": s.condition, "href": f"{folder(s.condition, s.names)}/index.html"}
             for s in per_condition]
    with local_executor(jobs, pool) as running:
        index = _write_report(running, src, out, n_boot, seed, contact_sheets, progress, draw,
                              allow_missing, distinct_geometry, conventions, top, links)
        for scope, link in zip(per_condition, links):
            _write_report(running, src, out / Path(link["href"]).parent, n_boot, seed, False,
                          progress, draw, allow_missing, distinct_geometry, conventions, scope,
                          [], parent="../../index.html")
    return index


def _object_figures(bench: Benchmark, ds: Dataset, obj: str, fig_dir: Path, labels: dict,
                    note: str, cache_dir, contact_sheets: bool, spectra: bool = True
                    ) -> list[str]:
    """Draw one object's scatter plots, spectra and contact sheet; return the problems met."""
    figures.scatter_object(bench, obj, fig_dir / f"scatter_{obj}.png", labels, note)
    problems = []
    try:
        if spectra:
            figures.spectra_object(ds, obj, fig_dir / f"spectra_{obj}.png", cache_dir=cache_dir)
    except (ValueError, MemoryError, ShapeGradingError) as exc:
        problems.append(f"spectra of {obj}: {exc}")
    if contact_sheets:
        contact_sheet(ds, obj, fig_dir / f"contact_{obj}.png")
    return problems


@dataclass(frozen=True)
class _Inputs:
    """What the report reads: the dataset, the paths it read, ``measure.json`` (``info``) and
    the directions it records, the human scores and their provenance (the sidecar), the
    simulation record and the learned weights (``weights.json``) when there are some."""
    ds: Dataset
    measure: Path
    scores: Path
    weights_dir: Path | None
    info: dict
    lower: dict
    human: pd.DataFrame
    provenance: dict
    simulation: dict | None
    weights: dict | None


def _inputs(dataset, measure, scores, weights_dir, references: bool = False) -> _Inputs:
    """The report's inputs, each where the single commands or ``run`` put it unless given;
    the score rows of reference stimuli (level 0) only with ``references``."""
    ds = Dataset(dataset)
    measure = Path(measure) if measure else pipeline_path(ds.root, MEASURE_TABLE)
    scores = Path(scores) if scores else pipeline_path(ds.root, SCORES_TABLE)
    if weights_dir is None and pipeline_path(ds.root, WEIGHTS_DIR).is_dir():
        weights_dir = pipeline_path(ds.root, WEIGHTS_DIR)
    weights_dir = Path(weights_dir) if weights_dir else None
    info_path = measure.parent / "measure.json"
    if not info_path.is_file():
        raise ShapeGradingError(f"{info_path}: missing; beside {measure.name} it records each "
                                "metric's direction and settings ('shape-grading measure' and "
                                "'import-values' write it)")
    info = json.loads(info_path.read_text())
    human, provenance = read_human_scores(scores, references=references)
    if references and not (human["level"] == REFERENCE_LEVEL).any():
        raise ShapeGradingError(f"{scores}: --reference-as-stimulus: the scores rate no "
                                "reference (no rows at level 0: an imported table's rows whose "
                                "rated mesh is the reference)")
    return _Inputs(ds, measure, scores, weights_dir, info, recorded_directions(info), human,
                   provenance, _json(scores.parent / SIMULATION_FILE),
                   _json(weights_dir / "weights.json") if weights_dir else None)


def _json(path: Path) -> dict | None:
    return json.loads(path.read_text()) if path.is_file() else None


def _geometry(ds: Dataset, table: pd.DataFrame, human: pd.DataFrame, distinct: bool
              ) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
    """(measure table, human scores, report.json's ``geometry``): over distinct geometries when
    ``distinct``, else unchanged; the record has the per-object counts either way."""
    counts = geometry_counts(ds.info)
    record = {"per_object": counts.to_dict(orient="records"),
              "stimuli": int(counts["stimuli"].sum()), "distinct": int(counts["distinct"].sum()),
              "distinct_geometry": None}
    if distinct:
        table, human, record["distinct_geometry"] = collapse(table, human, ds.info)
    record["rows"] = ("one row per distinct geometry (--distinct-geometry)" if distinct else
                      "every rated mesh is a row, also where several share a geometry")
    return table, human, record


def _write_pooled(bench: Benchmark, ds: Dataset, table: pd.DataFrame, out: Path, n_boot: int,
                  seed: int, note, labels: dict, footer: str | None, conventions: Conventions
                  ) -> tuple[pd.DataFrame, dict[str, dict[str, Path]]]:
    """The pooled correlations (all stimuli, per kind in the dataset's order, per named set of
    kinds; per condition and over all conditions): ``pooled.csv`` and
    ``tables/pooled_{criterion}.*``; the tidy table and the table files."""
    stimuli = pooled.stimulus_table(bench)
    order = list(dict.fromkeys(m.kind for m in ds.meshes if not m.reference))
    tidy = pooled.pooled(stimuli, pooled.table_groups(stimuli, conventions.kind_sets, order),
                         n_boot=n_boot, seed=seed, unit=conventions.pooled_unit,
                         not_applicable=pooled.not_applicable_kinds(table))
    write_text(out / "pooled.csv", tidy.assign(observers=note or "human").to_csv(
        index=False, float_format="%.6f"))
    written = {}
    if len(tidy):
        written = write_pooled_tables(tidy, out / "tables", CRITERIA, note, labels, " ".join(
            filter(None, [pooled_caption(tidy, n_boot, conventions.pooled_unit), footer])))
    return tidy, written


def _pooled_summary(tidy: pd.DataFrame, n_boot: int, unit: str) -> dict:
    """report.json's ``pooled``: the groups with their sizes and every value with its interval."""
    def number(v):
        return round(float(v), 6) if np.isfinite(v) else None

    what = ("objects resampled, each with all its stimuli of the group" if unit == "objects"
            else "stimuli resampled within each object")
    return {"file": "pooled.csv", "bootstrap": {"replicates": n_boot, "unit": what},
            "groups": [{"condition": c, "group": g, "n": int(p["n"].iloc[0]),
                        "n_objects": int(p["n_objects"].iloc[0])}
                       for (c, g), p in tidy.groupby(["condition", "group"], sort=False)],
            "values": [{"condition": r.condition, "group": r.group, "metric": r.metric,
                        "criterion": r.criterion, "value": number(r.value),
                        "ci_low": number(r.ci_low), "ci_high": number(r.ci_high), "n": int(r.n),
                        "note": r.note}
                       for r in tidy.itertuples()]}


def _direction(pooled_tidy: pd.DataFrame, tidy: pd.DataFrame, provenance: dict) -> str | None:
    """The direction warning on the pooled SROCC over all stimuli (else the average SROCC)."""
    part = pooled.headline(pooled_tidy)
    part = part[(part["group"] == pooled.ALL) & (part["criterion"] == "srocc")]
    what = "pooled SROCC over all stimuli"
    if part.empty:
        part, what = tidy[(tidy["object"] == "average") & (tidy["criterion"] == "srocc")], \
            "average SROCC over objects"
    return direction_warning(part.set_index("metric")["value"], provenance, what)


def _write_report(pool, src: _Inputs, out: Path, n_boot, seed, contact_sheets, progress, draw,
                  allow_missing, distinct_geometry, conventions: Conventions, covered: Scope,
                  links: list[dict], parent: str | None = None) -> Path:
    """One report of the scores ``covered`` selects; ``links`` its per-condition reports,
    ``parent`` the report it is one condition of (its folder's path to that index.html)."""
    if n_boot < 0:
        raise ShapeGradingError(f"--bootstrap must be >= 0, got {n_boot}")
    started = time.perf_counter()
    ds = src.ds
    note = observers_note(src.provenance, src.simulation)
    source = scores_source(src.provenance)
    human = covered.select(src.human)
    table, special = with_heldout(read_measure_table(src.measure), src.weights_dir, src.info)
    if not conventions.reference_as_stimulus:
        table = table[table["level"] != REFERENCE_LEVEL]
    scored, unscored = scored_objects(list(dict.fromkeys(table["object"])), human,
                                      src.scores, allow_missing)
    table = table[table["object"].isin(scored)]
    scope = _scope(scored, unscored)
    table, scores_table, geometry = _geometry(ds, table, human, distinct_geometry)

    bench = Benchmark(table, scores_table, src.lower, n_boot=n_boot, seed=seed)
    if not any(cell.x.size for cell in bench.cells.values()):
        raise ShapeGradingError(f"{src.scores}: no mesh of {src.measure} has both a value and a "
                                f"human score (score objects: {sorted(set(src.human['object']))})")
    tidy = bench.table()
    counts = dict(_counts(tidy, bench), objects_without_scores=unscored)
    records = metric_records(bench.metrics, src.info, bench.lower_is_better, special, counts,
                             _unavailable_reasons(bench))
    labels = row_labels(records)
    fig_dir = out / "figures"
    contact_sheets = contact_sheets and draw
    cache_dir = src.info.get("spectrum_cache") or ds.root / "cache" / "spectra"
    drawn = _drawn(ds, unscored) if draw else []
    spectra = parent is None        # a condition's report: the scatter plots are its own
    drawing = [pool.submit(_object_figures, bench, ds, obj, fig_dir, labels, note or "",
                           cache_dir, contact_sheets, spectra)  # while the tables are computed
               for obj in drawn]

    observers = note or "human"
    external = {m for m, r in records.items() if r.external}
    write_text(out / "benchmark.csv", tidy.assign(
        observers=observers, external=tidy["metric"].isin(external)).to_csv(
        index=False, float_format="%.6f"))
    footer = " ".join(filter(None, [scope, f"Scores: {source}." if source else None,
                                    covered.line(), _reference_line(conventions, scores_table)]))
    written = tables.write_tables(tidy, out / "tables", CRITERIA, note, labels, footer or None)
    pooled_tidy, pooled_written = _write_pooled(bench, ds, table, out, n_boot, seed, note,
                                                labels, footer, conventions)
    omitted = missing_design(src.provenance)
    kinds = bench.kind_breakdown()
    if omitted:                     # levels numbered in table order: nothing to show
        kinds = kinds.iloc[:0]
    else:
        write_text(out / "kinds.csv", kinds.assign(observers=observers).to_csv(
            index=False, float_format="%.6f"))
    write_text(out / "dataset_quality.csv", quality.table(ds.info).to_csv(index=False))
    ranked = ranking.order(tidy)
    paired = _paired_tests(bench, ranked)
    write_text(out / "paired_tests.csv", paired.assign(observers=observers).to_csv(
        index=False, float_format="%.6f"))
    mono = monotonicity(table, src.lower)
    if omitted:
        mono = mono.iloc[:0]
    else:
        write_text(out / "monotonicity.csv", mono.to_csv(index=False, float_format="%.6f"))
    warned = warned_meshes(table)
    write_text(out / "warnings.csv", warned.to_csv(index=False))

    separated = ranking.separated_pairs(paired)
    tested = bool(len(paired))
    groups = ranking.groups(ranked, separated) if tested else []
    peers = ranking.not_separated_from(ranked[0], ranked, separated) if tested else []
    not_nested = levels.not_nested(ds.info)
    sizes = {}
    if draw:
        sizes["average_srocc"] = figures.average_srocc(tidy, fig_dir / "average_srocc.png",
                                                       labels, note or "", groups, peers)
        if (kinds["criterion"] == "srocc").any():
            figures.kinds_figure(kinds, fig_dir / "kinds_srocc.png", labels, note or "",
                                 marked=tuple(not_nested))
        if src.weights is not None:
            figures.weights_figure(src.weights, fig_dir / "weights.png")
        headline = pooled.headline(pooled_tidy)
        if headline["group"].nunique() > 1:
            sizes["pooled_srocc"] = figures.pooled_figure(
                headline, fig_dir / "pooled_srocc.png", labels, note or "",
                title=_pooled_title(headline, n_boot, conventions.pooled_unit))
    problems = []
    for future in tqdm(as_completed(drawing), total=len(drawing), desc="report figures",
                       unit="object", disable=not progress):
        problems += future.result()

    human = scores_table[scores_table["object"].isin(scored)]
    provenance_line = observers_line(src.provenance, human)
    mono_summary = monotonicity_summary(mono)
    summary = {"format": "shape-grading-report/1", "dataset": str(ds.root),
               "measure": str(src.measure), "scores": str(src.scores),
               "weights_dir": str(src.weights_dir) if src.weights_dir else None,
               "observers": observers, "scores_source": source,
               "screening": rejections_note(src.provenance),
               "saucd_weighted": (records[WEIGHTED].values if WEIGHTED in records
                                  else "not measured"),
               "bootstrap": {"replicates": n_boot, "seed": seed,
                             "unit": "meshes resampled within each object"},
               "conditions": dict(covered.record(), reports=links, parent=parent)
               if covered.names else None,
               "conventions": conventions.record(),
               "counts": counts, "figure_problems": problems,
               "monotonicity": {m: round(float(v), 6) for m, v in mono_summary["all"].items()},
               "warned_meshes": int(len(warned)),
               "human_scores": score_rows(human),
               "observers_provenance": provenance_line,
               "metric_records": {m: {"label": r.label, "values": r.values,
                                      "external": r.external, "notes": list(r.notes),
                                      **({"source": r.source} if r.external else {})}
                                  for m, r in records.items()},
               "ranking": {"order": ranked, "level": ranking.LEVEL,
                           "test": "paired bootstrap test of the average SROCC, two-sided, "
                                   "not corrected for the number of pairs",
                           "groups": [ranked[i:j + 1] for i, j in groups],
                           "not_separated_from_first": peers},
               "levels": {"not_nested": not_nested, "unrecorded": levels.unrecorded(ds.info)},
               "imported_scores": imported_description(src.provenance),
               "pooled": _pooled_summary(pooled_tidy, n_boot, conventions.pooled_unit),
               "direction_warning": _direction(pooled_tidy, tidy, src.provenance),
               "omitted": omitted, "geometry": geometry,
               "seconds": round(time.perf_counter() - started, 2)}
    write_json(out / "report.json", summary)
    index = out / "index.html"
    assembled = Assembled(
        out=out, dataset=ds, records=records, tidy=tidy, kinds=kinds, paired=paired,
        ranked=ranked, tested=tested, groups=groups, peers=peers, monotonicity=mono_summary,
        not_applicable=not_applicable_kinds(table), warned=warned, not_nested=not_nested,
        written=written, summary=summary, observers=provenance_line,
        simulation=src.simulation, weights=src.weights, note=note, scope=scope, draw=draw,
        drawn=drawn, contact_sheets=contact_sheets, figures=sizes, pooled=pooled_tidy,
        pooled_written=pooled_written, spectra=spectra,
        reference=_reference_line(conventions, scores_table))
    write_text(index, report_page.render(sections(assembled), note))
    return index


SCORE_COLUMNS = ["miu", "std", "n_sessions", "bt", "bt_ci_low", "bt_ci_high",
                 "jod", "jod_ci_low", "jod_ci_high", "score", "n_rows", "stimulus", "condition",
                 "n_conditions"]


def score_rows(human: pd.DataFrame) -> list[dict]:
    """Per mesh: object, kind, level and those of SCORE_COLUMNS the scores table has (NaN → None)."""
    columns = ["object", "kind", "level"] + [c for c in SCORE_COLUMNS if c in human.columns]
    return [{c: (None if isinstance(v, float) and not math.isfinite(v) else
                 v.item() if hasattr(v, "item") else v) for c, v in row.items()}
            for row in human[columns].to_dict(orient="records")]


def _reference_line(conventions: Conventions, human: pd.DataFrame) -> str | None:
    """The sentence saying the reference rated as a stimulus is counted, or None."""
    if not conventions.reference_as_stimulus:
        return None
    n = int((human["level"] == REFERENCE_LEVEL).sum())
    return (f"The reference counts as a stimulus (--reference-as-stimulus): {n} score rows at "
            "level 0 of their kind, with each metric's value for the reference against itself.")


def _pooled_title(headline: pd.DataFrame, n_boot: int, unit: str) -> str:
    condition = str(headline["condition"].iloc[0]) if len(headline) else ""
    where = ("all conditions" if condition == pooled.ALL else
             f"condition {condition}" if condition else "")
    boot = (f"95 % intervals from {n_boot} resamples of the "
            + ("objects" if unit == "objects" else "stimuli within objects") if n_boot
            else "no intervals (--bootstrap 0)")
    return "Pooled SROCC per group of stimuli" + (f", {where}" if where else "") + f" ({boot})"


def _scope(scored: list[str], unscored: list[str]) -> str | None:
    """The sentence saying which objects the averages cover (None when all have scores)."""
    if not unscored:
        return None
    return (f"Averages over the {len(scored)} of {len(scored) + len(unscored)} objects with human "
            f"scores (none for {', '.join(unscored)}).")


def _drawn(ds: Dataset, unscored: list[str]) -> list[str]:
    """The dataset's objects that get per-object figures: those with human scores."""
    return [o for o in ds.objects if o not in unscored]


def _unavailable_reasons(bench: Benchmark) -> dict[str, str]:
    """Metric → its "unavailable: …" reason, for the metrics unavailable on every object."""
    return {m: bench.cells[m, bench.objects[0]].unavailable for m in bench.metrics
            if all(bench.cells[m, o].unavailable for o in bench.objects)}


def _counts(tidy: pd.DataFrame, bench: Benchmark) -> dict:
    per_object = tidy[tidy["object"] != "average"]
    return {
        "n_a": {c: int(per_object[per_object["criterion"] == c]["n_na"].sum()) for c in CRITERIA},
        "unavailable_metrics": sorted({m for m in bench.metrics
                                       if all(bench.cells[m, o].unavailable
                                              for o in bench.objects)}),
        "missing_meshes": {m: int(sum(bench.cells[m, o].n_missing for o in bench.objects
                                      if not bench.cells[m, o].unavailable))
                           for m in bench.metrics},
        "not_applicable": {m: {"meshes": int(sum(bench.cells[m, o].n_not_applicable
                                                 for o in bench.objects)),
                               "reason": next(bench.cells[m, o].not_applicable
                                              for o in bench.objects
                                              if bench.cells[m, o].n_not_applicable)}
                           for m in bench.metrics
                           if any(bench.cells[m, o].n_not_applicable for o in bench.objects)},
        "objects": len(bench.objects),
    }


def add_arguments(parser) -> None:
    """The options of ``shape-grading report``, added to ``parser``."""
    parser.add_argument("--dataset", required=True, help="dataset folder")
    parser.add_argument("--measure", help="metrics table (default DATASET/measure/metrics.csv, "
                        "or OUT/measure/metrics.csv for a dataset that 'run' built in OUT/dataset)")
    parser.add_argument("--scores", help="human_scores.csv (default DATASET/human/"
                        "human_scores.csv, or OUT/human/human_scores.csv for a dataset that "
                        "'run' built)")
    parser.add_argument("--weights-dir", help="train-weights output folder with "
                        f"{HELDOUT_FILE} (default DATASET/weights if present, or OUT/weights "
                        "for a dataset that 'run' built)")
    parser.add_argument("--out", required=True, help="report folder")
    parser.add_argument("--bootstrap", type=int, default=1000,
                        help="bootstrap replicates (default 1000; 0 = no intervals)")
    parser.add_argument("--seed", type=int, default=0, help="bootstrap seed (default 0)")
    parser.add_argument("--no-contact-sheets", action="store_true",
                        help="skip rendering the contact sheets")
    parser.add_argument("--no-figures", action="store_true",
                        help="tables and page only, no figures")
    parser.add_argument("--allow-missing", action="store_true",
                        help="average over the objects that have human scores (default: an "
                        "object without scores is an error)")
    parser.add_argument("--distinct-geometry", action="store_true",
                        help="correlate over distinct geometries: meshes that share one (colour- "
                        "or texture-only variants) count once, with their mean score (default: "
                        "every rated mesh is a row)")
    parser.add_argument("--jobs", type=int, default=1,
                        help="worker processes drawing the objects' figures while the tables are "
                        "computed (default 1)")
    parser.add_argument("--conditions", choices=CONDITION_MODES, default="each",
                        help="scores with viewing conditions: 'each' (default) reports them "
                        "pooled over the conditions and writes one more report per condition in "
                        "OUT/conditions/NAME; 'pooled' the first only; 'average' averages each "
                        "stimulus's scores over its conditions first")
    parser.add_argument("--condition", metavar="NAME",
                        help="the report of this one viewing condition alone")
    parser.add_argument("--reference-as-stimulus", action="store_true",
                        help="count the reference rated as a stimulus (the table's rows whose "
                        "rated mesh is the reference, level 0 of their kind) with each metric's "
                        "value for the reference against itself, as tables computed that way do")
    parser.add_argument("--kind-set", action="append", default=[], metavar="NAME=KIND,KIND",
                        help="a group of the pooled tables pooling those kinds; NAME=-KIND pools "
                        "every kind but KIND (e.g. noSimp=-Simp); repeatable")
    parser.add_argument("--pooled-bootstrap", choices=pooled.UNITS, default="stimuli",
                        help="what the pooled correlations' bootstrap resamples: 'objects' "
                        "(default: each drawn object brings all its stimuli) or 'stimuli' "
                        "within each object")


def main(args) -> int:
    """Run ``shape-grading report`` with the parsed ``args``; the exit status."""
    conventions = Conventions(args.conditions, args.condition, args.reference_as_stimulus,
                              tuple(pooled.KindSet.parse(k) for k in args.kind_set),
                              args.pooled_bootstrap)
    index = report(args.dataset, args.out, args.measure, args.scores, args.weights_dir,
                   args.bootstrap, args.seed, not args.no_contact_sheets,
                   draw=not args.no_figures, allow_missing=args.allow_missing, jobs=args.jobs,
                   distinct_geometry=args.distinct_geometry, conventions=conventions)
    print(index)
    return 0
