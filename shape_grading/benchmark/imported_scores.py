"""What the report says about human scores imported from a published table
(docs/human-rated-datasets.md (What the report shows)).

- :func:`description`: what was imported — a MOS or a DMOS, its column, scale and range, its
  direction, the tables with their sha256, how rows were grouped, where kinds and levels came
  from, the rows skipped — from the scores' sidecar (``human_scores.json``).
- :func:`missing_design`: why the monotonicity and per-kind tables are left out when the table
  gave no distortion level (levels numbered in table order are labels, not severities).
- :func:`direction_warning`: one line when most metrics correlate negatively with the scores,
  naming the import flag that would flip them (a DMOS imported as higher-is-better flips every
  correlation's sign).
"""
from __future__ import annotations

import numpy as np
import pandas as pd

SOURCE = "import-scores"


def is_imported(provenance: dict) -> bool:
    """Whether the scores' sidecar ``provenance`` says they came from ``import-scores``."""
    return provenance.get("source") == SOURCE


def description(provenance: dict) -> dict | None:
    """The imported scores in words and numbers, for ``report.json`` and the page; None for
    scores that were not imported from a table."""
    if not is_imported(provenance):
        return None
    higher = provenance.get("higher_is_better", True)
    scale, span = provenance.get("scale"), provenance.get("score_range")
    grouped = provenance.get("grouped")
    skipped = provenance.get("skipped") or {}
    return {
        "score_kind": provenance.get("score_kind") or ("MOS" if higher else "DMOS"),
        "what": ("a mean opinion score: higher is better" if higher else
                 "a differential or impairment score: lower is better (miu = -score)"),
        "column": (provenance.get("mapping") or {}).get("score"),
        "higher_is_better": higher,
        "scale": scale, "score_range": span,
        "tables": [{"name": t.get("name"), "sha256": t.get("sha256"), "rows": t.get("rows")}
                   for t in provenance.get("tables") or []],
        "grouped": (f"rows of one mesh averaged over {', '.join(grouped['by'])} "
                    f"({'/'.join(map(str, grouped['rows_per_mesh']))} rows per mesh)"
                    if grouped else None),
        "kinds": (provenance.get("kinds") or {}).get("source"),
        "levels": (provenance.get("levels") or {}).get("source"),
        "skipped_rows": skipped.get("rows", 0),
        "meshes": provenance.get("n_meshes"),
    }


def missing_design(provenance: dict) -> str | None:
    """Why the tables that need distortion levels are left out, or None when levels are known
    (every dataset but an import whose table gave none)."""
    levels = provenance.get("levels")
    if not is_imported(provenance) or levels is None or levels.get("known", True):
        return None
    return ("The imported table gives no distortion level (levels were numbered in table order, "
            "labels only), so the monotonicity and per-kind tables are left out; give "
            "--level-column or an --id-template with {level} to import them.")


def direction_warning(values: pd.Series, provenance: dict, what: str) -> str | None:
    """One line when most of the metrics' headline correlations (``values``: metric → SROCC,
    ``what`` says which) are negative, naming the flag of ``import-scores`` that flips them;
    None otherwise or for scores that were not imported."""
    finite = values[np.isfinite(values.to_numpy(dtype=float))]
    negative = int((finite < 0).sum())
    if not is_imported(provenance) or not len(finite) or negative * 2 <= len(finite):
        return None
    if provenance.get("higher_is_better", True):
        flag = ("the scores were imported as higher-is-better; if the table is a DMOS or "
                "impairment score, import it again with --lower-is-better")
    else:
        flag = ("the scores were imported with --lower-is-better; if the table is a MOS "
                "(higher is better), import it again without that flag")
    return (f"{negative} of {len(finite)} metrics correlate negatively with the human scores "
            f"({what}): {flag}.")
