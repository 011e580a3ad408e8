"""The pipeline's output layout: where ``run`` writes each stage's files under ``OUT``, and the
readers of the tables that more than one stage reads (the measure table, the human scores).

Layout of ``OUT`` (default ``out/{profile}``)::

    dataset/                 built here unless --dataset is given
    measure/                 metrics.csv, knot_masses.csv, measure.json
    judgments.sqlite         a judgment database of your own (e.g. from the browser study)
    simulated/judgments.sqlite   simulated sessions, when no human scores exist
    human/                   human_scores.csv (+ .json sidecar; simulation.json if simulated)
    weights/                 weights.json, heldout_scores.csv
    report/                  index.html, tables/, figures/
    run-state.json           which steps ran on which inputs

The file formats are in docs/formats.md.
"""
from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

import metrics

from .errors import ShapeGradingError

STATE_FILE = "run-state.json"
MEASURE_TABLE = Path("measure", "metrics.csv")  # under OUT
SCORES_TABLE = Path("human", "human_scores.csv")  # under OUT
WEIGHTS_DIR = Path("weights")                     # under OUT
SIMULATION_FILE = "simulation.json"  # beside simulated human scores: how they were simulated


def pipeline_path(dataset, relative) -> Path:
    """Where a pipeline output of a dataset folder is: ``DATASET/relative`` (where the single
    commands write by default) when it exists; else, for a dataset that ``run`` built
    (``OUT/dataset`` beside ``OUT/run-state.json``), ``OUT/relative`` when that exists; else
    ``DATASET/relative`` (absent). ``relative`` is e.g. MEASURE_TABLE, SCORES_TABLE, WEIGHTS_DIR.
    """
    root = Path(dataset)
    own, runs = root / relative, root.parent / relative
    if not own.exists() and (root.parent / STATE_FILE).is_file() and runs.exists():
        return runs
    return own


MEASURE_COLUMNS = ["object", "kind", "level", "metric", "value", "seconds", "error"]
HUMAN_COLUMNS = ["object", "kind", "level", "miu"]
CONDITION = "condition"   # optional column of human_scores.csv: the row's viewing condition
REFERENCE_LEVEL = 0       # the level of a reference stimulus (the reference itself, rated)


def recorded_directions(info: dict) -> dict[str, bool]:
    """metric → lower_is_better as ``measure.json`` (parsed into ``info``) records it."""
    return {m: bool(v["lower_is_better"]) for m, v in info.get("metrics", {}).items()}


def metric_directions(names, recorded: dict[str, bool] | None = None) -> dict[str, bool]:
    """metric → lower_is_better: from ``recorded`` where it says, else the metrics registry;
    ValueError for a metric neither knows."""
    out = {}
    for m in names:
        if recorded is not None and m in recorded:
            out[m] = bool(recorded[m])
            continue
        try:
            out[m] = bool(metrics.get(m).lower_is_better)
        except (KeyError, ValueError):
            raise ValueError(f"metric {m!r}: direction unknown (pass lower_is_better)") from None
    return out


def read_measure_table(path) -> pd.DataFrame:
    """``metrics.csv`` (or ``.parquet``) written by ``measure``; ``error`` "" when fine."""
    path = Path(path)
    if not path.is_file():
        raise ShapeGradingError(f"{path}: no measure table here (run 'shape-grading measure')")
    table = pd.read_parquet(path) if path.suffix == ".parquet" else pd.read_csv(
        path, keep_default_na=False, na_values=["", "nan", "NaN"])
    missing = [c for c in MEASURE_COLUMNS if c not in table.columns]
    if missing:
        raise ShapeGradingError(f"{path}: missing columns {missing}")
    table["error"] = error_text(table["error"])
    if "warning" in table.columns:      # conditioning warnings of SAUCD cells, "" when fine
        table["warning"] = error_text(table["warning"])
    numeric_columns(table, ["level", "value"], path)
    table["level"] = table["level"].astype(int)
    return table


def error_text(errors: pd.Series) -> pd.Series:
    """The ``error`` column as strings, "" where empty (CSV readers give NaN there)."""
    return errors.astype(object).where(errors.notna(), "").astype(str)


def numeric_columns(table: pd.DataFrame, columns, path) -> None:
    """Convert columns to numbers in place, or a ShapeGradingError naming file, column, row."""
    for col in columns:
        converted = pd.to_numeric(table[col], errors="coerce")
        bad = converted.isna() & table[col].notna()
        if bad.any():
            row = int(bad.to_numpy().argmax())
            raise ShapeGradingError(f"{path}: column {col!r}, row {row + 2}: not a number "
                                    f"({table[col].iloc[row]!r})")
        table[col] = converted


def read_human_scores(path, references: bool = False) -> tuple[pd.DataFrame, dict]:
    """``human_scores.csv`` and its provenance (the ``human_scores.json`` sidecar, if any).

    The provenance dict always has ``observers``: "simulated observers" when any row (or the
    sidecar) says so, else "human". Rows of reference stimuli (level 0: the reference itself,
    rated) are dropped unless ``references``. A ``condition`` column, when there is one, makes
    each (mesh, condition) a row (:func:`average_conditions` gives one row per mesh).
    """
    path = Path(path)
    if not path.is_file():
        raise ShapeGradingError(f"{path}: no human scores here (run 'shape-grading scores')")
    scores = pd.read_csv(path)
    missing = [c for c in HUMAN_COLUMNS if c not in scores.columns]
    if missing:
        raise ShapeGradingError(f"{path}: missing columns {missing}")
    numeric_columns(scores, ["level", "miu"], path)
    if scores["level"].isna().any():
        raise ShapeGradingError(f"{path}: a row has no level")
    scores["level"] = scores["level"].astype(int)
    if CONDITION in scores:
        scores[CONDITION] = scores[CONDITION].astype(str)
    _refuse_duplicates(scores, path)
    if not references:
        scores = scores[scores["level"] != REFERENCE_LEVEL].reset_index(drop=True)
    sidecar = path.with_suffix(".json")
    info = {}
    if sidecar.is_file():
        try:
            info = json.loads(sidecar.read_text())
        except json.JSONDecodeError as exc:
            raise ShapeGradingError(f"{sidecar}: not valid JSON ({exc})") from None
    simulated = info.get("observers") == "simulated observers" or (
        "observers" in scores and (scores["observers"] == "simulated observers").any())
    info["observers"] = "simulated observers" if simulated else "human"
    return scores, info


def average_conditions(scores: pd.DataFrame) -> pd.DataFrame:
    """One row per mesh: ``miu`` and ``score`` averaged over its conditions (as ``--group-by``
    averages rows), ``n_rows`` summed, ``n_conditions`` counted; unchanged without a
    ``condition`` column."""
    if CONDITION not in scores:
        return scores
    keys = ["object", "kind", "level"]
    means = {c: "mean" for c in ("miu", "score") if c in scores}
    first = {c: "first" for c in scores.columns if c not in (*keys, *means, CONDITION, "n_rows")}
    agg = {**first, **means, **({"n_rows": "sum"} if "n_rows" in scores else {})}
    out = scores.groupby(keys, sort=False).agg(agg)
    out["n_conditions"] = scores.groupby(keys, sort=False)[CONDITION].nunique()
    return out.reset_index()[[c for c in scores.columns if c != CONDITION] + ["n_conditions"]]


def _refuse_duplicates(scores: pd.DataFrame, path) -> None:
    """ShapeGradingError naming the meshes scored twice and their rows (file line numbers)."""
    keys = ["object", "kind", "level"] + ([CONDITION] if CONDITION in scores else [])
    twice = scores[scores.duplicated(keys, keep=False)]
    if twice.empty:
        return
    groups = [f"{'_'.join(map(str, key[:3]))}"
              + (f" in condition {key[3]}" if len(key) > 3 else "")
              + f" (rows {', '.join(str(i + 2) for i in rows.index)})"
              for key, rows in twice.groupby(keys, sort=False)]
    more = f" and {len(groups) - 3} more" if len(groups) > 3 else ""
    raise ShapeGradingError(f"{path}: duplicate score rows for {'; '.join(groups[:3])}{more}")
