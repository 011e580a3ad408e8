"""Rated meshes that share a geometry, in the report (docs/human-rated-datasets.md (Identical
geometries)).

A metric that reads only the geometry gives every mesh of one geometry the same value (colour-
or texture-only variants; 95 stimuli of the textured-mesh table are 42 geometries), so those rows
carry one value against several human scores. The report counts, per object, how many stimuli
each geometry stands for (:func:`geometry_counts`) and keeps every row by default; with
``--distinct-geometry`` it correlates over distinct geometries (:func:`collapse`): one row per
geometry, the first of its meshes in the dataset's order, whose human score is the mean of the
group's scores and whose metric value is the mean of the group's values (the one value, for a
geometry metric; a metric whose values differ inside a group is named in the note).

Two meshes share a geometry when dataset.json gives them the same ``geometry_sha256``
(``import-scores`` records it), or, for meshes the dataset converted itself (not linked), the
same PLY ``sha256``: the same vertex and face arrays write the same bytes.
"""
from __future__ import annotations

import pandas as pd

from ..outputs import CONDITION

KEY = ["object", "kind", "level"]
COUNT_COLUMNS = ["object", "stimuli", "distinct", "identical_to_reference", "largest_group"]


def geometry_ids(info: dict) -> dict[tuple[str, str, int], str]:
    """(object, kind, level) → geometry id for every mesh of dataset.json ``info`` (the mesh's
    name where no id is recorded: a geometry of its own)."""
    out = {}
    for m in info["meshes"]:
        gid = m.get("geometry_sha256") or (m.get("sha256") if not m.get("linked") else None)
        out[m["object"], m["kind"], int(m["level"])] = gid or f"mesh:{m['name']}"
    return out


def _reference_ids(info: dict) -> dict[str, str | None]:
    return {o: r.get("geometry_sha256") or (r.get("sha256") if not r.get("linked") else None)
            for o, r in info["objects"].items()}


def geometry_counts(info: dict) -> pd.DataFrame:
    """Per object: rated meshes, distinct geometries among them, meshes with the reference's
    geometry, and the most meshes one geometry stands for (reference stimuli, the reference
    itself rated, are not counted)."""
    refs = _reference_ids(info)
    rated = {(m["object"], m["kind"], int(m["level"])) for m in info["meshes"]
             if not m.get("reference")}
    by_object: dict[str, list[str]] = {}
    for key, gid in geometry_ids(info).items():
        if key in rated:
            by_object.setdefault(key[0], []).append(gid)
    rows = []
    for obj in info["objects"]:
        own = by_object.get(obj, [])
        if not own:
            continue
        sizes = pd.Series(own).value_counts()
        rows.append([obj, len(own), len(sizes), sum(g == refs[obj] for g in own),
                     int(sizes.max())])
    return pd.DataFrame(rows, columns=COUNT_COLUMNS)


def _representatives(info: dict) -> dict[tuple, tuple]:
    """Each mesh key → the key of the first mesh (dataset order) with its geometry."""
    first: dict[tuple[str, str], tuple] = {}
    out = {}
    for key, gid in geometry_ids(info).items():
        out[key] = first.setdefault((key[0], gid), key)
    return out


def _collapse_rows(frame: pd.DataFrame, rep: dict, column: str, by: list[str]
                   ) -> tuple[pd.DataFrame, set]:
    """The representatives' rows, ``column`` replaced by its mean over the geometry (where the
    representative has a value); and the values of ``by`` whose groups hold differing values."""
    keys = list(zip(frame["object"], frame["kind"], frame["level"].astype(int)))
    reps = [rep.get(k, k) for k in keys]
    grouped = frame.assign(_rep=[str(r) for r in reps]).groupby(by + ["_rep"], sort=False)[column]
    mean = grouped.transform("mean")
    spread = grouped.transform("max") - grouped.transform("min")
    varying = set(frame.loc[spread > 0, by[0]]) if by else set()   # by[0]: the metric
    keep = [k == r for k, r in zip(keys, reps)]
    kept = frame[keep].copy()
    kept[column] = kept[column].where(kept[column].isna(), mean[keep])
    return kept, varying


def collapse(measure: pd.DataFrame, human: pd.DataFrame, info: dict
             ) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
    """(measure table, human scores, record) over distinct geometries (see the module doc).

    The record has ``stimuli`` and ``distinct`` (meshes before and after) and ``varying``: the
    metrics whose values differ between meshes of one geometry (averaged all the same).
    """
    rep = _representatives(info)
    table, varying = _collapse_rows(measure, rep, "value", ["metric"])
    scores, _ = _collapse_rows(human, rep, "miu", [CONDITION] if CONDITION in human else [])
    record = {"stimuli": int(len(human)), "distinct": int(len(scores)),
              "varying": sorted(varying)}
    return table.reset_index(drop=True), scores.reset_index(drop=True), record
