"""What a user trips over with the real published tables (read in place from
``<repo>/../shared/mos-tables``) and stand-in meshes (tests/mos_standins.py): a missing reference
folder, a ``--meshes`` one folder off, a partial download, a scale or a direction given wrong."""
from __future__ import annotations

import json
import shutil

import pandas as pd
import pytest

import mos_standins
from shape_grading.benchmark.measure import measure
from shape_grading.benchmark.report import report
from shape_grading.cli import main as cli_main

MAPPE = ["--reference-column", "REF_OBJ_LOCATION", "--distorted-column", "SIGNAL_OBJ_LOCATION",
         "--score-column", "SCORE", "--id-column", "ID"]
SJTU = ["--id-template", "{object}_{kind}_L{level}", "--scale", "0,10"]


def _table(name):
    table = mos_standins.SHARED_TABLES / name
    if not table.is_file():
        pytest.skip(f"{mos_standins.SHARED_TABLES} is absent: the published tables are read in "
                    "place from there")
    return table


@pytest.fixture(scope="session")
def standins(tmp_path_factory):
    """One folder with the stand-ins of SJTU-TMQA, TSMD and ACR-HR (per test worker); the
    tests copy what they change."""
    tables = [_table(n) for n in ("SJTU-TMQA.csv", "TSMD.csv", "Yana_TAP_2021_ACR-HR.csv")]
    folder = tmp_path_factory.mktemp("mos-standins")
    for table in tables:
        mos_standins.write_standins(table, folder)
    return folder


def _import(table, meshes, out, *extra, capsys=None):
    code = cli_main(["import-scores", str(table), "--meshes", str(meshes), "--out", str(out),
                     *MAPPE, *extra])
    captured = capsys.readouterr() if capsys else None
    return code, captured


def test_without_its_reference_folder_sjtu_imports_no_distorted_mesh_as_a_reference(
        standins, tmp_path, capsys):
    meshes = tmp_path / "datasets"
    shutil.copytree(standins / "SJTU-TMQA", meshes / "SJTU-TMQA",
                    ignore=shutil.ignore_patterns("reference_dataset"))
    code, captured = _import(_table("SJTU-TMQA.csv"), meshes, tmp_path / "ds", *SJTU,
                             capsys=capsys)
    assert code == 2 and not (tmp_path / "ds").exists()
    lines = captured.err.strip().splitlines()
    assert lines[0].endswith("945 problems in the table, nothing written:")
    assert ("SJTU-TMQA.csv: row 2: reference mesh 'SJTU-TMQA/reference_dataset/airplane/"
            f"airplane.obj' not found under {meshes}") in lines[1]
    assert "by type: 945 reference mesh not found" in lines
    assert lines[-1].startswith("hint: --skip-missing")
    # a reference named by its bare name would be found by name: a rated mesh, refused
    raw = pd.read_csv(_table("SJTU-TMQA.csv"), dtype=str)
    raw["REF_OBJ_LOCATION"] = raw["REF_OBJ_LOCATION"].str.extract(r"([^/]+)\.obj$")[0]
    bare = tmp_path / "bare.csv"
    raw[raw["REF_OBJ_LOCATION"] == "airplane"].to_csv(bare, index=False)
    code, captured = _import(bare, meshes, tmp_path / "ds", *SJTU, capsys=capsys)
    assert code == 2
    assert ("reference mesh 'airplane' not found under" in captured.err
            and "(by file name under --meshes): SJTU-TMQA/distortion_dataset/JPEG/airplane/L01/"
            "airplane.obj" in captured.err)
    assert "by type: 45 ambiguous mesh" in captured.err


def test_meshes_one_folder_too_deep_is_named_in_a_hint(standins, tmp_path, capsys):
    code, captured = _import(_table("TSMD.csv"), standins / "TSMD", tmp_path / "ds",
                             capsys=capsys)
    assert code == 2
    assert captured.err.strip().splitlines()[-2] == (
        f"hint: the table's paths are not under --meshes {standins / 'TSMD'}, but 20 of the "
        f"first 20 missing ones are under {standins}: pass --meshes {standins}")


def test_a_partial_download_imports_with_skip_missing(standins, tmp_path, capsys):
    meshes = tmp_path / "datasets"
    shutil.copytree(standins / "TSMD", meshes / "TSMD")
    raw = pd.read_csv(_table("TSMD.csv"))
    gone = raw["SIGNAL_OBJ_LOCATION"].iloc[[0, 1, 5]]            # 2 of police_station's 5, 1 more
    for path in gone:
        (meshes / path).unlink()
    shutil.rmtree(meshes / raw["REF_OBJ_LOCATION"].iloc[10].rsplit("/", 1)[0])
    code, _ = _import(_table("TSMD.csv"), meshes, tmp_path / "refused", capsys=capsys)
    assert code == 2
    code, captured = _import(_table("TSMD.csv"), meshes, tmp_path / "ds", "--skip-missing",
                             "--id-template", "{object}_dec{decimation}_qp{qp}_qt{qt}_cqlevel_"
                             "{cqlevel}.obj", capsys=capsys)
    assert code == 0
    objects = raw["ID"].str.extract(r"^(.+)_dec")[0]
    counts = {objects.iloc[0]: "2 of 5", objects.iloc[5]: "1 of 5", objects.iloc[10]: "5 of 5"}
    per_object = ", ".join(f"{o} {counts[o]}" for o in sorted(counts))
    assert (f"skipped 8 rows whose meshes are missing: {per_object}; left out for fewer than 3 "
            f"rated meshes: {objects.iloc[10]}") in captured.out
    info = json.loads((tmp_path / "ds" / "dataset.json").read_text())
    assert len(info["objects"]) == 38 and len(info["meshes"]) == 195 - 8


def test_a_scale_of_another_table_of_the_family_is_refused_with_its_range(tmp_path, capsys):
    table = _table("TexturedMeshQuality.head.csv")
    mos_standins.write_standins(table, tmp_path / "datasets")
    code, captured = _import(table, tmp_path / "datasets", tmp_path / "ds", "--lower-is-better",
                             "--scale", "0,1", capsys=capsys)
    assert code == 2
    assert captured.err.strip().splitlines()[-2:] == [
        "by type: 95 score outside the scale",
        "hint: every score is outside --scale 0,1: the table's run from 1.05 to 4.51163; is it "
        "on another scale (and direction)?"]


@pytest.mark.slow
def test_a_mos_imported_as_lower_is_better_gets_the_direction_warning(standins, tmp_path,
                                                                      capsys):
    out = tmp_path / "ds"
    code, captured = _import(_table("Yana_TAP_2021_ACR-HR.csv"), standins, out,
                             "--id-template", "{object}_{kind}_{level}", "--lower-is-better",
                             capsys=capsys)
    assert code == 0
    assert "lower is better (a DMOS or impairment score; miu = -score)" in captured.out
    measure(out, metrics="chamfer,hausdorff", samples=1000, jobs=1, progress=False)
    report(out, tmp_path / "report", n_boot=0, progress=False, draw=False)
    summary = json.loads((tmp_path / "report" / "report.json").read_text())
    assert summary["direction_warning"] == (
        "2 of 2 metrics correlate negatively with the human scores (pooled SROCC over all "
        "stimuli): the scores were imported with --lower-is-better; if the table is a MOS "
        "(higher is better), import it again without that flag.")
    assert summary["imported_scores"]["score_kind"] == "DMOS"
    assert summary["observers_provenance"]["line"].startswith(
        "imported DMOS — 1 table (Yana_TAP_2021_ACR-HR.csv), 80 meshes of 5 objects scored")
