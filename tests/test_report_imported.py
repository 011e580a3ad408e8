"""The report's sections for scores imported from a table, on replica tables with stand-in meshes
(tests/mos_standins.py): what was imported instead of the tournament's columns, the pooled
tables, the meshes that share a geometry, the direction line, and the tables left out when the
table gave no level."""
from __future__ import annotations

import json
import re

import pandas as pd
import pytest

import mos_standins
from shape_grading.benchmark.measure import measure
from shape_grading.benchmark.report import report
from shape_grading.dataset.scores_import import Mapping, import_scores
from shape_grading.fileio import sha256_file

VR = Mapping(reference="{Source_model}/{Source_model}_Ref_0.obj",
             distorted="{Source_model}/{Source_model}_{Distortion_type}_{Distortion_strength}.obj",
             score="MOS", object="Source_model", kind="Distortion_type",
             level="Distortion_strength", group_by=("Viewpoint", "Animation"), scale=(1, 5))


def _section(page: str, sid: str) -> str | None:
    found = re.search(rf'<section id="{sid}">(.*?)</section>', page, re.S)
    return found.group(1) if found else None


@pytest.fixture(scope="module")
def vr(tmp_path_factory):
    """The coloured-mesh replica imported, measured and reported (every row, and once more over
    distinct geometries)."""
    root = tmp_path_factory.mktemp("vr")
    table = root / "All_Stimuli_MOS_and_MLE.csv"
    mos_standins.write_nehme_vr(table, root / "Stimuli_Format_Obj")
    out = import_scores(table, root / "Stimuli_Format_Obj", root / "ds", VR, progress=False)
    measure(out, metrics="chamfer,hausdorff", samples=1000, jobs=1, progress=False)
    for name, distinct in (("report", False), ("distinct", True)):
        report(out, root / name, n_boot=50, progress=False, draw=False,
               distinct_geometry=distinct)
    return root, table


@pytest.mark.slow
def test_the_human_score_section_says_what_was_imported(vr):
    root, table = vr
    page = (root / "report" / "index.html").read_text()
    human = _section(page, "human")
    assert "<b>MOS</b>, a mean opinion score: higher is better; column <code>MOS</code>" in human
    assert "on the scale 1..5" in human
    assert (f"table All_Stimuli_MOS_and_MLE.csv: 480 rows, sha256 <code>{sha256_file(table)}"
            "</code>") in human
    assert "rows of one mesh averaged over Viewpoint, Animation (6 rows per mesh)" in human
    assert "<th>miu</th>" not in human and "<th>bt</th>" not in human and "jod" not in human
    raw = pd.read_csv(table)
    aix = raw[(raw.Source_model == "Aix") & (raw.Distortion_type == "QuantGeom")
              & (raw.Distortion_strength == 1)]["MOS"].mean()
    assert (f"<td class=text>Aix/Aix_QuantGeom_1.obj</td><td>{aix:.3f}</td><td>6</td>") in human
    summary = json.loads((root / "report" / "report.json").read_text())
    assert summary["imported_scores"]["score_kind"] == "MOS"
    assert summary["observers_provenance"]["kind"] == "imported MOS"
    assert summary["imported_scores"]["tables"][0]["sha256"] == sha256_file(table)


@pytest.mark.slow
def test_the_pooled_tables_and_the_shared_geometries_are_on_the_page(vr):
    root, _ = vr
    page = (root / "report" / "index.html").read_text()
    pooled = _section(page, "pooled")
    tidy = pd.read_csv(root / "report" / "pooled.csv")
    row = tidy[(tidy.group == "all") & (tidy.metric == "chamfer") & (tidy.criterion == "srocc")]
    value, low, high = (f"{row[c].iloc[0]:.3f}" for c in ("value", "ci_low", "ci_high"))
    assert f"{value} [{low}, {high}]" in pooled
    assert "<th>all</th><th>QuantGeom</th><th>QuantLAB</th><th>SimpMesh</th><th>SimpVal</th>" \
        in pooled
    assert "<a href='tables/pooled_srocc.md'>md</a>" in pooled
    geometry = _section(page, "geometry")
    # QuantLAB changes only the colours: 4 meshes per source with the reference's geometry
    assert "80 rated meshes are 65 distinct geometries" in geometry
    assert "<tr><th>Aix</th><td>16</td><td>13</td><td>4</td><td>4</td></tr>" in geometry
    assert "every rated mesh is a row" in geometry
    distinct = _section((root / "distinct" / "index.html").read_text(), "geometry")
    assert "one row per distinct geometry (--distinct-geometry) (80 rows → 65" in distinct
    assert _section(page, "direction") is None and _section(page, "kinds") is not None


def test_a_flipped_direction_and_a_table_without_levels(tmp_path):
    table = tmp_path / "liris_masking_mos.csv"
    mos_standins.write_liris_masking(table, tmp_path / "LIRIS_Mask")
    # an impairment score imported as higher-is-better, and no level column
    out = import_scores(table, tmp_path / "LIRIS_Mask", tmp_path / "ds",
                        Mapping(score="MOS", kind="region"), progress=False)
    measure(out, metrics="chamfer,hausdorff", samples=1000, jobs=1, progress=False)
    report(out, tmp_path / "report", n_boot=0, progress=False, draw=False)
    page = (tmp_path / "report" / "index.html").read_text()
    direction = _section(page, "direction")
    assert "metrics correlate negatively with the human scores (pooled SROCC over all " \
           "stimuli): the scores were imported as higher-is-better; if the table is a DMOS or " \
           "impairment score, import it again with --lower-is-better." in direction
    assert page.index('<section id="overview">') < page.index('<section id="direction">') \
        < page.index('<section id="metrics">')
    kinds = _section(page, "kinds")
    assert "<h2>Per distortion kind and monotonicity</h2>" in kinds
    assert "The imported table gives no distortion level" in kinds
    assert _section(page, "monotonicity") is None
    assert "<b>Observers:</b> imported MOS — 1 table (liris_masking_mos.csv)" in page
    assert _section(page, "geometry") is None        # every mesh has its own geometry
