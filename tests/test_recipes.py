"""Every command line of docs/human-rated-datasets.md, run as written on the real published
tables (read in place from ``<repo>/../shared/mos-tables`` and ``../shared/geo-metric``) or, for
the recipes whose table is not public there, on a replica in the layout the recipe describes;
with stand-in meshes at the paths the tables name (tests/mos_standins.py, tests/geo_standins.py).
Each recipe runs in its own folder; the Geo-metric clone it names is laid out there as the
repository has it, its tables links to the shared ones (read in place, never copied). A Python
block of the page that starts with ``# NAME.py`` is written to that file (a metric module for
``--metric-module``), and run when it registers no metric (its output is then what the next
``text`` block shows). Two things are added to the documented commands to keep the test short:
``measure`` gets ``--metrics`` chamfer and the metrics of one's own the line names, ``--samples
1000 --jobs 1``, and ``report`` gets ``--bootstrap 100 --no-figures`` (``--bootstrap 0`` for
Geo-metric, whose pooled groups of 12,000 rows make the intervals the slow part; they are not
what is checked).

Checked: each command exits 0; the import (or the Python block) prints the lines the page
shows; for every report, the per-object and pooled SROCC of chamfer equal scipy's, computed
here from the table's own scores (the real table's ``SCORE`` per ``ID``, grouped by reference;
the other tables' rows of the report's scores) and the measured values — over distinct
geometries (identical stand-in files) for a report with ``--distinct-geometry``, with the
reference rated as a stimulus for one with ``--reference-as-stimulus``, over the rows of its
condition for one with ``--condition``; and for Geo-metric, every one of the 220 numeric rows
of the authors' correlation table equals the report's pooled value, sign flipped, to 1e-4.
"""
from __future__ import annotations

import hashlib
import re
import runpy
import shlex
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats

import geo_standins
import metrics
import mos_standins
from shape_grading.cli import main as cli_main

PAGE = mos_standins.ROOT / "docs" / "human-rated-datasets.md"
FAST = {"measure": ["--samples", "1000", "--jobs", "1"],
        "report": ["--bootstrap", "100", "--no-figures"]}
GEO = "Geo-metric"          # the clone the Geo-metric recipe names
GEO_FAST = {"report": ["--bootstrap", "0", "--no-figures"]}
GEO_FILES = {"Dataset.csv": "Dataset.csv",           # repository path → shared file
             "analysis/results/JODPerMesh.csv": "JODPerMesh.csv",
             "analysis/results/correlation_coefficients.csv": "correlation_coefficients.csv"}
BLOCK = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)
MODULE = re.compile(r"^# (\w+\.py)\n")


def recipes() -> dict[str, list[tuple[str, str]]]:
    """Section title → its code blocks (language, text), for the sections under ## Recipes."""
    text = PAGE.read_text().split("\n## Recipes\n", 1)[1]
    out = {}
    for section in re.split(r"^### ", text, flags=re.M)[1:]:
        title, _, body = section.partition("\n")
        blocks = [(lang, code) for lang, code in BLOCK.findall(body)
                  if lang == "text" or "shape-grading " in code
                  or (lang == "python" and MODULE.match(code))]
        if blocks:
            out[title.strip()] = blocks
    return out


def test_the_page_has_a_recipe_for_every_published_table_and_every_replica():
    commands = " ".join(code for blocks in recipes().values() for _, code in blocks)
    for name in mos_standins.TABLES + tuple(mos_standins.REPLICAS):
        assert f"import-scores {name} " in commands, name
    assert f"import-scores {GEO}/analysis/results/JODPerMesh.csv " in commands
    assert f"import-values {GEO}/Dataset.csv " in commands


def _positional(args: list[str]) -> list[str]:
    out = []
    for a in args:
        if a.startswith("--"):
            break
        out.append(a)
    return out


def _option(args: list[str], name: str) -> str | None:
    return args[args.index(name) + 1] if name in args else None


def _geo_clone(cwd: Path) -> None:
    """``cwd/Geo-metric`` as the repository lays it out: its tables linked to the shared ones,
    stand-ins at the paths ``Dataset.csv`` names."""
    clone = cwd / GEO
    if clone.exists():
        return
    if not (geo_standins.SHARED / "Dataset.csv").is_file():
        pytest.skip(f"{geo_standins.SHARED} is absent: the Geo-metric tables are read in place "
                    "from there")
    for path, name in GEO_FILES.items():
        (clone / path).parent.mkdir(parents=True, exist_ok=True)
        (clone / path).symlink_to(geo_standins.SHARED / name)
    geo_standins.write_standins(geo_standins.SHARED / "Dataset.csv", clone)


def _prepare(args: list[str], cwd: Path, written: set) -> list[str]:
    """The import's tables located (the real ones in place) and their stand-ins written."""
    if args[1].startswith(f"{GEO}/"):
        _geo_clone(cwd)
        return args
    meshes = cwd / _option(args, "--meshes")
    located = []
    for name in _positional(args[1:]):
        if name in mos_standins.TABLES:
            table = mos_standins.SHARED_TABLES / name
            if not table.is_file():
                pytest.skip(f"{mos_standins.SHARED_TABLES} is absent: the published tables are "
                            "read in place from there")
            if (table, meshes) not in written:
                mos_standins.write_standins(table, meshes)
        else:
            table = cwd / name
            if (table, meshes) not in written:
                mos_standins.REPLICAS[name](table, meshes)
        written.add((table, meshes))
        located.append(str(table))
    return [args[0], *located, *args[1 + len(located):]]


def _expected_scores(args: list[str], cwd: Path) -> pd.DataFrame:
    """stimulus → (reference, score, file) straight from the table the import read."""
    table = Path(_positional(args[1:])[0])
    raw = pd.read_csv(table if table.is_absolute() else cwd / table)
    meshes = cwd / _option(args, "--meshes")
    if "ID" in raw.columns:                      # the MAPPE layout: one row per stimulus
        return pd.DataFrame({"stimulus": raw["ID"], "reference": raw["REF_OBJ_LOCATION"],
                             "score": raw["SCORE"],
                             "file": [meshes / p for p in raw["SIGNAL_OBJ_LOCATION"]]})
    return None


def _check_report(report_args: list[str], import_args: list[str], cwd: Path) -> None:
    dataset = cwd / _option(report_args, "--dataset")
    out = cwd / _option(report_args, "--out")
    distinct = "--distinct-geometry" in report_args
    references = "--reference-as-stimulus" in report_args
    condition = _option(report_args, "--condition")
    lower = "--lower-is-better" in import_args
    human = pd.read_csv(dataset / "human" / "human_scores.csv", keep_default_na=False,
                        na_values=[""])
    if not references:                           # reference stimuli: level 0
        human = human[human.level != 0]
    if condition is not None:
        human = human[human.condition == condition]
    if import_args[1].startswith(f"{GEO}/") and references:
        _check_geo_metric(out, condition, cwd)
    metrics_table = pd.read_csv(dataset / "measure" / "metrics.csv")
    if "chamfer" not in set(metrics_table.metric):    # the values imported, none measured yet
        return
    chamfer = metrics_table[metrics_table.metric == "chamfer"].set_index(
        ["object", "kind", "level"])["value"]
    human["value"] = [chamfer[o, k, lv] for o, k, lv in
                      zip(human["object"], human["kind"], human["level"])]
    raw = _expected_scores(import_args, cwd)
    if raw is not None:                          # the table's own score per stimulus
        merged = human.merge(raw, on="stimulus", validate="one_to_one")
        assert len(merged) == len(human)
        np.testing.assert_allclose(merged["score_x"], merged["score_y"], rtol=0, atol=1e-12)
        merged = merged.rename(columns={"score_y": "expected"}).assign(group=merged["reference"])
    else:
        merged = human.assign(expected=human["score"], group=human["object"],
                              file=[dataset / "distorted" / f"{o}_{k}_{lv}.ply" for o, k, lv in
                                    zip(human["object"], human["kind"], human["level"])])
    merged["human"] = -merged["expected"] if lower else merged["expected"]
    # the importer's objects are the table's references, one to one
    assert (merged.groupby("object")["group"].nunique() == 1).all()
    assert (merged.groupby("group")["object"].nunique() == 1).all()
    if distinct:                                 # identical stand-in files: one geometry
        merged["geometry"] = [hashlib.sha256(Path(f).read_bytes()).hexdigest()
                              for f in merged["file"]]
        merged = merged.groupby(["object", "geometry"], sort=False).agg(
            human=("human", "mean"), value=("value", "first")).reset_index()
    bench = pd.read_csv(out / "benchmark.csv")
    got = bench[(bench.metric == "chamfer") & (bench.criterion == "srocc")
                & (bench.object != "average")].set_index("object")["value"]
    assert sorted(got.index) == sorted(set(merged["object"]))
    for obj, part in merged.groupby("object"):
        expected = stats.spearmanr(-part["value"], part["human"])[0]
        assert got[obj] == pytest.approx(expected, abs=1e-6, nan_ok=True), obj
    pooled = pd.read_csv(out / "pooled.csv", keep_default_na=False, na_values=[""])
    scope = condition or ("all" if (pooled.condition == "all").any() else pooled.condition.iloc[0])
    pooled = pooled[(pooled.condition == scope) | pooled.condition.isna()]
    value = pooled[(pooled.group == "all") & (pooled.metric == "chamfer")
                   & (pooled.criterion == "srocc")]["value"].iloc[0]
    assert value == pytest.approx(stats.spearmanr(-merged["value"], merged["human"])[0],
                                  abs=1e-6)
    assert int(pooled[(pooled.group == "all") & (pooled.metric == "chamfer")]["n"].iloc[0]) \
        == len(merged)


def _check_geo_metric(out: Path, condition: str | None, cwd: Path) -> None:
    """Each numeric row of the authors' table (of ``condition``, or all) equals the pooled
    value, sign flipped (theirs: raw value against JOD); their n/a rows are n/a here."""
    theirs = pd.read_csv(cwd / GEO / "analysis/results/correlation_coefficients.csv")
    if condition is not None:
        theirs = theirs[theirs.Condition == condition]
    ours = pd.read_csv(out / "pooled.csv", keep_default_na=False, na_values=[""]).set_index(
        ["condition", "group", "metric", "criterion"])["value"]
    names = {"allSettings": "all", "allTypes": "all"}
    numeric = 0
    for row in theirs.itertuples():
        key = (names.get(row.Condition, row.Condition), names.get(row.Dst_type, row.Dst_type),
               row.Metric)
        for column, criterion in (("Pearson", "plcc"), ("Kendall", "krocc"),
                                  ("Spearman", "srocc")):
            value = ours[(*key, criterion)]
            if np.isnan(getattr(row, column)):
                assert np.isnan(value), key
            else:
                assert -value == pytest.approx(getattr(row, column), abs=1e-4), (key, column)
        numeric += not np.isnan(row.Pearson)
    assert numeric == (220 if condition is None else 44)


def _fast(args: list[str], title: str) -> list[str]:
    """The options added to keep the test short (module docstring)."""
    extra = list((GEO_FAST if title.startswith(GEO) else {}).get(args[0], FAST.get(args[0], [])))
    if args[0] == "measure":
        own = [m for m in (_option(args, "--metrics") or "").split(",")
               if m and m not in metrics.BUILTIN]
        extra = ["--metrics", ",".join(["chamfer", *own])] + extra
    return args + extra


@pytest.mark.slow   # about 25 s in all, 5-11 s for the largest recipes
@pytest.mark.parametrize("title", sorted(recipes()))
def test_a_recipe_runs_as_written(title, tmp_path, monkeypatch, capsys, clean_registry):
    monkeypatch.chdir(tmp_path)
    written: set = set()
    last_import, printed = None, None
    for lang, code in recipes()[title]:
        if lang == "text":
            assert printed is not None
            missing = [line for line in code.splitlines() if line and line not in printed]
            assert not missing, missing
            continue
        if lang == "python":
            module = tmp_path / MODULE.match(code)[1]
            module.write_text(code)
            if "metrics.register" not in code:
                capsys.readouterr()
                runpy.run_path(str(module), run_name="__main__")
                printed = capsys.readouterr().out
            continue
        for line in code.splitlines():
            if not line.startswith("shape-grading "):
                continue
            args = shlex.split(line)[1:]
            if args[0] == "import-scores":
                args = _prepare(args, tmp_path, written)
            args = _fast(args, title)
            capsys.readouterr()
            assert cli_main(args) == 0, line
            if args[0] == "import-scores":
                last_import, printed = args, capsys.readouterr().out
            if args[0] == "report":
                _check_report(args, last_import, tmp_path)
