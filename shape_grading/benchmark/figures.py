"""Figures of the report (matplotlib, Agg backend: no display needed), each written twice:
``NAME.png`` (100 dpi) and ``NAME.svg`` (vector, for papers; byte-stable: no date, fixed ids).

- ``scatter_object``: every metric's value against the human score on one object, one panel per
  metric, coloured by distortion kind, titled with the SROCC.
- ``spectra_object``: the reference's normalized SAUCD spectrum (λ', F') against one mesh of every
  distortion kind at one level (from the spectrum cache when it has them).
- ``average_srocc``: the ranking — average SROCC per metric, sorted, with its 95 % bootstrap
  interval and bars joining the groups the paired tests cannot separate.
- ``weights_figure``: the learned weights at the knots (final fit and leave-one-object-out folds).
- ``kinds_figure``: the per-kind breakdown (metric × distortion kind) as an annotated heat map.
- ``pooled_figure``: each metric's pooled correlation in every group of stimuli (each kind, the
  named sets of kinds, all), with its bootstrap interval: the ranking per distortion kind.
"""
from __future__ import annotations

import math
import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
matplotlib.rcParams["svg.hashsalt"] = "shape-grading"  # deterministic element ids
matplotlib.rcParams["svg.fonttype"] = "none"  # text stays text in the SVG (editable, 4x faster)
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.ticker import AutoLocator, LogLocator, MaxNLocator, NullLocator  # noqa: E402
from matplotlib.transforms import blended_transform_factory  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

import metrics
from metrics.saucd import normalized_spectrum

from ..fileio import atomic_path  # noqa: E402
from ..meshio import load_mesh
from . import ranking

_COLORS = plt.get_cmap("tab10").colors
RANK_ROW = 0.2  # inches per metric in the ranking figure (at 100 dpi: 20 px)


def save(fig, path, dpi: int = 100) -> None:
    """Write ``fig`` to ``path`` (PNG) and beside it as SVG, atomically; close it."""
    path = Path(path)
    _lean_ticks(fig)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=dpi)
    with atomic_path(path.with_suffix(".svg")) as tmp:
        fig.savefig(tmp, format="svg", dpi=dpi, metadata={"Date": None})
    plt.close(fig)


def _lean_ticks(fig) -> None:
    """At most 4 intervals on automatically ticked linear axes and no minor ticks on log axes:
    laying out ticks is most of the drawing time of the many-panel figures. Axes with ticks of
    their own (names, a heat map's cells) are left as they are."""
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            if type(axis.get_major_locator()) is AutoLocator:
                axis.set_major_locator(MaxNLocator(4, steps=[1, 2, 2.5, 5, 10]))
            if isinstance(axis.get_minor_locator(), LogLocator):
                axis.set_minor_locator(NullLocator())


def _kind_colors(kinds) -> dict:
    return {k: _COLORS[i % len(_COLORS)] for i, k in enumerate(kinds)}


def scatter_object(bench, obj: str, path, labels: dict | None = None, note: str = "") -> None:
    """Metric value (x) vs human score (y) for each metric of ``bench`` on object ``obj``."""
    labels = labels or {}
    metrics = bench.metrics
    cols = min(3, len(metrics))
    rows = math.ceil(len(metrics) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 2.9 * rows), squeeze=False)
    kinds = list(dict.fromkeys(k for m in metrics for k in bench.cells[m, obj].kinds))
    colors = _kind_colors(kinds)
    for ax, m in zip(axes.flat, metrics):
        cell = bench.cells[m, obj]
        name = labels.get(m, m)
        if cell.undefined or cell.x.size == 0:
            ax.axis("off")
            ax.text(0.5, 0.5, "\n".join(textwrap.wrap(cell.undefined or "no values", 40)),
                    ha="center", va="center", fontsize=7, transform=ax.transAxes)
            ax.set_title(name, fontsize=8)
            continue
        values = -cell.x if bench.lower_is_better[m] else cell.x
        if values.min() > 0 and values.max() > 50 * values.min():
            ax.set_xscale("log")  # heavy-tailed distances
        for kind in kinds:
            sel = cell.kinds == kind
            ax.scatter(values[sel], cell.y[sel], s=14, color=colors[kind], label=kind)
        srocc = bench.point(cell, "srocc")[0]
        arrow = "↓" if bench.lower_is_better[m] else "↑"
        ax.set_title(f"{name} {arrow}  SROCC {srocc:.2f}" if np.isfinite(srocc)
                     else f"{name} {arrow}  SROCC n/a", fontsize=8)
        ax.set_xlabel("metric value", fontsize=8)
        ax.set_ylabel("human score", fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(metrics):]:
        ax.axis("off")
    handles, names = axes.flat[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, names, loc="lower center", ncol=min(7, len(names)), fontsize=7)
    fig.suptitle(f"{obj}: metric vs human score" + (f" — {note}" if note else ""), fontsize=10)
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.16 / rows + 0.04, top=1 - 0.3 / rows,
                        wspace=0.3, hspace=0.55)
    save(fig, path)


def spectra_object(dataset, obj: str, path, level: int = 2, cache_dir=None) -> None:
    """Normalized spectrum of the reference vs one mesh per kind at ``level`` (docs/saucd.md §5–4.6)."""

    def spectrum_of(mesh):
        return normalized_spectrum(metrics.spectrum(mesh, "cotan", cache_dir=cache_dir))

    ref_l, ref_f = spectrum_of(dataset.reference(obj))
    chosen = [m for m in dataset.meshes_of(obj) if m.level == level]
    cols = 4
    rows = math.ceil(len(chosen) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.4 * cols, 2.6 * rows), squeeze=False)
    colors = _kind_colors([m.kind for m in chosen])
    for ax, m in zip(axes.flat, chosen):
        lam, amp = spectrum_of(load_mesh(m.path))
        for x, y, color, label in ((ref_l, ref_f, "0.4", "reference"),
                                   (lam, amp, colors[m.kind], m.kind)):
            # log axis: the zero eigenvalues (one per connected component, up to round-off)
            # are left out
            positive = x > 1e-9 * x.max()
            ax.plot(x[positive], y[positive], color=color, lw=0.8, alpha=0.85, label=label)
        ax.axvline(float(metrics.KNOTS[-1]), color="0.6", ls=":", lw=0.8)
        ax.set_title(f"{m.kind} (level {level})", fontsize=8)
        ax.set_xscale("log")
        ax.set_xlabel("normalized eigenvalue λ'", fontsize=7)
        ax.set_ylabel("normalized amplitude F'", fontsize=7)
        ax.tick_params(labelsize=6)
    for ax in list(axes.flat)[len(chosen):]:
        ax.axis("off")
    fig.suptitle(f"{obj}: normalized spectra, reference in grey (zero eigenvalues not shown; "
                 "dotted: last weight knot λ' = 0.05)", fontsize=10)
    fig.subplots_adjust(left=0.06, right=0.98, bottom=0.12, top=0.88, wspace=0.3, hspace=0.55)
    save(fig, path)


def average_srocc(tidy: pd.DataFrame, path, labels: dict | None = None, note: str = "",
                  groups: list[tuple[int, int]] = (), peers: list[str] = ()) -> tuple[int, int]:
    """The ranking: average SROCC per metric, best at the top, with its 95 % bootstrap interval
    and its value; ``groups`` ((first, last) positions in the ranking, :mod:`shape_grading.
    benchmark.ranking`) drawn as bars on the right, the best metric and its ``peers`` (those the
    tests cannot separate from it) dark. Returns the PNG's (width, height) in pixels."""
    labels = labels or {}
    rows = tidy[(tidy["object"] == "average") & (tidy["criterion"] == "srocc")]
    rows = rows.set_index("metric").loc[ranking.order(tidy)]
    n = len(rows)
    columns = _bar_columns([g for g in groups if g[1] > g[0]])
    top = 0.5 + (0.17 if note else 0.0)
    right = 0.6 + max(0.12 * len(columns), 0.4) + 0.1     # inches: the value, then the bars
    width, height = 7.2, RANK_ROW * max(n, 1) + top + 0.5
    fig, ax = plt.subplots(figsize=(width, height))
    y = np.arange(n)[::-1]
    dark = np.array([i == 0 or m in set(peers) for i, m in enumerate(rows.index)], dtype=bool)
    value = rows["value"].to_numpy(float)
    low = rows["ci_low"].fillna(rows["value"]).to_numpy(float)
    high = rows["ci_high"].fillna(rows["value"]).to_numpy(float)
    for sel, color in ((dark, "C0"), (~dark, "0.55")):
        ax.errorbar(value[sel], y[sel], xerr=[np.clip(value - low, 0, None)[sel],
                                              np.clip(high - value, 0, None)[sel]],
                    fmt="o", ms=4, color=color, ecolor=color, elinewidth=1.2, capsize=2.5)
    for yi in y[::2]:
        ax.axhspan(yi - 0.5, yi + 0.5, color="0.95", zorder=0)
    ax.set_yticks(y, [labels.get(m, m) for m in rows.index], fontsize=8)
    ax.set_ylim(-0.5, n - 0.5)
    lo = max(-1.0, float(np.nanmin(low, initial=0.0)) - 0.05)
    hi = min(1.0, float(np.nanmax(high, initial=0.0)) + 0.05)
    ax.set_xlim(lo, hi)
    if lo < 0 < hi:
        ax.axvline(0, color="0.7", lw=0.8)
    axes_width = width - 1.75 - right
    side = blended_transform_factory(ax.transAxes, ax.transData)
    for yi, v in zip(y, value):
        ax.text(1 + 0.08 / axes_width, yi, f"{v:.3f}", transform=side, fontsize=8, va="center")
    for k, column in enumerate(columns):
        x = 1 + (0.62 + 0.12 * k) / axes_width
        for first, last in column:
            ax.plot([x, x], [n - 1 - first + 0.3, n - 1 - last - 0.3], transform=side,
                    color="0.2", lw=2.2, solid_capstyle="butt", clip_on=False)
    if columns:
        ax.text(1 + 0.6 / axes_width, n - 0.45, "groups", transform=side, fontsize=7,
                va="bottom", color="0.4")
    ax.tick_params(axis="x", labelsize=8)
    ax.set_xlabel("average SROCC over objects (95 % bootstrap interval)", fontsize=8)
    ax.set_title("Agreement with the human scores" + (f"\n{note}" if note else ""), fontsize=9)
    fig.subplots_adjust(left=1.75 / width, right=1 - right / width, bottom=0.42 / height,
                        top=1 - top / height)
    save(fig, path)
    return round(width * 100), round(height * 100)


def _bar_columns(groups: list[tuple[int, int]]) -> list[list[tuple[int, int]]]:
    """The groups packed into side-by-side columns, first fit: overlapping ones (they share
    a metric) in different columns."""
    columns: list[list[tuple[int, int]]] = []
    for group in groups:
        for column in columns:
            if column[-1][1] < group[0]:
                column.append(group)
                break
        else:
            columns.append([group])
    return columns


def weights_figure(document: dict, path) -> None:
    """Learned weights at the knots: the all-objects fit and every leave-one-object-out fold."""
    knots = np.asarray(document["knots"])
    fig, ax = plt.subplots(figsize=(6.5, 3.0))
    for fold in document.get("looo", {}).values():
        ax.plot(knots, fold["weights"], color="0.75", lw=0.8)
    ax.plot(knots, document["weights"], "o-", color="C3", lw=1.5, ms=3, label="all objects")
    ax.axhline(1, color="0.5", ls=":", lw=0.8)
    ax.set_xlabel("knot λ' (normalized eigenvalue)", fontsize=8)
    ax.set_ylabel("weight", fontsize=8)
    ax.set_title("Human-adjusted SAUCD weights (grey: leave-one-object-out folds; "
                 "dotted: plain SAUCD)", fontsize=8)
    ax.legend(fontsize=7)
    fig.subplots_adjust(left=0.1, right=0.97, bottom=0.16, top=0.9)
    save(fig, path)


def kinds_figure(kinds: pd.DataFrame, path, labels: dict | None = None, note: str = "",
                 criterion: str = "srocc", marked: tuple[str, ...] = ()) -> None:
    """Heat map of the per-kind breakdown: rows = metrics, columns = distortion kinds, each cell
    the within-kind ``criterion`` averaged over objects (annotated; n/a counted as 0). Kinds in
    ``marked`` (levels not nested) get a dagger and a footnote."""
    labels = labels or {}
    part = kinds[kinds["criterion"] == criterion]
    grid = part.pivot(index="metric", columns="kind", values="value").reindex(
        index=list(dict.fromkeys(part["metric"])))
    fig, ax = plt.subplots(figsize=(1.1 * grid.shape[1] + 2.4, 0.42 * grid.shape[0] + 1.9))
    image = ax.imshow(grid.to_numpy(float), cmap="RdBu", vmin=-1, vmax=1, aspect="auto")
    for (i, j), value in np.ndenumerate(grid.to_numpy(float)):
        ax.text(j, i, f"{value:.2f}" if np.isfinite(value) else "n/a", ha="center",
                va="center", fontsize=7,
                color="white" if abs(value) > 0.6 else "black")
    ax.set_xticks(range(grid.shape[1]), [f"{k} †" if k in marked else k for k in grid.columns],
                  rotation=30, ha="right", fontsize=7)
    ax.set_yticks(range(grid.shape[0]), [labels.get(m, m) for m in grid.index], fontsize=7)
    fig.colorbar(image, ax=ax, fraction=0.04, pad=0.02).ax.tick_params(labelsize=7)
    ax.set_title(f"{criterion.upper()} within each distortion kind, averaged over objects"
                 + (f"\n{note}" if note else ""), fontsize=8)
    footnote = any(k in marked for k in grid.columns)
    if footnote:
        fig.text(0.01, 0.01, "† levels not nested (a parameter is not monotone over the levels)",
                 fontsize=6, color="0.35")
    fig.tight_layout(rect=(0, 0.05 if footnote else 0, 1, 1))
    save(fig, path)


def pooled_figure(tidy: pd.DataFrame, path, labels: dict | None = None, note: str = "",
                  criterion: str = "srocc", title: str = "") -> tuple[int, int]:
    """The pooled ``criterion`` of every metric in every group of one condition (``tidy``: the
    pooled rows of that condition, :mod:`.pooled`): one column of points per group (the kinds,
    the named sets, then ``all``), one colour per metric, ordered by their value over all
    stimuli, each with its 95 % bootstrap interval; a metric with no value in a group (not
    applicable, constant) is left out of that column. Returns the (width, height) in pixels."""
    labels = labels or {}
    part = tidy[tidy["criterion"] == criterion]
    groups = [g for g in dict.fromkeys(part["group"]) if g != "all"] + (
        ["all"] if (part["group"] == "all").any() else [])
    overall = part[part["group"] == "all"].set_index("metric")["value"]
    metrics = sorted(dict.fromkeys(part["metric"]),
                     key=lambda m: -overall.get(m, -np.inf) if np.isfinite(
                         overall.get(m, np.nan)) else np.inf)
    width, height = max(6.0, 0.9 * len(groups) + 2.8), 3.6 + (0.15 if note else 0)
    fig, ax = plt.subplots(figsize=(width, height))
    spread = 0.7 / max(len(metrics), 1)
    grid = part.set_index(["group", "metric"])
    for j, metric in enumerate(metrics):
        xs, values, lows, highs = [], [], [], []
        for i, group in enumerate(groups):
            if (group, metric) not in grid.index:
                continue
            row = grid.loc[(group, metric)]
            if not np.isfinite(row["value"]):
                continue
            xs.append(i - 0.35 + spread * (j + 0.5))
            values.append(row["value"])
            lows.append(row["ci_low"] if np.isfinite(row["ci_low"]) else row["value"])
            highs.append(row["ci_high"] if np.isfinite(row["ci_high"]) else row["value"])
        values, lows, highs = (np.asarray(v, float) for v in (values, lows, highs))
        ax.errorbar(xs, values, yerr=[np.clip(values - lows, 0, None),
                                      np.clip(highs - values, 0, None)],
                    fmt="o", ms=3.5, color=_COLORS[j % len(_COLORS)], elinewidth=1,
                    capsize=1.5, label=labels.get(metric, metric))
    for i in range(1, len(groups)):
        ax.axvline(i - 0.5, color="0.85", lw=0.8)
    ax.set_xticks(range(len(groups)), groups, rotation=25, ha="right", fontsize=8)
    ax.set_xlim(-0.5, len(groups) - 0.5)
    finite = part["value"].to_numpy(float)
    finite = finite[np.isfinite(finite)]
    low = part["ci_low"].fillna(part["value"]).to_numpy(float)
    low = min(float(np.nanmin(low)) if np.isfinite(low).any() else 0.0,
              float(finite.min(initial=0.0)))
    ax.set_ylim(max(-1.0, low - 0.05), 1.0)
    if low < 0:
        ax.axhline(0, color="0.7", lw=0.8)
    ax.set_ylabel(f"pooled {criterion.upper()}", fontsize=8)
    ax.tick_params(axis="y", labelsize=8)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    ax.set_title((title or f"Pooled {criterion.upper()} per group of stimuli")
                 + (f"\n{note}" if note else ""), fontsize=9)
    fig.subplots_adjust(left=0.75 / width, right=1 - 2.0 / width, bottom=1.0 / height,
                        top=1 - (0.45 + (0.15 if note else 0)) / height)
    save(fig, path)
    return round(width * 100), round(height * 100)
