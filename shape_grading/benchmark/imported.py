"""``shape-grading import-values``: a metric's values computed elsewhere (MATLAB, C++, another
toolkit) join a dataset's measure table, as metric NAME, to be reported beside the built-in ones.

The table (CSV, TSV or XLSX, one row per distorted mesh) names each mesh either in one column as
the dataset names it (``{object}_{kind}_{level}``; a file name or path whose stem is that name
is read as the name; or the path of the file that ``import-scores`` read, as the score table
named it, backslashes read as folder separators) or in three columns object, kind and level;
one more column holds the value. A path that stands for several meshes — the reference, rated
as a stimulus once per kind — needs ``--kind-column`` beside ``--mesh-column`` to say which.
Every distorted mesh of the dataset needs exactly one value, a finite number or the table's
``--not-applicable`` sentinel (such as -1: the metric is not defined there, an ``n/a`` cell);
reference stimuli may have one (their value for the reference against itself). Every bad row (a
mesh the dataset lacks, a value that is not a number, a mesh given twice) and every mesh without
a value is listed, one line each, and nothing is written.

The values go into the measure table (default ``DATASET/measure/metrics.csv``, where ``measure``
writes; ``OUT/measure/`` for a dataset that ``run`` built) with ``seconds`` 0 and no error, and
``measure.json`` records the metric as external: its direction, summary and units, and its
source — the table's path, sha256, columns and row count. ``measure`` keeps them when it runs
again; importing under the same NAME again replaces them.
"""
from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pandas as pd

import metrics

from ..dataset.reader import Dataset
from ..dataset.import_plan import read_table
from ..errors import ShapeGradingError
from ..fileio import sha256_file, write_json
from ..outputs import MEASURE_TABLE, pipeline_path
from .measure import COLUMNS, IMPORTED, imported_metrics
from .metric_calls import NOT_APPLICABLE, load_plugins
from .resumable import read_table as read_measure_cells, typed_table, write_table

MESH_SUFFIXES = {".ply", ".obj", ".off", ".stl", ".glb", ".gltf"}
KEY_COLUMNS = ("object", "kind", "level")


def _columns(table: pd.DataFrame, path: Path, name: str, mesh_column, key_columns,
             value_column) -> tuple[dict, str]:
    """({"mesh": column} (with "kind" too, to tell a reference's rows apart) or
    {"object": c, "kind": c, "level": c}, the value column)."""
    have = list(table.columns)

    def need(column, option):
        if column not in have:
            raise ShapeGradingError(f"{path}: no column {column!r} ({option}; the table's "
                                    f"columns: {', '.join(have)})")
        return column

    object_column, kind_column, level_column = key_columns
    if mesh_column and (object_column or level_column):
        raise ShapeGradingError("give --mesh-column (with --kind-column at most) or "
                                "--object/--kind/--level-column, not both")
    if mesh_column:
        keys = {"mesh": need(mesh_column, "--mesh-column")}
        if kind_column:
            keys["kind"] = need(kind_column, "--kind-column")
    elif any(key_columns):
        keys = {k: need(c or k, f"--{k}-column") for k, c in zip(KEY_COLUMNS, key_columns)}
    elif "mesh" in have or "name" in have:
        keys = {"mesh": "mesh" if "mesh" in have else "name"}
    elif all(k in have for k in KEY_COLUMNS):
        keys = {k: k for k in KEY_COLUMNS}
    else:
        raise ShapeGradingError(f"{path}: which column names the mesh? No column 'mesh' or "
                                "'name', nor object, kind and level: give --mesh-column or "
                                f"--object/--kind/--level-column (the table's columns: "
                                f"{', '.join(have)})")
    if value_column:
        value = need(value_column, "--value-column")
    elif "value" in have or name in have:
        value = "value" if "value" in have else name
    else:
        raise ShapeGradingError(f"{path}: which column holds the values? No column 'value' or "
                                f"{name!r}: give --value-column (the table's columns: "
                                f"{', '.join(have)})")
    return keys, value


class _Names:
    """The dataset's meshes by every name a table may give them: the dataset's name, the path
    of the file that ``import-scores`` read (``original``), or that file's name alone."""

    def __init__(self, dataset: Dataset):
        self.kinds = {m["name"]: m["kind"] for m in dataset.info["meshes"]}
        self.by_path: dict[str, list[str]] = {}
        self.by_file: dict[str, list[str]] = {}
        for m in dataset.info["meshes"]:
            if m.get("original"):
                self.by_path.setdefault(m["original"], []).append(m["name"])
                self.by_file.setdefault(Path(m["original"]).name, []).append(m["name"])

    def find(self, row: dict, keys: dict) -> tuple[str, str | None]:
        """(the mesh name a row gives, or a problem)."""
        if "mesh" not in keys:
            obj, kind, level = (str(row[keys[k]]).strip() for k in KEY_COLUMNS)
            if not re.fullmatch(r"[0-9]+(\.0*)?", level):
                return "", f"level {level!r} is not a whole number"
            return f"{obj}_{kind}_{int(float(level))}", None
        text = str(row[keys["mesh"]]).strip()
        path = Path(text.replace("\\", "/"))
        stem = path.stem if path.suffix.lower() in MESH_SUFFIXES else path.name
        names = ([stem] if stem in self.kinds else self.by_path.get(path.as_posix())
                 or (self.by_file.get(path.name, []) if len(path.parts) == 1 else []))
        if "kind" in keys:
            kind = str(row[keys["kind"]]).strip()
            of_kind = [n for n in names if self.kinds[n] == kind]
            if names and not of_kind:
                return "", (f"{text!r} is a mesh of kind {self.kinds[names[0]]}, not {kind!r}"
                            if len(names) == 1 else f"{text!r} has no mesh of kind {kind!r}")
            names = of_kind
        if len(names) > 1:
            return "", (f"{text!r} stands for {len(names)} meshes ({', '.join(names[:3])}"
                        f"{', …' if len(names) > 3 else ''}: the reference rated once per "
                        "kind); give --kind-column to say which")
        return (names[0] if names else stem), None


def read_values(path: Path, dataset: Dataset, name: str, mesh_column=None,
                key_columns=(None, None, None), value_column=None, sheet=None,
                not_applicable: float | None = None) -> tuple[dict, dict, str]:
    """(mesh name → value for the meshes of ``dataset`` — NaN where the table gives the
    ``not_applicable`` sentinel —, the columns used, the value column); ShapeGradingError
    listing every bad row and every distorted mesh without a value, one per line."""
    table = read_table(path, sheet)
    keys, value_column = _columns(table, path, name, mesh_column, key_columns, value_column)
    names = _Names(dataset)
    meshes = {m.name for m in dataset.meshes}
    values, first, problems = {}, {}, []
    for i, row in enumerate(table.to_dict("records"), start=2):   # line 1 is the header
        mesh, problem = names.find(row, keys)
        text = str(row[value_column]).strip()
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if problem is None and mesh not in meshes:
            example = next(iter(sorted(meshes)), "")
            problem = (f"mesh {mesh!r} is not in the dataset {dataset.root} (its meshes are named "
                       f"like {example})")
        elif problem is None and mesh in first:
            problem = f"mesh {mesh} again (first on row {first[mesh]})"
        if problem is None and not math.isfinite(value):
            problem = f"value {text!r} of {mesh} is not a number"
        if problem is not None:
            problems.append(f"{path.name}: row {i}: {problem}")
            first.setdefault(mesh, i)
            continue
        first[mesh] = i
        values[mesh] = math.nan if not_applicable is not None and value == not_applicable \
            else value
    problems += [f"{path.name}: no row for mesh {m.name}" for m in dataset.meshes
                 if m.name not in first and not m.reference]
    if problems:
        raise ShapeGradingError(f"{path}: {len(problems)} problem{'s' if len(problems) > 1 else ''}"
                                ", nothing written:\n" + "\n".join(problems))
    return values, keys, value_column


def import_values(table, dataset, name: str, lower_is_better: bool, measure=None,
                  mesh_column=None, key_columns=(None, None, None), value_column=None,
                  summary: str | None = None, units: str | None = None, sheet=None,
                  not_applicable: float | None = None) -> Path:
    """Import the values of ``table`` as metric ``name`` into the measure table of ``dataset``
    (``measure``: its path, default where ``measure`` writes); returns the table's path.

    ``lower_is_better`` is the values' direction; ``summary`` and ``units`` describe them in the
    report; ``not_applicable``: the table's value for "not defined here" (an ``n/a`` cell).
    Raises ShapeGradingError (nothing written) for a bad row, a name that a registered metric
    or another metric of the table has, or an unreadable table."""
    path, ds = Path(table), Dataset(dataset)
    csv = Path(measure) if measure else pipeline_path(ds.root, MEASURE_TABLE)
    info_path = csv.parent / "measure.json"
    load_plugins()
    if not isinstance(name, str) or not metrics.registry.NAME.match(name) \
            or name in metrics.registry.RESERVED:
        raise ShapeGradingError(f"--name {name!r}: a name is a letter, then letters, digits "
                                "and _")
    if name in metrics.METRICS:
        raise ShapeGradingError(f"--name {name}: the name of a registered metric "
                                f"({metrics.get(name).summary}); choose another")
    info = json.loads(info_path.read_text()) if info_path.is_file() else {}
    recorded = info.get("metrics", {}).get(name)
    if recorded is not None and name not in imported_metrics(info):
        raise ShapeGradingError(f"--name {name}: {csv} holds measured values of {name}; "
                                "choose another name")
    values, keys, value_column = read_values(path, ds, name, mesh_column, key_columns,
                                             value_column, sheet, not_applicable)
    old = read_measure_cells(csv.with_suffix(".parquet"), COLUMNS)
    rows = [r for r in old.to_dict("records") if r["metric"] != name]
    na = (f"{NOT_APPLICABLE} the table gives {not_applicable:g} (not applicable)"
          if not_applicable is not None else "")
    rows += [{"object": m.object, "kind": m.kind, "level": m.level, "metric": name,
              "value": values[m.name], "seconds": 0.0,
              "error": na if math.isnan(values[m.name]) else "", "warning": ""}
             for m in ds.meshes if m.name in values]
    cells = typed_table(rows, COLUMNS, ["object", "kind", "level", "metric"])
    source = {"kind": IMPORTED, "target": str(path.resolve()), "table": str(path.resolve()),
              "sha256": sha256_file(path), "columns": keys, "value_column": value_column,
              "rows": len(values), "not_applicable": not_applicable,
              "not_applicable_rows": sum(math.isnan(v) for v in values.values()),
              "reference_stimuli": sum(m.reference and m.name in values for m in ds.meshes)}
    if sheet:
        source["sheet"] = sheet
    record = {"lower_is_better": bool(lower_is_better), "external": True,
              "description": f"values imported from {path.name} (column {value_column!r})",
              "summary": summary or f"values imported from {path.name}",
              "units": units or "as in the imported table", "source": source}
    info = info or {"format": "shape-grading-measure/1", "dataset": str(ds.root),
                    "complete": True, "failed_cells": 0}
    info.setdefault("metrics", {})[name] = record
    info.setdefault("settings", {})[name] = {"source": source}
    info["cells"] = int(len(cells))
    csv.parent.mkdir(parents=True, exist_ok=True)
    write_table(cells, csv)
    write_json(info_path, info)
    return csv


def add_arguments(parser) -> None:
    """The options of ``shape-grading import-values``, added to ``parser``."""
    parser.add_argument("table", help="CSV, TSV or XLSX table: one row per distorted mesh")
    parser.add_argument("--dataset", required=True, help="dataset folder (with dataset.json)")
    parser.add_argument("--name", required=True, help="the metric's name in the tables")
    direction = parser.add_mutually_exclusive_group(required=True)
    direction.add_argument("--lower-is-better", dest="lower_is_better", action="store_true",
                           help="lower values mean more alike (a distance)")
    direction.add_argument("--higher-is-better", dest="lower_is_better", action="store_false",
                           help="higher values mean more alike (a similarity)")
    parser.add_argument("--mesh-column", help="column naming each mesh as the dataset does, "
                        "{object}_{kind}_{level}, or by the path of the file import-scores read "
                        "(default: 'mesh' or 'name')")
    for key in KEY_COLUMNS:
        parser.add_argument(f"--{key}-column", help=f"column of the {key} (instead of "
                            "--mesh-column" + ("; or beside it, to tell apart the rows of a "
                                               "reference rated once per kind)" if key == "kind"
                                               else ")"))
    parser.add_argument("--not-applicable", type=float, metavar="VALUE",
                        help="the table's value for a mesh where the metric is not defined "
                        "(e.g. --not-applicable=-1): an n/a cell, left out of the correlations "
                        "as the metric's own n/a is")
    parser.add_argument("--value-column", help="column of the values (default: 'value', "
                        "else the column named NAME)")
    parser.add_argument("--sheet", help="sheet of an XLSX table (default the first)")
    parser.add_argument("--measure", help="the measure table to join (default DATASET/measure/"
                        "metrics.csv, or OUT/measure/metrics.csv for a dataset that 'run' built)")
    parser.add_argument("--summary", help="one phrase saying what the values mean")
    parser.add_argument("--units", help="the values' unit")


def main(args) -> int:
    """Run ``shape-grading import-values`` with the parsed ``args``; the exit status."""
    csv = import_values(args.table, args.dataset, args.name, args.lower_is_better,
                        args.measure, args.mesh_column,
                        (args.object_column, args.kind_column, args.level_column),
                        args.value_column, args.summary, args.units, args.sheet,
                        args.not_applicable)
    info = json.loads((csv.parent / "measure.json").read_text())["metrics"][args.name]
    source = info["source"]
    direction = "lower" if args.lower_is_better else "higher"
    extra = [f"{source['reference_stimuli']} of them reference stimuli"] \
        if source["reference_stimuli"] else []
    if source["not_applicable_rows"]:
        extra.append(f"{source['not_applicable_rows']} not applicable "
                     f"({source['not_applicable']:g})")
    print(f"{csv}: {source['rows']} values of {args.name} ({direction} is better) from "
          f"{args.table} (sha256 {source['sha256'][:12]})"
          + (f"; {', '.join(extra)}" if extra else ""))
    return 0
