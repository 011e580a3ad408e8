"""``shape-grading import-scores`` on replicas made here of the tables that human-rated mesh
datasets publish: the Nehmé et al. 2021 coloured-mesh CSV, the Graphics-LPIPS fold lists and a
generic three-column CSV. Their meshes are small icospheres, distorted a little."""
import json

import numpy as np
import pandas as pd
import pytest
import trimesh
from scipy import stats

from shape_grading.benchmark.measure import measure
from shape_grading.benchmark.report import report, scores_source
from shape_grading.cli import main as cli_main
from shape_grading.dataset.reader import Dataset
from shape_grading.dataset.scores_import import ImportScoresError, Mapping, import_scores
from shape_grading.fileio import sha256_file
from shape_grading.outputs import read_human_scores

METRICS = "chamfer,hausdorff"      # fast; one lower-is-better pair is all the sign tests need
SIGMAS = (0.004, 0.012, 0.03, 0.06)

# the real header of All_Stimuli_MOS_and_MLE.csv, its last column name ends with a space
NEHME2021_HEADER = ["Stimuli", "Source_model", "Distortion_type", "Distortion_type_aka",
                    "Distortion_strength", "Viewpoint", "Animation", "MOS", "CI",
                    "recovered MOS by MLE", "CI of the recovered scores (by MLE) "]
# the real header of the Graphics-LPIPS fold lists (every field quoted)
LPIPS_HEADER = ["Model", "stimulus", "MOS", "VP1", "VP2", "VP3", "VP4", "TotalPatches"]


def _sphere(radius=1.0, stretch=1.0):
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=radius)
    mesh.vertices[:, 2] *= stretch
    return mesh


def _noisy(mesh, sigma, seed):
    rng = np.random.default_rng(seed)
    return trimesh.Trimesh(mesh.vertices + rng.normal(0, sigma, mesh.vertices.shape),
                           mesh.faces, process=False)


def _mos(sigma, rng):
    """A MOS on a 1..5 scale that falls with the noise, not exactly in its order."""
    return float(np.clip(5 - 60 * sigma + rng.normal(0, 0.4), 1, 5))


def make_nehme2021(root):
    """2 sources × 2 distortion types × 2 strengths, each mesh rated in 3 viewpoints × 2
    animations: the layout of All_Stimuli_MOS_and_MLE.csv (meshes in an assumed folder layout)."""
    rng = np.random.default_rng(1)
    meshes = root / "Final_VertexColor_DB" / "Stimuli_Format_Obj"
    rows = []
    for i, source in enumerate(("Aix", "Fish")):
        ref = _sphere(1.0 + i, 1.0 + 0.3 * i)
        (meshes / source).mkdir(parents=True)
        ref.export(meshes / source / f"{source}.obj")
        for j, (kind, aka) in enumerate((("QuantGeom", "QGeo"), ("SimpVal", "SCol"))):
            for strength in (1, 2):
                sigma = SIGMAS[strength - 1 + 2 * j] * (1 + i)
                _noisy(ref, sigma, seed=10 * i + 3 * j + strength).export(
                    meshes / source / f"{source}_{kind}_{strength}.obj")
                base = _mos(sigma / (1 + i), rng)
                for vp in (1, 2, 3):
                    for anim in ("R", "Z"):
                        mos = float(np.clip(base + rng.normal(0, 0.2), 1, 5))
                        rows.append([f"{source}_{kind}_{strength}_{vp}_{anim}", source, kind, aka,
                                     strength, vp, anim, mos, 0.3, mos + 0.01, 0.28])
    table = root / "All_Stimuli_MOS_and_MLE.csv"
    pd.DataFrame(rows, columns=NEHME2021_HEADER).to_csv(table, index=False)
    return table, meshes.parent


NEHME2021_ARGS = ["--reference-column", "{Source_model}",
                  "--distorted-column", "{Source_model}_{Distortion_type}_{Distortion_strength}",
                  "--score-column", "MOS", "--object-column", "Source_model",
                  "--kind-column", "Distortion_type", "--level-column", "Distortion_strength",
                  "--group-by", "Viewpoint,Animation", "--higher-is-better", "--scale", "1,5"]


def make_lpips_folds(root):
    """Graphics-LPIPS fold k0: a test and a train list; MOS in [0, 1], 0 = imperceptible."""
    rng = np.random.default_rng(2)
    meshes = root / "TexturedDB"
    meshes.mkdir(parents=True)
    rows = []
    for i, model in enumerate(("170516_mia337_032122_600_200Kfaces_8192px_OBJ", "pizza_bakedUV")):
        ref = _sphere(1.0, 1.0 + 0.5 * i)
        ref.export(meshes / f"{model}.obj")
        for j, (simp, q) in enumerate(((1, 90), (3, 50), (6, 25), (9, 10))):
            stimulus = f"{model}_simpL{simp}_qp10_qt8_decompJPEG_1024x1024_Q{q}"
            sigma = SIGMAS[j]
            _noisy(ref, sigma, seed=20 + 4 * i + j).export(meshes / f"{stimulus}.obj")
            impairment = float(np.clip(12 * sigma + rng.normal(0, 0.08), 0, 1))
            rows.append([model, stimulus, impairment, 72, 48, 64, 55, 239])
    frame = pd.DataFrame(rows, columns=LPIPS_HEADER)
    test = root / "TexturedDB_20%_TestList_withnbPatchesPerVP_threth0.6_k0.csv"
    train = root / "TexturedDB_80%_TrainList_withnbPatchesPerVP_threth0.6_k0.csv"
    frame.iloc[::4].to_csv(test, index=False, quoting=1)      # quoting=1: QUOTE_ALL
    frame.drop(frame.index[::4]).to_csv(train, index=False, quoting=1)
    return [test, train], meshes


LPIPS_ARGS = ["--reference-column", "Model", "--distorted-column", "stimulus",
              "--score-column", "MOS", "--lower-is-better", "--scale", "0,1"]


def make_generic(root, n_objects=2, sigmas=SIGMAS, score="score"):
    """reference,distorted,score with paths relative to the meshes folder."""
    rng = np.random.default_rng(3)
    meshes = root / "meshes"
    (meshes / "refs").mkdir(parents=True)
    (meshes / "tests").mkdir()
    rows = []
    for i in range(n_objects):
        name = f"shape{i}"
        ref = _sphere(1.0, 1.0 + 0.4 * i)
        ref.export(meshes / "refs" / f"{name}.ply")
        for j, sigma in enumerate(sigmas):
            rel = f"tests/{name}_v{j}.ply"
            _noisy(ref, sigma, seed=40 + 10 * i + j).export(meshes / rel)
            rows.append({"reference": f"refs/{name}.ply", "distorted": rel,
                         score: _mos(sigma, rng)})
    table = root / "scores.csv"
    pd.DataFrame(rows).to_csv(table, index=False)
    return table, meshes


def _benchmark(dataset, tmp_path):
    measure(dataset, metrics=METRICS, jobs=1, progress=False)
    report(dataset, tmp_path / "report", n_boot=0, progress=False, draw=False)
    return pd.read_csv(tmp_path / "report" / "benchmark.csv")


def _expected(per_mesh: pd.DataFrame, metric_table: pd.DataFrame, higher_is_better: bool):
    """Per (metric, object): PLCC/SROCC/KROCC of the metric's goodness with the table's score
    (negated for a lower-is-better table), straight from scipy.stats."""
    out = {}
    for (metric, obj), part in metric_table.groupby(["metric", "object"]):
        merged = part.merge(per_mesh, on=["object", "kind", "level"])
        goodness = -merged["value"].to_numpy()            # both metrics are lower-is-better
        score = merged["table_score"].to_numpy()
        human = score if higher_is_better else -score
        out[metric, obj] = {"plcc": stats.pearsonr(goodness, human)[0],
                            "srocc": stats.spearmanr(goodness, human)[0],
                            "krocc": stats.kendalltau(goodness, human)[0]}
    return out


def _check_against(bench, expected):
    assert expected
    for (metric, obj), values in expected.items():
        for criterion, value in values.items():
            got = bench[(bench.metric == metric) & (bench.object == obj)
                        & (bench.criterion == criterion)]["value"]
            assert len(got) == 1
            assert got.iloc[0] == pytest.approx(value, abs=1e-6), (metric, obj, criterion)


def test_nehme2021_replica_groups_viewpoints_and_matches_scipy(tmp_path):
    table, meshes = make_nehme2021(tmp_path)
    out = tmp_path / "ds"
    assert cli_main(["import-scores", str(table), "--meshes", str(meshes), "--out", str(out),
                     *NEHME2021_ARGS]) == 0
    ds = Dataset(out)
    assert ds.objects == ["Aix", "Fish"] and len(ds.meshes) == 8
    assert {(m.kind, m.level) for m in ds.meshes} == {(k, s) for k in ("QuantGeom", "SimpVal")
                                                      for s in (1, 2)}
    human, provenance = read_human_scores(out / "human" / "human_scores.csv")
    assert provenance["observers"] == "human" and provenance["source"] == "import-scores"
    assert provenance["tables"][0]["sha256"] == sha256_file(table)
    assert provenance["grouped"] == {"by": ["Viewpoint", "Animation"], "rows_per_mesh": [6]}
    assert set(human["n_rows"]) == {6} and set(human["observers"]) == {"human"}
    raw = pd.read_csv(table)
    means = raw.groupby(["Source_model", "Distortion_type", "Distortion_strength"])["MOS"].mean()
    for r in human.itertuples():
        assert r.miu == pytest.approx(means[r.object, r.kind, r.level])
    per_mesh = means.rename("table_score").reset_index().rename(columns={
        "Source_model": "object", "Distortion_type": "kind", "Distortion_strength": "level"})
    bench = _benchmark(out, tmp_path)
    metric_table = pd.read_csv(out / "measure" / "metrics.csv")
    _check_against(bench, _expected(per_mesh, metric_table, higher_is_better=True))
    summary = json.loads((tmp_path / "report" / "report.json").read_text())
    assert "All_Stimuli_MOS_and_MLE.csv" in summary["scores_source"]
    assert "averaged over Viewpoint, Animation" in summary["scores_source"]
    page = (tmp_path / "report" / "index.html").read_text()
    assert "imported human scores from All_Stimuli_MOS_and_MLE.csv" in page
    assert "Scores: imported human scores" in (tmp_path / "report/tables/srocc.md").read_text()


def test_lpips_folds_replica_is_lower_is_better_and_keeps_the_sign(tmp_path):
    tables, meshes = make_lpips_folds(tmp_path)
    out = tmp_path / "ds"
    assert cli_main(["import-scores", *map(str, tables), "--meshes", str(meshes), "--out",
                     str(out), *LPIPS_ARGS]) == 0
    ds = Dataset(out)
    assert len(ds.objects) == 2 and len(ds.meshes) == 8
    assert {m.kind for m in ds.meshes} == {"unknown"}
    assert sorted(m.level for m in ds.meshes_of("pizza_bakedUV")) == [1, 2, 3, 4]
    human, provenance = read_human_scores(out / "human" / "human_scores.csv")
    assert provenance["higher_is_better"] is False
    assert [t["name"] for t in provenance["tables"]] == [t.name for t in tables]
    assert (human["miu"] == -human["score"]).all()
    raw = pd.concat([pd.read_csv(t) for t in tables])
    stim = dict(zip(raw["stimulus"], raw["MOS"]))
    per_mesh = human[["object", "kind", "level"]].assign(
        table_score=[stim[s] for s in human["stimulus"]])
    bench = _benchmark(out, tmp_path)
    metric_table = pd.read_csv(out / "measure" / "metrics.csv")
    expected = _expected(per_mesh, metric_table, higher_is_better=False)
    _check_against(bench, expected)
    # an impairment that rises with the noise: a distance agrees with people (positive SROCC)
    srocc = bench[(bench.criterion == "srocc") & (bench.object == "average")
                  & (bench.metric == "chamfer")]["value"].iloc[0]
    assert srocc > 0.5
    assert "lower is better in the table" in json.loads(
        (tmp_path / "report" / "report.json").read_text())["scores_source"]


@pytest.mark.slow
def test_the_sign_of_srocc_for_mos_and_dmos(tmp_path):
    """The same meshes scored as a MOS (higher better) and as a DMOS (lower better): the same
    positive SROCC for a distance; a DMOS imported as higher-is-better flips it."""
    table, meshes = make_generic(tmp_path)
    mos = pd.read_csv(table)
    dmos_table = tmp_path / "dmos.csv"
    mos.assign(score=6 - mos["score"]).to_csv(dmos_table, index=False)
    results, warnings = {}, {}
    for label, path, higher in (("mos", table, True), ("dmos", dmos_table, False),
                                ("dmos_wrong", dmos_table, True)):
        out = tmp_path / label
        import_scores(path, meshes, out, Mapping(higher_is_better=higher), progress=False)
        bench = _benchmark(out, tmp_path / f"r_{label}")
        per_object = bench[(bench.criterion == "srocc") & (bench.metric == "chamfer")
                           & (bench.object != "average")]
        results[label] = per_object.set_index("object")["value"]
        summary = json.loads((tmp_path / f"r_{label}" / "report" / "report.json").read_text())
        warnings[label] = summary["direction_warning"]
    assert (results["mos"] > 0).all()
    pd.testing.assert_series_equal(results["mos"], results["dmos"])
    pd.testing.assert_series_equal(results["dmos_wrong"], -results["mos"])
    assert warnings["mos"] is None and warnings["dmos"] is None
    assert warnings["dmos_wrong"] == (
        "2 of 2 metrics correlate negatively with the human scores (pooled SROCC over all "
        "stimuli): the scores were imported as higher-is-better; if the table is a DMOS or "
        "impairment score, import it again with --lower-is-better.")


@pytest.mark.slow
def test_generic_replica_runs_through_run_dataset(tmp_path):
    table, meshes = make_generic(tmp_path, n_objects=2, sigmas=SIGMAS[:3])
    out = tmp_path / "ds"
    assert cli_main(["import-scores", str(table), "--meshes", str(meshes), "--out", str(out),
                     "--link"]) == 0
    ds = Dataset(out)
    assert all((out / m["path"]).is_symlink() for m in ds.info["meshes"])
    run_out = tmp_path / "run"
    assert cli_main(["run", "--dataset", str(out), "--out", str(run_out), "--bootstrap", "0",
                     "--jobs", "1", "--no-figures"]) == 0
    bench = pd.read_csv(run_out / "report" / "benchmark.csv")
    human, _ = read_human_scores(out / "human" / "human_scores.csv")
    raw = pd.read_csv(table)
    per_mesh = human[["object", "kind", "level"]].assign(
        table_score=[raw.set_index("distorted").at[s, "score"] for s in human["stimulus"]])
    metric_table = pd.read_csv(run_out / "measure" / "metrics.csv")
    metric_table = metric_table[metric_table.metric.isin(METRICS.split(","))]
    _check_against(bench, _expected(per_mesh, metric_table, higher_is_better=True))
    assert set(bench["observers"]) == {"human"}


def test_without_levels_the_report_leaves_out_what_needs_them_and_says_why(tmp_path):
    table, meshes = make_generic(tmp_path)
    out = tmp_path / "ds"
    import_scores(table, meshes, out, progress=False)
    _benchmark(out, tmp_path)
    report_dir = tmp_path / "report"
    summary = json.loads((report_dir / "report.json").read_text())
    assert summary["omitted"].startswith("The imported table gives no distortion level")
    assert not (report_dir / "kinds.csv").exists()
    assert not (report_dir / "monotonicity.csv").exists()
    assert summary["imported_scores"]["levels"].startswith("none in the table")
    assert summary["pooled"]["groups"] == [{"condition": "", "group": "all", "n": 8,
                                            "n_objects": 2}]
    # with levels (the coloured-mesh replica) both are written and nothing is omitted
    table, meshes = make_nehme2021(tmp_path / "levels")
    import_scores(table, meshes, tmp_path / "levels" / "ds", Mapping(
        reference="{Source_model}", distorted="{Source_model}_{Distortion_type}_"
        "{Distortion_strength}", score="MOS", object="Source_model", kind="Distortion_type",
        level="Distortion_strength", group_by=("Viewpoint", "Animation")), progress=False)
    _benchmark(tmp_path / "levels" / "ds", tmp_path / "levels")
    summary = json.loads((tmp_path / "levels" / "report" / "report.json").read_text())
    assert summary["omitted"] is None and (tmp_path / "levels" / "report" / "kinds.csv").is_file()
    assert [g["group"] for g in summary["pooled"]["groups"]] == ["all", "QuantGeom", "SimpVal"]


def test_xlsx_table(tmp_path):
    pytest.importorskip("openpyxl")
    table, meshes = make_generic(tmp_path, score="MOS")
    xlsx = tmp_path / "scores.xlsx"
    pd.read_csv(table).to_excel(xlsx, index=False, sheet_name="MOS")
    out = tmp_path / "ds"
    import_scores([xlsx], meshes, out, Mapping(score="MOS", sheet="MOS"), progress=False)
    human, provenance = read_human_scores(out / "human" / "human_scores.csv")
    assert len(human) == 8 and provenance["tables"][0]["sheet"] == "MOS"
    assert sorted(human["score"]) == pytest.approx(sorted(pd.read_csv(table)["MOS"]))


# ------------------------------------------------------------------------------ refusals

def _refused(tmp_path, table, meshes, capsys, *extra):
    out = tmp_path / "refused"
    code = cli_main(["import-scores", str(table), "--meshes", str(meshes), "--out", str(out),
                     *extra])
    err = capsys.readouterr().err
    assert code == 2
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".refused")]
    return err


def _edit(table, change):
    frame = pd.read_csv(table, dtype=str, keep_default_na=False)
    frame = change(frame)
    frame.to_csv(table, index=False)


def test_refuses_a_missing_mesh(tmp_path, capsys):
    table, meshes = make_generic(tmp_path)
    (meshes / "tests" / "shape1_v2.ply").unlink()
    err = _refused(tmp_path, table, meshes, capsys)
    assert "scores.csv: row 8: distorted mesh 'tests/shape1_v2.ply' not found" in err


def test_refuses_an_unreadable_mesh(tmp_path, capsys):
    table, meshes = make_generic(tmp_path)
    (meshes / "tests" / "shape0_v1.ply").write_text("ply\nthis is not a mesh\n")
    err = _refused(tmp_path, table, meshes, capsys)
    assert "unreadable mesh" in err and "scores.csv: row 3:" in err
    assert "shape0_v1.ply" in err


def test_refuses_a_duplicated_mesh(tmp_path, capsys):
    table, meshes = make_generic(tmp_path)
    _edit(table, lambda f: f.assign(distorted=f["distorted"].where(
        f.index != 2, f["distorted"][1])))
    err = _refused(tmp_path, table, meshes, capsys)
    assert "scores.csv: row 4: mesh tests/shape0_v1.ply is scored again" in err
    assert "first in scores.csv row 3" in err and "--group-by" in err


def test_refuses_a_score_that_is_not_a_number(tmp_path, capsys):
    table, meshes = make_generic(tmp_path)
    _edit(table, lambda f: f.assign(score=f["score"].where(f.index != 5, "n.a.")))
    err = _refused(tmp_path, table, meshes, capsys)
    assert "scores.csv: row 7: score 'score' is not a number ('n.a.')" in err


def test_refuses_an_empty_score_and_one_outside_the_scale(tmp_path, capsys):
    table, meshes = make_generic(tmp_path)
    _edit(table, lambda f: f.assign(score=f["score"].where(f.index != 0, "").where(
        f.index != 4, "7.5")))
    err = _refused(tmp_path, table, meshes, capsys, "--scale", "1,5")
    assert "row 2: score 'score' is not a number ('')" in err
    assert "row 6: score 7.5 is outside the scale 1..5" in err


def test_refuses_an_object_with_fewer_than_three_meshes(tmp_path, capsys):
    table, meshes = make_generic(tmp_path)
    _edit(table, lambda f: f.drop(index=[4, 5]))
    err = _refused(tmp_path, table, meshes, capsys)
    assert "scores.csv: rows 6, 7: object 'shape1' has 2 distorted meshes" in err


def test_every_problem_is_listed_at_once(tmp_path, capsys):
    table, meshes = make_generic(tmp_path)
    (meshes / "tests" / "shape1_v0.ply").unlink()
    _edit(table, lambda f: f.assign(score=f["score"].where(f.index != 0, "x")))
    err = _refused(tmp_path, table, meshes, capsys)
    assert "row 2: score" in err and "row 6: distorted mesh" in err


def test_refuses_a_missing_column_and_names_the_columns(tmp_path, capsys):
    table, meshes = make_generic(tmp_path)
    err = _refused(tmp_path, table, meshes, capsys, "--score-column", "MOS")
    assert "no column 'MOS'" in err and "'reference', 'distorted', 'score'" in err


def test_refuses_a_duplicate_within_a_group(tmp_path, capsys):
    table, meshes = make_nehme2021(tmp_path)
    _edit(table, lambda f: f.assign(Viewpoint=f["Viewpoint"].where(f.index != 1, "1").where(
        f.index != 0, "1")).assign(Animation=f["Animation"].where(f.index != 1, "R")))
    err = _refused(tmp_path, table, meshes, capsys, *NEHME2021_ARGS)
    assert "All_Stimuli_MOS_and_MLE.csv: row 3: mesh Stimuli_Format_Obj/Aix/Aix_QuantGeom_1.obj is scored again " \
           "with the same Viewpoint, Animation; first in All_Stimuli_MOS_and_MLE.csv row 2" in err


def test_refuses_an_existing_folder_unless_overwrite(tmp_path, capsys):
    table, meshes = make_generic(tmp_path)
    out = tmp_path / "ds"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    assert cli_main(["import-scores", str(table), "--meshes", str(meshes), "--out",
                     str(out)]) == 2
    assert "exists and is not empty" in capsys.readouterr().err
    assert (out / "keep.txt").is_file()
    assert cli_main(["import-scores", str(table), "--meshes", str(meshes), "--out", str(out),
                     "--overwrite"]) == 0
    assert not (out / "keep.txt").exists() and Dataset(out).meshes


def test_resolves_by_name_and_refuses_an_ambiguous_name(tmp_path, capsys):
    table, meshes = make_generic(tmp_path)
    _edit(table, lambda f: f.assign(distorted=f["distorted"].str.replace(
        r"^tests/(.*)\.ply$", r"\1", regex=True)))
    out = tmp_path / "ds"
    import_scores(table, meshes, out, progress=False)
    first = Dataset(out).info["meshes"][0]
    assert first["original"] == "tests/shape0_v0.ply"
    assert first["lookup"] == {"how": "name", "table_value": "shape0_v0"}
    (meshes / "copy").mkdir()
    (meshes / "copy" / "shape0_v2.obj").write_text("")
    with pytest.raises(ImportScoresError) as refused:
        import_scores(table, meshes, tmp_path / "ds2", progress=False)
    assert ("row 4: distorted mesh 'shape0_v2' not found under" in str(refused.value)
            and "2 files match it (by file name under --meshes): copy/shape0_v2.obj, "
            "tests/shape0_v2.ply" in str(refused.value))
    assert str(refused.value).endswith("by type: 1 ambiguous mesh")


def test_scores_source_names_the_published_release():
    line = scores_source({"source": "official", "published_sha256": "ab" * 32,
                          "published": "processed_data/iqredset/user_study_stats.json"})
    assert line.startswith("the published Shape Grading release (processed_data/")
    assert scores_source({"observers": "human"}) is None


# ------------------------------------------------------------ lookups, summaries, partial data

def test_a_match_other_than_the_path_that_is_another_rows_mesh_is_refused(tmp_path, capsys):
    """As SJTU-TMQA without its reference folder: the rated meshes of some kinds are named like
    the reference, so a search by name would find a distorted mesh as the reference."""
    table, meshes = make_generic(tmp_path)
    (meshes / "refs" / "shape0.ply").rename(meshes / "tests" / "shape0.ply")
    _edit(table, lambda f: f.assign(
        reference=f["reference"].str.replace(r"^refs/(.*)\.ply$", r"\1", regex=True),
        distorted=f["distorted"].where(f.index != 0, "tests/shape0.ply")))
    err = _refused(tmp_path, table, meshes, capsys)
    assert ("scores.csv: row 3: reference mesh 'shape0' is not at that path under "
            f"{meshes}; the file found by file name under --meshes, tests/shape0.ply, is the "
            "rated mesh of scores.csv: row 2: refused") in err
    # another extension that is another row's mesh: refused the same way
    table, meshes = make_generic(tmp_path / "ext")
    _edit(table, lambda f: f.assign(distorted=f["distorted"].where(
        f.index != 1, "tests/shape0_v0.obj")))
    err = _refused(tmp_path / "ext", table, meshes, capsys)
    assert ("row 3: distorted mesh 'tests/shape0_v0.obj' is not at that path under "
            f"{meshes}; the file found another extension, tests/shape0_v0.ply, is the rated "
            "mesh of scores.csv: row 2: refused") in err


def test_other_extensions_are_named_in_the_output_and_dataset_json(tmp_path, capsys):
    table, meshes = make_generic(tmp_path)
    _edit(table, lambda f: f.assign(distorted=f["distorted"].str.replace(".ply", ".obj")))
    out = tmp_path / "ds"
    assert cli_main(["import-scores", str(table), "--meshes", str(meshes), "--out",
                     str(out)]) == 0
    printed = capsys.readouterr().out
    assert ("found other than at the table's path: 8 meshes (another extension 8), e.g. "
            "'tests/shape0_v0.obj' → tests/shape0_v0.ply") in printed
    entry = Dataset(out).info["meshes"][0]
    assert entry["lookup"] == {"how": "extension", "table_value": "tests/shape0_v0.obj"}
    assert Dataset(out).info["objects"]["shape0"]["lookup"] is None


def test_a_long_problem_list_ends_with_a_summary_by_type_and_the_hints(tmp_path, capsys):
    table, meshes = make_generic(tmp_path, n_objects=8)
    root = tmp_path / "downloads"
    root.mkdir()
    meshes.rename(root / "meshes")
    _edit(table, lambda f: f.assign(score=f["score"].where(f.index != 0, "x")))
    err = _refused(tmp_path, table, root / "meshes" / "tests", capsys)
    lines = err.strip().splitlines()
    assert lines[0].endswith("63 problems in the table, nothing written:")   # 31 rows × 2 + 1
    assert "… and 38 more problems" in lines
    assert lines[-3] == ("by type: 31 reference mesh not found; 31 distorted mesh not found; "
                         "1 score not a number")
    assert lines[-2].startswith("hint: the table's paths are not under --meshes") and \
        lines[-2].endswith(f"pass --meshes {root / 'meshes'}")
    assert lines[-1].startswith("hint: --skip-missing imports the rows whose meshes exist")


def test_skip_missing_imports_what_exists_and_counts_per_object(tmp_path, capsys):
    table, meshes = make_generic(tmp_path, n_objects=3)
    (meshes / "tests" / "shape0_v1.ply").unlink()          # shape0 keeps 3 of 4
    for j in (0, 1):                                       # shape1 keeps 2 of 4: left out
        (meshes / "tests" / f"shape1_v{j}.ply").unlink()
    (meshes / "refs" / "shape2.ply").unlink()              # shape2: every row skipped
    out = tmp_path / "ds"
    assert cli_main(["import-scores", str(table), "--meshes", str(meshes), "--out", str(out),
                     "--skip-missing"]) == 0
    printed = capsys.readouterr().out
    assert ("skipped 7 rows whose meshes are missing: shape0 1 of 4, shape1 2 of 4, shape2 4 "
            "of 4; left out for fewer than 3 rated meshes: shape1, shape2") in printed
    ds = Dataset(out)
    assert ds.objects == ["shape0"] and len(ds.meshes) == 3
    _, provenance = read_human_scores(out / "human" / "human_scores.csv")
    assert provenance["skipped"] == {
        "rows": 7, "left_out": ["shape1", "shape2"],
        "objects": {"shape0": {"skipped": 1, "rows": 4}, "shape1": {"skipped": 2, "rows": 4},
                    "shape2": {"skipped": 4, "rows": 4}}}


def test_meshes_with_one_geometry_are_listed_as_groups(tmp_path, capsys):
    """A colour-only variant (the reference's geometry) and two texture variants of one mesh:
    the import records the groups and the noop meshes and says so."""
    table, meshes = make_generic(tmp_path)
    ref = meshes / "refs" / "shape0.ply"
    (meshes / "tests" / "shape0_v0.ply").write_bytes(ref.read_bytes())
    (meshes / "tests" / "shape0_v3.ply").write_bytes(
        (meshes / "tests" / "shape0_v2.ply").read_bytes())
    out = tmp_path / "ds"
    assert cli_main(["import-scores", str(table), "--meshes", str(meshes), "--out", str(out),
                     "--link"]) == 0
    printed = capsys.readouterr().out
    assert ("geometry: 7 distinct geometries among 8 rated meshes; 1 have their reference's "
            "geometry (unknown 1), 2 more share one with another rated mesh") in printed
    info = Dataset(out).info
    groups = info["import"]["geometry"]["groups"]
    assert [(g["object"], g["reference"], g["meshes"]) for g in groups] == [
        ("shape0", True, ["shape0_unknown_1"]),
        ("shape0", False, ["shape0_unknown_3", "shape0_unknown_4"])]
    assert [m["noop"] for m in info["meshes"]] == [True] + [False] * 7
    by_name = {m["name"]: m for m in info["meshes"]}
    assert by_name["shape0_unknown_3"]["geometry_sha256"] == \
        by_name["shape0_unknown_4"]["geometry_sha256"] != \
        by_name["shape0_unknown_2"]["geometry_sha256"]
