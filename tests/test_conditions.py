"""A study in the Geo-metric layout, made small, through the command line: scores per viewing
condition with the reference rated once per kind, Windows paths, levels from magnitudes (one kind
descending), metric values from elsewhere with a not-applicable sentinel; then every way the
report covers conditions (each, pooled, average, one), checked against scipy on the table's own
numbers."""
from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from geo_standins import distorted
from mos_standins import reference_mesh, write_obj
from shape_grading.cli import main as cli_main

OBJECTS = ("BFA01", "BFB02", "BMA03", "BMW04")
MAGNITUDES = {"Noise_f0.01": ("Noise_f0.01_a05.0000", "Noise_f0.01_a08.3330",
                              "Noise_f0.01_a15.0000"),
              "Simp": ("Simp_p25.00", "Simp_p12.50", "Simp_p03.12")}
CONDITIONS = ("near", "far")
IMPORT = ["--reference-column", "stimuli\\{basemesh}\\{basemesh}-ref.obj",
          "--distorted-column", "stimuli\\{basemesh}\\{basemesh}-{magnitude}.obj",
          "--score-column", "JOD", "--object-column", "basemesh", "--kind-column", "dst_type",
          "--condition-column", "setting", "--id-column", "magnitude",
          "--id-regex", r".+_(?P<level>[a-z][0-9.]+)", "--descending-levels", "Simp"]


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """The tables and stand-ins: JOD per (mesh, condition), the reference at 0 in each kind and
    condition; values of a distance ``D`` that tracks the JOD with noise, and ``V``, -1 (not
    applicable) on Simp."""
    root = tmp_path_factory.mktemp("conditions")
    rng = np.random.default_rng(11)
    scores, values = [], []
    for obj in OBJECTS:
        ref = reference_mesh(obj, subdivisions=1)
        write_obj(ref, root / "meshes" / "stimuli" / obj / f"{obj}-ref.obj")
        for kind, magnitudes in MAGNITUDES.items():
            values.append({"path": f"stimuli\\{obj}\\{obj}-ref.obj", "type": kind,
                           "D": 0.0, "V": -1.0 if kind == "Simp" else 0.0})
            for condition in CONDITIONS:
                scores.append({"basemesh": obj, "dst_type": kind, "setting": condition,
                               "magnitude": "ref", "JOD": 0.0})
            for i, magnitude in enumerate(magnitudes):
                stem = f"{obj}-{magnitude}"
                write_obj(distorted(ref, stem), root / "meshes" / "stimuli" / obj / f"{stem}.obj")
                badness = (i + 1) * (1.5 if condition == "near" else 1.0)
                values.append({"path": f"stimuli\\{obj}\\{stem}.obj", "type": kind,
                               "D": badness + rng.normal(0, 0.6),
                               "V": -1.0 if kind == "Simp" else badness + rng.normal(0, 1)})
                for condition in CONDITIONS:
                    scale = 1.4 if condition == "near" else 0.8
                    scores.append({"basemesh": obj, "dst_type": kind, "setting": condition,
                                   "magnitude": magnitude,
                                   "JOD": -scale * (i + 1) + rng.normal(0, 0.5)})
    scores, values = pd.DataFrame(scores), pd.DataFrame(values)
    scores.to_csv(root / "JODPerMesh.csv", index=False, float_format="%.17g")
    values.to_csv(root / "values.csv", index=False, float_format="%.17g")
    return root, scores, values


@pytest.fixture(scope="module")
def imported(study):
    root, _, _ = study
    out = root / "ds"
    assert cli_main(["import-scores", str(root / "JODPerMesh.csv"), "--meshes",
                     str(root / "meshes"), "--out", str(out), *IMPORT, "--link"]) == 0
    for name, sentinel in (("D", []), ("V", ["--not-applicable=-1"])):
        assert cli_main(["import-values", str(root / "values.csv"), "--dataset", str(out),
                         "--name", name, "--mesh-column", "path", "--kind-column", "type",
                         "--lower-is-better", *sentinel]) == 0
    return out


def _expected(scores, values, condition=None, kinds=("Noise_f0.01", "Simp"), metric="D",
              average=False):
    """Spearman and Kendall of -value against JOD over the table's rows, as scipy gives them."""
    values = values.assign(
        basemesh=values["path"].str.split("\\").str[1],
        magnitude=values["path"].str.extract(r"-([^-\\]+)\.obj$")[0]).rename(
        columns={"type": "dst_type"})
    rows = scores.merge(values, on=["basemesh", "dst_type", "magnitude"], validate="many_to_one")
    rows = rows[rows["dst_type"].isin(kinds)]
    if condition is not None:
        rows = rows[rows["setting"] == condition]
    if average:
        rows = rows.groupby(["basemesh", "dst_type", "magnitude"]).agg(
            JOD=("JOD", "mean"), **{metric: (metric, "first")}).reset_index()
    return (stats.spearmanr(-rows[metric], rows["JOD"])[0],
            stats.kendalltau(-rows[metric], rows["JOD"])[0], len(rows))


def _pooled(folder):
    table = pd.read_csv(folder / "pooled.csv", keep_default_na=False, na_values=[""])
    return table.set_index(["condition", "group", "metric", "criterion"])


def test_the_import_keeps_conditions_levels_and_the_reference_per_kind(study, imported, capsys):
    root, _, _ = study
    info = json.loads((imported / "dataset.json").read_text())
    simp = {m["level"]: (m["level_value"], m["level_text"]) for m in info["meshes"]
            if m["object"] == "BFA01" and m["kind"] == "Simp" and not m.get("reference")}
    assert simp == {1: (25.0, "p25.00"), 2: (12.5, "p12.50"), 3: (3.12, "p03.12")}
    refs = [m for m in info["meshes"] if m.get("reference")]
    assert sorted((m["object"], m["kind"], m["level"]) for m in refs) == sorted(
        (o, k, 0) for o in OBJECTS for k in MAGNITUDES)
    assert all(m["path"] == info["objects"][m["object"]]["path"] for m in refs)
    human = pd.read_csv(imported / "human" / "human_scores.csv")
    assert len(human) == len(OBJECTS) * 2 * 4 * 2 and set(human["condition"]) == set(CONDITIONS)
    cells = pd.read_csv(imported / "measure" / "metrics.csv", keep_default_na=False)
    v = cells[cells.metric == "V"]
    assert (v[v.kind == "Simp"]["error"] == "n/a: the table gives -1 (not applicable)").all()
    assert (v[(v.kind != "Simp") & (v.level == 0)]["value"].astype(float) == 0).all()
    sidecar = json.loads((imported / "human" / "human_scores.json").read_text())
    assert sidecar["conditions"]["rows"] == {"near": 32, "far": 32}
    assert sidecar["references"]["stimuli"] == 8 and sidecar["n_meshes"] == 24
    # a kind that --descending-levels names but the table lacks, and a level with two numbers
    code = cli_main(["import-scores", str(root / "JODPerMesh.csv"), "--meshes",
                     str(root / "meshes"), "--out", str(root / "bad"), *IMPORT[:-1], "Smp"])
    err = capsys.readouterr().err
    assert code == 2 and ("--descending-levels: Smp: no such kind (the table's kinds: "
                          "Noise_f0.01, Simp)") in err
    two = [*IMPORT[:IMPORT.index("--id-regex")], "--level-column", "magnitude"]
    two.remove("--id-column")
    two.remove("magnitude")
    code = cli_main(["import-scores", str(root / "JODPerMesh.csv"), "--meshes",
                     str(root / "meshes"), "--out", str(root / "bad"), *two])
    err = capsys.readouterr().err
    assert code == 2 and ("level 'Noise_f0.01_a05.0000' of column 'magnitude' has 2 numbers "
                          "(0.01, 05.0000)") in err


def test_each_condition_and_all_pooled_with_the_reference_per_kind(study, imported, tmp_path):
    _, scores, values = study
    out = tmp_path / "report"
    assert cli_main(["report", "--dataset", str(imported), "--out", str(out), "--bootstrap", "0",
                     "--no-figures", "--reference-as-stimulus", "--kind-set", "noSimp=-Simp"]) == 0
    top = _pooled(out)
    kinds = {"all": ("Noise_f0.01", "Simp"), "Noise_f0.01": ("Noise_f0.01",), "Simp": ("Simp",),
             "noSimp": ("Noise_f0.01",)}
    for condition in (*CONDITIONS, "all"):
        for group, members in kinds.items():
            rho, tau, n = _expected(scores, values, None if condition == "all" else condition,
                                    members)
            assert top.at[(condition, group, "D", "srocc"), "value"] == pytest.approx(rho,
                                                                                      abs=1e-6)
            assert top.at[(condition, group, "D", "krocc"), "value"] == pytest.approx(tau,
                                                                                      abs=1e-6)
            assert top.at[(condition, group, "D", "srocc"), "n"] == n
        # V is not applicable on Simp: n/a wherever Simp is pooled, its value elsewhere
        assert np.isnan(top.at[(condition, "all", "V", "srocc"), "value"])
        assert top.at[(condition, "all", "V", "srocc"), "note"].startswith(
            "not applicable on Simp")
        rho, _, _ = _expected(scores, values, None if condition == "all" else condition,
                              ("Noise_f0.01",), metric="V")
        assert top.at[(condition, "noSimp", "V", "srocc"), "value"] == pytest.approx(rho,
                                                                                     abs=1e-6)
    # one report per condition beside it, with that condition's block; the page links them
    summary = json.loads((out / "report.json").read_text())
    assert summary["conditions"]["mode"] == "each"
    assert [r["href"] for r in summary["conditions"]["reports"]] == [
        "conditions/near/index.html", "conditions/far/index.html"]
    page = (out / "index.html").read_text()
    assert 'href="conditions/near/index.html"' in page and "Pooled over the 2 viewing" in page
    assert "4 objects, 24 distorted meshes and 8 reference stimuli." in page
    for condition in CONDITIONS:
        own = _pooled(out / "conditions" / condition)
        assert set(own.index.get_level_values("condition")) == {condition}
        pd.testing.assert_series_equal(own["value"], top.loc[[condition]]["value"])
        sub = json.loads((out / "conditions" / condition / "report.json").read_text())
        assert sub["conditions"]["condition"] == condition
        assert sub["conditions"]["parent"] == "../../index.html"
    # per object, every (mesh, condition) a row, the reference in each kind
    bench = pd.read_csv(out / "benchmark.csv").set_index(["metric", "object", "criterion"])
    assert bench.at[("D", "BFA01", "srocc"), "n"] == 2 * 2 * 4


def test_averaged_over_conditions_or_one_condition_alone(study, imported, tmp_path, capsys):
    _, scores, values = study
    out = tmp_path / "average"
    assert cli_main(["report", "--dataset", str(imported), "--out", str(out), "--bootstrap", "0",
                     "--no-figures", "--conditions", "average"]) == 0
    rho, _, n = _expected(scores[scores.magnitude != "ref"], values, average=True)
    pooled = _pooled(out)
    assert pooled.at[(np.nan, "all", "D", "srocc"), "value"] == pytest.approx(rho, abs=1e-6)
    assert pooled.at[(np.nan, "all", "D", "srocc"), "n"] == n == 24
    assert json.loads((out / "report.json").read_text())["conditions"]["line"].startswith(
        "Scores averaged over the 2 viewing conditions")
    assert not (out / "conditions").exists()
    one = tmp_path / "far"
    assert cli_main(["report", "--dataset", str(imported), "--out", str(one), "--bootstrap", "0",
                     "--no-figures", "--condition", "far"]) == 0
    rho, _, n = _expected(scores[scores.magnitude != "ref"], values, "far")
    assert _pooled(one).at[("far", "all", "D", "srocc"), "value"] == pytest.approx(rho, abs=1e-6)
    assert "Condition far only" in (one / "index.html").read_text()
    assert cli_main(["report", "--dataset", str(imported), "--out", str(tmp_path / "x"),
                     "--condition", "close"]) == 2
    assert ("no condition 'close' in the scores (its conditions: near, far)"
            in capsys.readouterr().err)
