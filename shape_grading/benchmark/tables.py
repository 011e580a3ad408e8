"""The paper's tables from the tidy correlation table: Markdown, LaTeX and CSV (docs/tournament.md (From scores to the report)).

One table per criterion: rows = metrics, columns = objects + ``average``. The best value of each
column (the highest signed correlation; ties all marked) is bold in Markdown and LaTeX. An
undefined correlation shows as ``n/a``, a metric that could not run as ``unavailable``. A metric
that is not defined for some meshes (``metrics.MetricNotApplicable``) is correlated on the others;
the footer names it, says on how many meshes and why, and its cells without any defined mesh show
``n/a``.

Provenance note (e.g. "simulated observers (oracle: …)"): the Markdown heading line and the LaTeX
caption (plus a leading ``%`` comment) carry it; the CSV carries it in a last ``observers``
column on every row ("human" for real observers), so the file stays a plain machine-readable
table (``pandas.read_csv`` reads ``n/a`` as NaN). A ``scope`` sentence (e.g. which objects the
average covers) ends the Markdown footer, the LaTeX caption and the HTML note.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..fileio import write_text
from .correlation import NOT_APPLICABLE

TITLES = {"plcc": "PLCC", "srocc": "SROCC", "krocc": "KROCC",
          "plcc_logistic": "PLCC after the VQEG 5-parameter logistic fit"}
DIGITS = 3


def criterion_table(tidy: pd.DataFrame, criterion: str) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(values, notes): metric × (objects…, average), in the tidy table's order."""
    part = tidy[tidy["criterion"] == criterion]
    metrics = list(dict.fromkeys(part["metric"]))
    columns = [o for o in dict.fromkeys(part["object"]) if o != "average"] + ["average"]
    values = part.pivot(index="metric", columns="object", values="value").reindex(
        index=metrics, columns=columns)
    notes = part.pivot(index="metric", columns="object", values="note").reindex(
        index=metrics, columns=columns).fillna("")
    return values, notes


def best_mask(values: pd.DataFrame) -> pd.DataFrame:
    """True where a cell holds its column's highest finite value (within 1e-12)."""
    best = values.max(axis=0, skipna=True)
    return values.ge(best - 1e-12, axis=1) & values.notna()


def _cell(value: float, note: str) -> str:
    if np.isfinite(value):
        return f"{value:.{DIGITS}f}"
    return "unavailable" if note.startswith("unavailable") else "n/a"


def _na_line(values: pd.DataFrame, notes: pd.DataFrame) -> str:
    per_object = values.drop(columns="average")
    excused = notes.drop(columns="average").apply(
        lambda c: c.str.startswith("unavailable") | c.str.startswith(NOT_APPLICABLE))
    undefined = int((per_object.isna() & ~excused).sum().sum())
    return (f"{undefined} undefined correlation(s) (n/a, constant input or failed fit) in this "
            "table; each counts as 0 in the average.")


def _not_applicable_line(notes: pd.DataFrame) -> str:
    """One sentence per metric that is not defined for some meshes: where and why."""
    parts = []
    for metric in notes.index:
        average = notes.at[metric, "average"] if "average" in notes.columns else ""
        if NOT_APPLICABLE not in average:
            continue
        parts.append(f"{metric}: {average}.")
    if not parts:
        return ""
    return (" Not applicable to every mesh (correlated on the meshes where defined; n/a where "
            "none is): " + " ".join(parts))


def _footer(values: pd.DataFrame, notes: pd.DataFrame, scope: str | None) -> str:
    return (_na_line(values, notes) + _not_applicable_line(notes)
            + (f" {scope}" if scope else ""))


def markdown(tidy: pd.DataFrame, criterion: str, note: str | None = None,
             labels: dict | None = None, scope: str | None = None) -> str:
    """The criterion's metric × object table in Markdown, the best value per column in bold, with
    its footer."""
    values, notes = criterion_table(tidy, criterion)
    bold = best_mask(values)
    labels = labels or {}
    heading = f"## {TITLES.get(criterion, criterion)}" + (f" — {note}" if note else "")
    lines = [heading, "", "| metric | " + " | ".join(values.columns) + " |",
             "|---|" + "---:|" * len(values.columns)]
    for metric in values.index:
        cells = []
        for col in values.columns:
            text = _cell(values.at[metric, col], notes.at[metric, col])
            cells.append(f"**{text}**" if bold.at[metric, col] else text)
        lines.append(f"| {labels.get(metric, metric)} | " + " | ".join(cells) + " |")
    lines += ["", "Best per column in bold. " + _footer(values, notes, scope), ""]
    return "\n".join(lines)


def _tex(text: str) -> str:
    return text.replace("\\", r"\textbackslash{}").replace("_", r"\_").replace("%", r"\%") \
        .replace("&", r"\&").replace("#", r"\#").replace("σ", r"$\sigma$")


def latex(tidy: pd.DataFrame, criterion: str, note: str | None = None,
          labels: dict | None = None, scope: str | None = None) -> str:
    """The criterion's metric × object table as a LaTeX table, the best value per column in bold,
    the footer in its caption."""
    values, notes = criterion_table(tidy, criterion)
    bold = best_mask(values)
    labels = labels or {}
    caption = TITLES.get(criterion, criterion) + (f" ({note})" if note else "") + \
        ". Best per column in bold. " + _footer(values, notes, scope)
    lines = ([f"% {note}"] if note else []) + [
        r"\begin{table}[t]", r"\centering", r"\small",
        r"\begin{tabular}{l" + "r" * len(values.columns) + "}", r"\toprule",
        "metric & " + " & ".join(_tex(c) for c in values.columns) + r" \\", r"\midrule"]
    for metric in values.index:
        cells = []
        for col in values.columns:
            text = _cell(values.at[metric, col], notes.at[metric, col])
            cells.append(rf"\textbf{{{text}}}" if bold.at[metric, col] else text)
        lines.append(_tex(labels.get(metric, metric)) + " & " + " & ".join(cells) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}", rf"\caption{{{_tex(caption)}}}",
              rf"\label{{tab:{criterion}}}", r"\end{table}", ""]
    return "\n".join(lines)


def csv_text(tidy: pd.DataFrame, criterion: str, note: str | None = None,
             labels: dict | None = None) -> str:
    """The criterion's metric × object table as CSV (n/a for undefined values) with an observers
    column."""
    values, _ = criterion_table(tidy, criterion)
    out = values.rename(index=labels or {})
    out.index.name = "metric"
    out["observers"] = note or "human"
    return out.to_csv(na_rep="n/a", float_format="%.6f")


def write_tables(tidy: pd.DataFrame, out_dir, criteria, note: str | None = None,
                 labels: dict | None = None, scope: str | None = None
                 ) -> dict[str, dict[str, Path]]:
    """``{criterion}.md/.tex/.csv`` in ``out_dir``; returns criterion → format → path."""
    out_dir = Path(out_dir)
    written = {}
    for criterion in criteria:
        paths = {fmt: out_dir / f"{criterion}.{fmt}" for fmt in ("md", "tex", "csv")}
        write_text(paths["md"], markdown(tidy, criterion, note, labels, scope))
        write_text(paths["tex"], latex(tidy, criterion, note, labels, scope))
        write_text(paths["csv"], csv_text(tidy, criterion, note, labels))
        written[criterion] = paths
    return written


def page_table(tidy: pd.DataFrame, criterion: str, scope: str | None = None) -> dict:
    """One criterion's table for the report page: ``columns`` (objects…, average), ``rows``
    (``metric`` and its ``cells``: ``text``, ``bold`` for the best of its column, ``note``) and
    the ``footer`` sentence of the other formats."""
    values, notes = criterion_table(tidy, criterion)
    bold = best_mask(values)
    rows = [{"metric": metric,
             "cells": [{"text": _cell(values.at[metric, col], notes.at[metric, col]),
                        "bold": bool(bold.at[metric, col]), "note": notes.at[metric, col]}
                       for col in values.columns]}
            for metric in values.index]
    return {"columns": list(values.columns), "rows": rows,
            "footer": _footer(values, notes, scope)}
