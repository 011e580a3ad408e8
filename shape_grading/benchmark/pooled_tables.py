"""The pooled correlations as tables: Markdown, LaTeX and CSV, one per criterion
(docs/human-rated-datasets.md (Pooled correlations)).

Rows are metrics, columns the groups (``all``, then e.g. one per kind and the named sets of
kinds). With viewing conditions, one block of rows per condition and one over all conditions
(``all``), each under its condition's name, as a published table lists them. A Markdown or
LaTeX cell is the value with its 95 % bootstrap interval, ``0.812 [0.771, 0.846]``; the best
value of each column of a block is bold. The CSV holds the values, a ``{group} ci_low`` and
``{group} ci_high`` column per group, the ``condition`` of each row first when there are
conditions, and the provenance in a last ``observers`` column, as the per-object tables do.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..fileio import write_text
from .tables import DIGITS, TITLES, _tex, best_mask


def _blocks(tidy: pd.DataFrame) -> list[tuple[str, pd.DataFrame]]:
    """(condition, its rows) in table order; one block named "" without conditions."""
    return [(str(c), part) for c, part in tidy.groupby("condition", sort=False)]


def _grid(tidy: pd.DataFrame, criterion: str, column: str) -> pd.DataFrame:
    part = tidy[tidy["criterion"] == criterion]
    return part.pivot(index="metric", columns="group", values=column).reindex(
        index=list(dict.fromkeys(part["metric"])), columns=list(dict.fromkeys(part["group"])))


def _cell(value: float, low: float, high: float) -> str:
    if not np.isfinite(value):
        return "n/a"
    text = f"{value:.{DIGITS}f}"
    if np.isfinite(low) and np.isfinite(high):
        text += f" [{low:.{DIGITS}f}, {high:.{DIGITS}f}]"
    return text


def _cells(tidy: pd.DataFrame, criterion: str) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(text cells, bold mask), metric × group, of one block."""
    values, low, high = (_grid(tidy, criterion, c) for c in ("value", "ci_low", "ci_high"))
    text = pd.DataFrame({g: [_cell(values.at[m, g], low.at[m, g], high.at[m, g])
                             for m in values.index] for g in values.columns},
                        index=values.index)
    return text, best_mask(values)


def caption(tidy: pd.DataFrame, n_boot: int, unit: str = "stimuli") -> str:
    """What the pooled tables hold, in one sentence (sizes of the groups, the conditions, the
    bootstrap)."""
    blocks = _blocks(tidy)
    condition, first = blocks[-1]
    sizes = first.drop_duplicates("group").set_index("group")
    groups = ", ".join(f"{g}: {int(sizes.at[g, 'n'])} stimuli of {int(sizes.at[g, 'n_objects'])} "
                       "objects" for g in sizes.index)
    scope = (f" in each of {len(blocks) - 1} viewing conditions and over all of them (sizes "
             f"over all: {groups})" if len(blocks) > 1 else
             f" (in condition {condition}: {groups})" if condition else f" ({groups})")
    what = ("the objects, each drawn object with all its stimuli of the group" if unit == "objects"
            else "the stimuli within each object")
    boot = (f"95 % bootstrap intervals from {n_boot} resamples of {what}" if n_boot else
            "no bootstrap intervals")
    return (f"Pooled over every stimulus of each group{scope}; {boot}. Best per column in "
            "bold; n/a: fewer than 3 stimuli, a constant input, or a metric not applicable on "
            "a kind of the group.")


def _heading(condition: str) -> str:
    return f"condition {condition}" if condition != "all" else "all conditions"


def markdown(tidy: pd.DataFrame, criterion: str, note: str | None, labels: dict,
             footer: str) -> str:
    """The pooled ``criterion`` table as Markdown: groups as columns, metrics as rows (named by
    ``labels``), "value [low, high]" cells, one block per condition, ``footer`` below."""
    heading = f"## Pooled {TITLES.get(criterion, criterion)}" + (f" — {note}" if note else "")
    lines = [heading, ""]
    for condition, part in _blocks(tidy):
        text, bold = _cells(part, criterion)
        if condition:
            lines += [f"### {_heading(condition)}", ""]
        lines += ["| metric | " + " | ".join(text.columns) + " |",
                  "|---|" + "---:|" * len(text.columns)]
        for metric in text.index:
            cells = [f"**{text.at[metric, g]}**" if bold.at[metric, g] else text.at[metric, g]
                     for g in text.columns]
            lines.append(f"| {labels.get(metric, metric)} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines + [footer, ""])


def latex(tidy: pd.DataFrame, criterion: str, note: str | None, labels: dict,
          footer: str) -> str:
    """The pooled ``criterion`` table as a LaTeX ``table`` (booktabs), laid out as
    :func:`markdown`, ``footer`` as its caption."""
    blocks = _blocks(tidy)
    columns = list(dict.fromkeys(tidy["group"]))
    title = f"Pooled {TITLES.get(criterion, criterion)}" + (f" ({note})" if note else "")
    lines = ([f"% {note}"] if note else []) + [
        r"\begin{table}[t]", r"\centering", r"\small",
        r"\begin{tabular}{l" + "r" * len(columns) + "}", r"\toprule",
        "metric & " + " & ".join(_tex(str(g)) for g in columns) + r" \\", r"\midrule"]
    for i, (condition, part) in enumerate(blocks):
        text, bold = _cells(part, criterion)
        text, bold = text.reindex(columns=columns, fill_value=""), bold.reindex(
            columns=columns, fill_value=False)
        if condition:
            lines += ([r"\midrule"] if i else []) + [
                rf"\multicolumn{{{len(columns) + 1}}}{{l}}{{\emph{{{_tex(_heading(condition))}}}}}"
                r" \\"]
        for metric in text.index:
            cells = [rf"\textbf{{{text.at[metric, g]}}}" if bold.at[metric, g]
                     else text.at[metric, g] for g in columns]
            lines.append(_tex(labels.get(metric, metric)) + " & " + " & ".join(cells) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}", rf"\caption{{{_tex(title + '. ' + footer)}}}",
              rf"\label{{tab:pooled_{criterion}}}", r"\end{table}", ""]
    return "\n".join(lines)


def csv_text(tidy: pd.DataFrame, criterion: str, note: str | None, labels: dict) -> str:
    """The pooled ``criterion`` table as CSV: one row per metric (and condition), a value, low
    and high column per group."""
    frames = []
    blocks = _blocks(tidy)
    for condition, part in blocks:
        columns = {}
        values, low, high = (_grid(part, criterion, c) for c in ("value", "ci_low", "ci_high"))
        for g in values.columns:
            columns[g] = values[g]
            columns[f"{g} ci_low"] = low[g]
            columns[f"{g} ci_high"] = high[g]
        out = pd.DataFrame(columns).rename(index=labels)
        out.index.name = "metric"
        if len(blocks) > 1 or condition:
            out.insert(0, "condition", condition)
        frames.append(out)
    out = pd.concat(frames)
    out["observers"] = note or "human"
    return out.to_csv(na_rep="n/a", float_format="%.6f")


def write_pooled_tables(tidy: pd.DataFrame, out_dir, criteria, note: str | None = None,
                        labels: dict | None = None, footer: str = ""
                        ) -> dict[str, dict[str, Path]]:
    """``pooled_{criterion}.md/.tex/.csv`` in ``out_dir``; criterion → format → path."""
    out_dir, labels = Path(out_dir), labels or {}
    written = {}
    for criterion in criteria:
        paths = {fmt: out_dir / f"pooled_{criterion}.{fmt}" for fmt in ("md", "tex", "csv")}
        write_text(paths["md"], markdown(tidy, criterion, note, labels, footer))
        write_text(paths["tex"], latex(tidy, criterion, note, labels, footer))
        write_text(paths["csv"], csv_text(tidy, criterion, note, labels))
        written[criterion] = paths
    return written


def page_table(tidy: pd.DataFrame, criterion: str) -> dict:
    """One criterion's pooled table for the report page, in the form of
    :func:`.tables.page_table`: ``columns`` (the groups), ``rows``: a ``heading`` row per
    condition when there are conditions (``{"heading": text}``), then its metrics (``metric``
    and its ``cells``: ``text`` with the interval, ``bold`` for the best of its column in the
    block, ``note``)."""
    columns = [str(g) for g in dict.fromkeys(tidy["group"])]
    rows = []
    for condition, part in _blocks(tidy):
        text, bold = _cells(part, criterion)
        notes = _grid(part, criterion, "note").fillna("")
        if condition:
            rows.append({"heading": _heading(condition), "metric": None, "cells": []})
        rows += [{"heading": None, "metric": metric,
                  "cells": [{"text": text.at[metric, g] if g in text.columns else "",
                             "bold": bool(bold.at[metric, g]) if g in bold.columns else False,
                             "note": str(notes.at[metric, g]) if g in notes.columns else ""}
                            for g in columns]} for metric in text.index]
    return {"columns": columns, "rows": rows}
