"""``shape-grading import-scores``: a table of human scores (CSV or XLSX) and the meshes it names →
a dataset folder with its human scores (docs/formats.md, docs/human-rated-datasets.md).

Each row of the table names a rated mesh, its reference and a score. Columns are chosen by
options; a mesh option is a column name or a template of column names such as
``"{Source_model}_{Distortion_type}_{Distortion_strength}"``. The object, kind and level come
from columns or from a stimulus ID split by a template such as ``'{object}_{kind}_{level}'``
(:mod:`~shape_grading.dataset.stimulus_ids`). Each row is parsed by
:mod:`~shape_grading.dataset.score_rows`, its meshes found by
:mod:`~shape_grading.dataset.mesh_lookup` (the exact path; any other match is named, and refused
where it could be another row's rated mesh), the rows checked together by
:mod:`~shape_grading.dataset.import_plan` before anything is written. The folder is written
beside ``--out`` under a temporary name and renamed when complete.

Meshes with the same geometry (colour- or texture-only distortions) are recorded as groups
(:mod:`~shape_grading.dataset.geometry_groups`).

A row that rates its reference (a hidden reference; a scale's anchor listed once per kind) gives
a *reference stimulus*: ``{object}_{kind}_0`` in ``dataset.json``'s meshes with
``"reference": true`` and the reference's own file, scored at level 0 of its kind. The report
leaves reference stimuli out unless ``--reference-as-stimulus``. With ``--condition-column``
the scores are kept per stimulus and condition (one row of ``human_scores.csv`` each).

Sign convention: the benchmark correlates metric goodness with ``miu``, higher = better. A table
whose scores are higher-is-better (MOS) gives ``miu = score``; a lower-is-better one (DMOS,
impairment) gives ``miu = -score``. ``human_scores.csv`` keeps the table's value in ``score``.
"""
from __future__ import annotations

import argparse
import io
import json
import os
import secrets
import shutil
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from tqdm import tqdm

from .build import software_versions
from .geometry_groups import geometry_record, geometry_sha256
from .import_plan import (MAX_LINES, ImportScoresError, Mesh, Plan, lookup_record,
                          plan_import, where)
from .mesh_lookup import EXACT, HOW_TEXT, MeshLookup
from .reader import FORMAT, mesh_name
from .score_rows import UNKNOWN_KIND, Mapping
from ..errors import ShapeGradingError
from ..fileio import sha256_file, write_json, write_text
from ..meshio import load_mesh, save_ply

__all__ = ["ImportScoresError", "Mapping", "import_scores", "plan_import", "describe"]

SOURCE = "import-scores"
SCORE_COLUMNS = ["object", "kind", "level", "miu", "std", "n_sessions", "observers", "score",
                 "n_rows", "stimulus"]
CONDITION = "condition"     # the column of human_scores.csv that holds a row's condition


def _place(src: Path, folder: Path, rel_stem: str, link: bool, index: MeshLookup) -> dict:
    """Convert (or link) one mesh into ``folder``; its dataset.json record. Reads the mesh either
    way, so an unreadable one is refused."""
    mesh = load_mesh(src)
    if link:
        rel = f"{rel_stem}{src.suffix.lower()}"
        (folder / rel).parent.mkdir(parents=True, exist_ok=True)
        os.symlink(src.resolve(), folder / rel)
    else:
        rel = f"{rel_stem}.ply"
        save_ply(mesh, folder / rel)
    return {"path": rel, "original": index.relative(src),
            "original_sha256": sha256_file(src), "vertices": len(mesh.vertices),
            "faces": len(mesh.faces), "sha256": sha256_file(folder / rel), "linked": link,
            "geometry_sha256": geometry_sha256(mesh)}


def human_scores_table(meshes: list[Mesh], higher_is_better: bool,
                       conditions: list[str] | None = None) -> pd.DataFrame:
    """One row per mesh (and per condition, in ``conditions`` order, when the table has them):
    the mean of its rows' scores and their count."""
    rows = []
    for m in meshes:
        for condition in (conditions or [None]):
            if condition not in m.scores:
                continue
            score = float(np.mean(m.scores[condition]))
            row = {"object": m.object, "kind": m.kind, "level": m.level,
                   "miu": score if higher_is_better else -score, "std": float("nan"),
                   "n_sessions": float("nan"), "observers": "human", "score": score,
                   "n_rows": len(m.scores[condition]), "stimulus": m.stimulus}
            if conditions:
                row[CONDITION] = condition
            rows.append(row)
    return pd.DataFrame(rows, columns=SCORE_COLUMNS + ([CONDITION] if conditions else []))


def conditions_of(meshes: list[Mesh]) -> list[str] | None:
    """The conditions in order of first appearance, None for a table without them."""
    names = list(dict.fromkeys(c for m in meshes for c in m.scores))
    return None if names == [None] else names


def _design(plan: Plan) -> dict:
    """Where the kinds and levels came from, for the sidecar and dataset.json: ``known`` (from
    the table) and ``source`` in words."""
    out = {}
    for name, default in (("kinds", f"none in the table: every mesh has kind {UNKNOWN_KIND!r}"),
                          ("levels", "none in the table: numbered 1, 2, … per object and kind "
                           "in table order (labels only)")):
        source = plan.parser.source(name[:-1])
        out[name] = {"known": source is not None, "source": source or default}
    return out


def conditions_record(meshes: list[Mesh], mapping: Mapping) -> dict | None:
    """The conditions of the scores: column, names, rows per condition, and how many stimuli
    lack a score in some condition; None without ``--condition-column``."""
    names = conditions_of(meshes)
    if not names:
        return None
    return {"column": mapping.condition, "names": names,
            "rows": {c: sum(len(m.scores.get(c, ())) for m in meshes) for c in names},
            "stimuli": {c: sum(c in m.scores for m in meshes) for c in names},
            "incomplete": sum(len(m.scores) < len(names) for m in meshes)}


def references_record(meshes: list[Mesh]) -> dict:
    """The reference stimuli (rows that rate their reference): how many, their kinds, rows."""
    own = [m for m in meshes if m.is_reference]
    kinds: dict[str, int] = {}
    for m in own:
        kinds[m.kind] = kinds.get(m.kind, 0) + 1
    return {"stimuli": len(own), "rows": sum(len(m.rows) for m in own), "kinds": kinds,
            "objects": len({m.object for m in own}),
            "level": 0, "note": "the reference rated as a stimulus, once per kind the table "
                                "lists it with; left out of the correlations unless report "
                                "--reference-as-stimulus"}


def _scores_record(plan: Plan, mapping: Mapping, meshes: list[Mesh], design: dict,
                   geometry: dict) -> dict:
    scores = [s for m in meshes for s in m.all_scores]
    grouped = max(len(v) for m in meshes for v in m.scores.values()) > 1
    return {
        "format": "shape-grading-human-scores/1", "observers": "human", "source": SOURCE,
        "tables": plan.tables, "mapping": mapping.record(),
        "higher_is_better": mapping.higher_is_better,
        "score_kind": "MOS" if mapping.higher_is_better else "DMOS",
        "miu": ("the table's score" if mapping.higher_is_better else
                "minus the table's score (the table is lower-is-better), so that higher "
                "miu is better"),
        "scale": list(mapping.scale) if mapping.scale else None,
        "score_range": [float(min(scores)), float(max(scores))],
        "grouped": ({"by": list(mapping.group_by),
                     "rows_per_mesh": sorted({len(v) for m in meshes for v in m.scores.values()})}
                    if grouped else None),
        "conditions": conditions_record(meshes, mapping),
        "references": references_record(meshes),
        "kinds": design["kinds"], "levels": design["levels"],
        "skipped": plan.skipped,
        "geometry": {k: geometry[k] for k in ("stimuli", "distinct", "identical_to_reference")},
        "n_subjects": None, "n_meshes": sum(not m.is_reference for m in meshes),
        "note": "imported human scores: one mean score per mesh (and condition) as the table "
                "gives it (averaged over its rows when grouped); no per-session data"}


def import_scores(tables, meshes_dir, out, mapping: Mapping | None = None, link: bool = False,
                  overwrite: bool = False, progress: bool = True,
                  skip_missing: bool = False) -> Path:
    """Import ``tables`` (paths) with the meshes under ``meshes_dir`` into the dataset folder
    ``out``; return ``out``. Nothing is written when any check fails.

    ``skip_missing``: rows whose reference or rated mesh does not exist are left out (counted
    per object in the sidecar) instead of refused.
    """
    mapping = mapping or Mapping()
    tables = [Path(t) for t in ([tables] if isinstance(tables, (str, os.PathLike)) else tables)]
    meshes_dir, out = Path(meshes_dir), Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())) and not overwrite:
        raise ImportScoresError(f"{out}: exists and is not empty (pass --overwrite to replace it)")
    plan = plan_import(tables, meshes_dir, mapping, skip_missing)
    index = MeshLookup(meshes_dir)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / f".{out.name}.import-{secrets.token_hex(6)}"
    tmp.mkdir()
    try:
        objects, entries = _write_meshes(plan, tmp, link, index, progress)
        geometry = geometry_record(objects, entries)
        design = _design(plan)
        buffer = io.StringIO()
        human_scores_table(plan.meshes, mapping.higher_is_better,
                           conditions_of(plan.meshes)).to_csv(buffer, index=False)
        write_text(tmp / "human" / "human_scores.csv", buffer.getvalue())
        write_json(tmp / "human" / "human_scores.json",
                   _scores_record(plan, mapping, plan.meshes, design, geometry))
        write_json(tmp / "dataset.json", {
            "format": FORMAT, "source": SOURCE, "profile": SOURCE, "seed": None,
            "manifest": None, "software": software_versions(), "objects": objects,
            "meshes": entries, "warnings": [],
            "import": {"tables": plan.tables, "meshes_dir": str(meshes_dir.resolve()),
                       "mapping": mapping.record(), "linked": link,
                       "kinds": design["kinds"]["source"], "levels": design["levels"]["source"],
                       "kinds_known": design["kinds"]["known"],
                       "levels_known": design["levels"]["known"],
                       "conditions": conditions_record(plan.meshes, mapping),
                       "references": references_record(plan.meshes),
                       "skipped": plan.skipped, "geometry": geometry}})
        old = None
        if out.exists():
            old = out.parent / f".{out.name}.old-{secrets.token_hex(6)}"
            os.replace(out, old)
        os.replace(tmp, out)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return out


_REFERENCE_FIELDS = ("path", "original", "original_sha256", "vertices", "faces", "sha256",
                     "linked", "geometry_sha256", "lookup")


def _write_meshes(plan: Plan, tmp: Path, link: bool, index: MeshLookup, progress: bool
                  ) -> tuple[dict, list[dict]]:
    """Every reference and rated mesh converted (or linked) into ``tmp``: (objects, meshes) of
    dataset.json; an unreadable mesh refuses the import, naming its rows. A reference stimulus
    is an entry with the reference's file and records (no file of its own)."""
    objects, entries, problems = {}, [], []
    bar = tqdm(total=len(plan.references) + len(plan.meshes), desc="import", unit="mesh",
               file=sys.stderr, disable=not progress)
    for obj, ref in plan.references.items():
        try:
            objects[obj] = dict(_place(ref, tmp, f"reference/{obj}", link, index), object=obj,
                                lookup=lookup_record(plan.reference_lookups[obj]))
        except ShapeGradingError as exc:
            rows = [r for m in plan.meshes if m.object == obj for r in m.rows[:1]]
            problems.append(f"{where(rows[:1])}: reference of {obj!r}: {exc}")
        bar.update()
    for m in plan.meshes:
        name = mesh_name(m.object, m.kind, m.level)
        common = {"name": name, "object": m.object, "kind": m.kind, "level": m.level,
                  "params": dict(m.params), "stimulus": m.stimulus,
                  "rows": [f"{r.table}:{r.line}" for r in m.rows]}
        if m.is_reference:
            if m.object in objects:
                ref = objects[m.object]
                entries.append(dict(common, reference=True, noop=True, level_text=m.level_text,
                                    **{k: ref[k] for k in _REFERENCE_FIELDS}))
            bar.update()
            continue
        try:
            rec = _place(m.source, tmp, f"distorted/{name}", link, index)
        except ShapeGradingError as exc:
            problems.append(f"{m.where}: {exc}")
            bar.update()
            continue
        reference_geometry = objects.get(m.object, {}).get("geometry_sha256")
        entries.append(dict(common, level_value=m.level_value, level_text=m.level_text,
                            noop=reference_geometry == rec["geometry_sha256"],
                            lookup=lookup_record(m.lookup), **rec))
        bar.update()
    bar.close()
    if problems:
        raise ImportScoresError(f"{len(problems)} unreadable mesh"
                                f"{'es' if len(problems) > 1 else ''}, nothing written:\n"
                                + "\n".join(problems[:MAX_LINES]))
    return objects, entries


def _counted(counts: dict[str, int]) -> str:
    return ", ".join(f"{k} {v}" for k, v in counts.items())


def _levels_text(meshes: list[dict], imported: dict) -> str:
    """``1..4`` when every level is its own value, else each kind's values in level order
    (``Simp 25, 12.5, 6.25, 3.12 (descending)``)."""
    levels = sorted({m["level"] for m in meshes})
    if all(m.get("level_value") in (None, m["level"]) for m in meshes):
        return f"{levels[0]}..{levels[-1]}"
    descending = set(imported["mapping"].get("descending_levels") or ())
    by_kind: dict[str, dict[int, float]] = {}
    for m in meshes:
        by_kind.setdefault(m["kind"], {})[m["level"]] = m["level_value"]
    return "ranked by value within each kind (level 1 the mildest): " + "; ".join(
        f"{kind} {', '.join(f'{values[lv]:g}' for lv in sorted(values))}"
        + (" (descending)" if kind in descending else "") for kind, values in by_kind.items())


def describe(out) -> list[str]:
    """What an import wrote, in a few lines (``import-scores`` prints them): the tables, the
    scores, where the design came from, meshes found other than at their path, skipped rows and
    the meshes that share a geometry."""
    out = Path(out)
    info = json.loads((out / "dataset.json").read_text())
    scores = json.loads((out / "human" / "human_scores.json").read_text())
    imported = info["import"]
    meshes = [m for m in info["meshes"] if not m.get("reference")]
    lines = [f"{t['name']} (sha256 {t['sha256'][:12]}, {t['rows']} rows)"
             for t in imported["tables"]]
    lines.append(f"imported {len(meshes)} rated meshes of {len(info['objects'])} objects into "
                 f"{out}")
    references = imported.get("references") or {}
    if references.get("stimuli"):
        lines.append(f"references rated as stimuli: {references['stimuli']} of "
                     f"{references['objects']} objects ({_counted(references['kinds'])}; "
                     f"{references['rows']} rows), level 0 of their kind; left out of the "
                     "correlations unless report --reference-as-stimulus")
    conditions = imported.get("conditions")
    if conditions:
        lines.append(f"conditions: column {conditions['column']!r} — "
                     f"{_counted(conditions['rows'])} rows; " + (
                         "every stimulus scored in each" if not conditions["incomplete"] else
                         f"{conditions['incomplete']} stimuli lack a score in some condition"))
    low, high = scores["score_range"]
    scale = (f"scale {scores['scale'][0]:g}..{scores['scale'][1]:g}" if scores["scale"] else
             "no --scale given")
    direction = ("higher is better (a MOS)" if scores["higher_is_better"] else
                 "lower is better (a DMOS or impairment score; miu = -score)")
    lines.append(f"scores: column {scores['mapping']['score']!r} from {low:g} to {high:g}, "
                 f"{direction}, {scale}")
    kinds: dict[str, int] = {}
    for m in meshes:
        kinds[m["kind"]] = kinds.get(m["kind"], 0) + 1
    lines.append(f"kinds: {imported['kinds']}" + (f" — {_counted(kinds)}"
                                                   if imported["kinds_known"] else ""))
    lines.append(f"levels: {imported['levels']}" + (f" — {_levels_text(meshes, imported)}"
                                                     if imported["levels_known"] else ""))
    found = [m for m in list(info["objects"].values()) + meshes if m.get("lookup")]
    if found:
        ways: dict[str, int] = {}
        for m in found:
            ways[HOW_TEXT[m["lookup"]["how"]]] = ways.get(HOW_TEXT[m["lookup"]["how"]], 0) + 1
        first = found[0]
        lines.append(f"found other than at the table's path: {len(found)} meshes ("
                     f"{_counted(ways)}), e.g. {first['lookup']['table_value']!r} → "
                     f"{first['original']}")
    else:
        lines.append(f"meshes: every one at the path the table gives ({EXACT})")
    skipped = imported["skipped"]
    if skipped["rows"]:
        per = ", ".join(f"{o} {d['skipped']} of {d['rows']}"
                        for o, d in skipped["objects"].items())
        lines.append(f"skipped {skipped['rows']} rows whose meshes are missing: {per}"
                     + (f"; left out for fewer than 3 rated meshes: "
                        f"{', '.join(skipped['left_out'])}" if skipped["left_out"] else ""))
    geometry = imported["geometry"]
    if geometry["distinct"] < geometry["stimuli"] or geometry["identical_to_reference"]:
        same_kind: dict[str, int] = {}
        names = {m["name"]: m for m in meshes}
        for group in geometry["groups"]:
            if group["reference"]:
                for name in group["meshes"]:
                    kind = names[name]["kind"]
                    same_kind[kind] = same_kind.get(kind, 0) + 1
        shared = sum(len(g["meshes"]) for g in geometry["groups"] if not g["reference"])
        same = geometry["identical_to_reference"]
        parts = ([f"{same} have their reference's geometry ({_counted(same_kind)})"] if same
                 else []) + ([f"{shared} {'more ' if same else ''}share one with another rated "
                              "mesh"] if shared else [])
        lines.append(f"geometry: {geometry['distinct']} distinct geometries among "
                     f"{geometry['stimuli']} rated meshes; {', '.join(parts)} — a metric that "
                     "reads only the geometry gives each group one value (report "
                     "--distinct-geometry correlates over distinct geometries)")
    else:
        lines.append(f"geometry: {geometry['stimuli']} distinct geometries, one per rated mesh")
    return lines


def _scale(text: str) -> tuple[float, float]:
    try:
        low, high = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LOW,HIGH, got {text!r}") from None
    return low, high


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``shape-grading import-scores``, added to ``parser``."""
    parser.add_argument("tables", nargs="+", type=Path, metavar="TABLE",
                        help="CSV or XLSX table(s) of human scores, one row per rated stimulus "
                        "(several tables are read as one, e.g. the train and test lists of a fold)")
    parser.add_argument("--meshes", required=True, type=Path,
                        help="folder the table's mesh paths are relative to")
    parser.add_argument("--out", required=True, type=Path, help="dataset folder to write")
    parser.add_argument("--reference-column", default="reference", help="column (or template "
                        "like '{Source_model}') naming each row's reference mesh "
                        "(default: reference)")
    parser.add_argument("--distorted-column", default="distorted", help="column (or template "
                        "like '{Model}_{Level}') naming the rated mesh (default: distorted)")
    parser.add_argument("--score-column", default="score",
                        help="column of the score (default: score)")
    parser.add_argument("--id-column", help="column of the stimulus ID (kept as 'stimulus'; "
                        "split by --id-template or --id-regex)")
    ids = parser.add_mutually_exclusive_group()
    ids.add_argument("--id-template", help="how the ID holds the design, e.g. "
                     "'{object}_{kind}_{level}' or '{object}_{kind}_L{level}'; other {fields} "
                     "are kept as the stimulus's parameters; {name:REGEX} gives a field a pattern")
    ids.add_argument("--id-regex", help="a regular expression with named groups (object, kind, "
                     "level, others kept as parameters) matched against the whole ID")
    parser.add_argument("--object-column", help="column of the object name (default: the ID's "
                        "{object}, else the reference's file name without extension)")
    parser.add_argument("--kind-column", help="column of the distortion kind (default: the ID's "
                        f"{{kind}}, else every mesh is kind {UNKNOWN_KIND!r})")
    parser.add_argument("--level-column", help="column of the distortion level: a number or a "
                        "text with one number in it (a05.0000, p12.50, L01), ranked within each "
                        "kind, the value kept (default: the ID's {level}, else numbered 1, 2, … "
                        "per object and kind in table order, and the report leaves out what "
                        "needs levels)")
    parser.add_argument("--descending-levels", default="", metavar="KIND,KIND",
                        help="kinds whose distortion grows as the level's value falls (e.g. "
                        "Simp, where p is the share of faces kept); default: a larger value is "
                        "a stronger distortion")
    parser.add_argument("--condition-column", help="column of the viewing condition (distance, "
                        "render mode, display): each stimulus keeps a score per condition, and "
                        "the report gives its tables per condition and over all conditions "
                        "(report --conditions)")
    parser.add_argument("--group-by", default="", help="comma-separated columns that tell apart "
                        "several rows of one mesh (e.g. Viewpoint,Animation); their scores are "
                        "averaged and the count kept")
    sign = parser.add_mutually_exclusive_group()
    sign.add_argument("--higher-is-better", dest="higher_is_better", action="store_true",
                      default=True, help="a higher score is better, as for a MOS (default)")
    sign.add_argument("--lower-is-better", dest="higher_is_better", action="store_false",
                      help="a lower score is better, as for a DMOS or an impairment score; "
                      "miu is then minus the score")
    parser.add_argument("--scale", type=_scale, metavar="LOW,HIGH",
                        help="the score scale, e.g. 1,5 (recorded; a score outside is refused)")
    parser.add_argument("--sheet", help="XLSX sheet name (default: the first sheet)")
    parser.add_argument("--skip-missing", action="store_true", help="import the rows whose "
                        "meshes exist (a partial download) and say how many were skipped per "
                        "object (default: a missing mesh refuses the import)")
    parser.add_argument("--link", action="store_true", help="symlink the meshes into the "
                        "dataset instead of converting them to PLY (each is still read once)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace --out when it exists and is not empty")


def mapping_from(args: argparse.Namespace) -> Mapping:
    """The :class:`Mapping` the command-line options give."""
    return Mapping(reference=args.reference_column, distorted=args.distorted_column,
                   score=args.score_column, object=args.object_column, kind=args.kind_column,
                   level=args.level_column, condition=args.condition_column,
                   descending=tuple(k.strip() for k in args.descending_levels.split(",")
                                    if k.strip()),
                   group_by=tuple(c.strip() for c in args.group_by.split(",") if c.strip()),
                   higher_is_better=args.higher_is_better, scale=args.scale, sheet=args.sheet,
                   id_column=args.id_column, id_template=args.id_template,
                   id_regex=args.id_regex)


def main(args: argparse.Namespace) -> int:
    """Run ``shape-grading import-scores`` with the parsed ``args``; the exit status."""
    import_scores(args.tables, args.meshes, args.out, mapping_from(args), link=args.link,
                  overwrite=args.overwrite, skip_missing=args.skip_missing)
    for line in describe(args.out):
        print(line)
    print(args.out / "dataset.json")
    return 0
