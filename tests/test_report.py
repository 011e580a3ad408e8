"""Report on a tiny synthetic dataset: tables, provenance, LOOO row, figures, page, the levels
that are not nested, the groups of the ranking; and the benchmark ranks first the metric that
simulated observers followed."""
import itertools
import json
import re
import shutil

import numpy as np
import pandas as pd
import pytest
import trimesh

from shape_grading.benchmark import tables
from shape_grading.benchmark.correlation import benchmark
from shape_grading.fileio import write_json
from shape_grading.dataset.manifest import resolve
from shape_grading.benchmark.report import report
from shape_grading.benchmark.report_metrics import LOOO_LABEL
from helpers.tiny_report import KINDS, LOWER, OBJECTS, simulated_scores


@pytest.mark.parametrize("oracle", ["noisy", "random"])
def test_observers_simulated_from_a_metric_rank_it_first(tiny, tmp_path, oracle):
    dataset, csv = tiny
    scores_csv = simulated_scores(dataset, csv, tmp_path, oracle, noise=0.05)
    table = benchmark(pd.read_csv(csv, keep_default_na=False, na_values=[""]),
                      pd.read_csv(scores_csv), LOWER, n_boot=0)
    average = table[(table.object == "average") & (table.criterion == "srocc")]
    ranked = average.dropna(subset=["value"]).sort_values("value", ascending=False)
    assert ranked.metric.iloc[0] == oracle
    assert ranked.value.iloc[0] > 0.8
    assert ranked.value.iloc[0] > ranked.value.iloc[1] + 0.1


@pytest.mark.slow
def test_report_tables_provenance_and_page(tiny, tmp_path):
    dataset, csv = tiny
    scores_csv = simulated_scores(dataset, csv, tmp_path, "truth", noise=0.3, subjects=3)
    write_json(scores_csv.parent / "simulation.json",
               {"oracle": "truth", "noise": 0.3, "subjects": 3, "seed": 3})
    weights_dir = tmp_path / "weights"
    weights_dir.mkdir()
    heldout = pd.read_csv(csv, keep_default_na=False, na_values=[""])
    heldout = heldout[heldout.metric == "truth"][["object", "kind", "level", "value"]]
    heldout.to_csv(weights_dir / "heldout_scores.csv", index=False)  # stand-in LOOO output

    index = report(dataset, tmp_path / "report", csv, scores_csv, weights_dir, n_boot=50,
                   progress=False)
    out = index.parent
    note = "simulated observers (oracle: truth, noise σ = 0.3, 3 subjects)"
    for criterion in ("plcc", "srocc", "krocc", "plcc_logistic"):
        md = (out / "tables" / f"{criterion}.md").read_text().splitlines()
        assert md[0].endswith(note)
        tex = (out / "tables" / f"{criterion}.tex").read_text()
        assert tex.startswith(f"% {note}") and r"\textbf{" in tex
        grid = pd.read_csv(out / "tables" / f"{criterion}.csv", index_col="metric")
        assert list(grid.columns) == OBJECTS + ["average", "observers"]
        assert (grid["observers"] == note).all()
        assert set(grid.index) == {"truth", "noisy", "random", "saucd", LOOO_LABEL, "ssfid"}
        assert grid.loc["ssfid", OBJECTS + ["average"]].isna().all()
        assert "| ssfid | unavailable | unavailable | unavailable |" in md
    # the saucd_weighted row is the held-out predictions (here: the truth values)
    srocc = pd.read_csv(out / "tables" / "srocc.csv", index_col="metric")
    assert srocc.loc[LOOO_LABEL, "ball"] == pytest.approx(srocc.loc["truth", "ball"], abs=1e-6)
    tidy = pd.read_csv(out / "benchmark.csv")
    assert (tidy.observers == note).all()
    page = index.read_text()
    assert page.index("simulated observers") < page.index("<h1>")
    line = "simulated — 3 simulated subjects, 6 of 6 complete sessions counted, 56 meshes of 2 " \
           "objects scored"
    assert f"<b>Observers:</b> {line}" in page[:page.index('<section id="metrics">')]
    assert summary_of(out)["observers_provenance"] == {"kind": "simulated", "line": line}
    for name in ["average_srocc.png", "scatter_ball.png", "spectra_box.png", "contact_ball.png"]:
        assert (out / "figures" / name).stat().st_size > 1000
        assert f"figures/{name}" in page
    # the Dataset section: quality table (references, then the worst per kind) and contact sheets
    section = page[page.index("<h2>Dataset</h2>"):page.index("<h2>Per object</h2>")]
    assert "<tr><th>ball</th><td>42</td><td>80</td><td>1</td><td>yes</td>" in section
    assert "figures/contact_ball.png" in section and "figures/contact_box.png" in section
    quality_csv = pd.read_csv(out / "dataset_quality.csv")
    assert list(quality_csv["mesh"][:2]) == OBJECTS and len(quality_csv) == 2 + len(KINDS)
    assert quality_csv.set_index("mesh").loc["ball", "min_angle_deg"] == pytest.approx(
        np.degrees(trimesh.creation.icosphere(1).face_angles.min()))
    paired = pd.read_csv(out / "paired_tests.csv")
    assert len(paired) == 5 * 4  # every ordered pair of the 5 available metrics
    summary = json.loads((out / "report.json").read_text())
    assert summary["counts"]["unavailable_metrics"] == ["ssfid"]
    # the per-mesh score table: report.json and the page carry miu, bt and jod as scores wrote them
    human = pd.read_csv(scores_csv)
    rows = summary["human_scores"]
    assert len(rows) == len(human) and {"miu", "bt", "jod", "jod_ci_low"} <= set(rows[0])
    first = human.iloc[0]
    assert rows[0]["jod"] == pytest.approx(first.jod) and rows[0]["jod_ci_low"] is None
    assert "<h2>Human scores</h2>" in page and f"<td>{first.jod:.3f}</td>" in page
    # how many sessions each screening rule rejected (the sidecar of ``scores``)
    screening = summary["screening"]
    assert screening.startswith("6 of 6 complete sessions counted; rejected: 0 for catch trials")
    assert f"<p>Sessions: {screening}.</p>" in page
    # figures drawn by two worker processes while the tables are computed: the same files
    pooled = report(dataset, tmp_path / "pooled", csv, scores_csv, weights_dir, n_boot=50,
                    progress=False, jobs=2).parent
    files = sorted(p.relative_to(out) for p in out.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(pooled) for p in pooled.rglob("*") if p.is_file())
    for name in files:
        if name.name == "report.json":
            ours, theirs = (json.loads((d / name).read_text()) for d in (out, pooled))
            assert {**ours, "seconds": 0} == {**theirs, "seconds": 0}
        else:
            assert (out / name).read_bytes() == (pooled / name).read_bytes(), name


def summary_of(out):
    return json.loads((out / "report.json").read_text())


def test_report_without_learned_weights_marks_saucd_weighted_unavailable(tiny, tmp_path):
    dataset, csv = tiny
    scores_csv = simulated_scores(dataset, csv, tmp_path, "truth", noise=0.3, subjects=2)
    index = report(dataset, tmp_path / "report", csv, scores_csv, None, n_boot=0,
                   progress=False, draw=False)
    assert not (index.parent / "figures").exists() and "<img" not in index.read_text()
    grid = pd.read_csv(index.parent / "tables" / "srocc.csv", index_col="metric")
    assert "saucd_weighted" in grid.index and grid.loc["saucd_weighted"].iloc[:3].isna().all()
    tidy = pd.read_csv(index.parent / "benchmark.csv", keep_default_na=False)
    notes = tidy[tidy.metric == "saucd_weighted"].note
    assert notes.str.startswith("unavailable: no learned weights").all()


def test_tables_bold_the_best_signed_value_and_show_na():
    tidy = pd.DataFrame(
        [["a", "o1", "srocc", -0.9, ""], ["b", "o1", "srocc", 0.2, ""],
         ["a", "o2", "srocc", 0.5, ""], ["b", "o2", "srocc", 0.5, ""],
         ["a", "average", "srocc", -0.2, ""], ["b", "average", "srocc", 0.1, "1 n/a"],
         ["c", "o1", "srocc", np.nan, "n/a: constant input"],
         ["c", "o2", "srocc", 0.1, ""], ["c", "average", "srocc", 0.05, "1 n/a counted as 0"]],
        columns=["metric", "object", "criterion", "value", "note"])
    md = tables.markdown(tidy, "srocc").splitlines()
    assert md[0] == "## SROCC"
    assert "| a | -0.900 | **0.500** | -0.200 |" in md      # signed: -0.9 is not the best
    assert "| b | **0.200** | **0.500** | **0.100** |" in md   # ties all bold
    assert "| c | n/a | 0.100 | 0.050 |" in md
    assert any("1 undefined correlation(s)" in line for line in md)
    csv = tables.csv_text(tidy, "srocc")
    assert csv.splitlines()[0] == "metric,o1,o2,average,observers"
    assert "c,n/a,0.100000,0.050000,human" in csv
    tex = tables.latex(tidy, "srocc", labels={"a": "a_b"})
    assert r"a\_b & -0.900 & \textbf{0.500}" in tex


def test_software_renderer_silhouette_and_occlusion():
    from metrics.raster import render

    sphere = trimesh.creation.icosphere(4)
    camera = (np.eye(3), np.zeros(3), 2.0)   # look down -z, half-width 2 around the origin
    image = render(sphere.vertices, sphere.faces, 200, camera)
    radius_px = 200 / 4                        # radius 1 of a 4-unit-wide view
    assert (image < 1).sum() == pytest.approx(np.pi * radius_px**2, rel=0.01)
    # a square in front (z = +1) hides one behind (z = -1); draw order must not matter
    square = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float)
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    tilted = np.c_[square, np.full(4, 1.0)] @ trimesh.transformations.rotation_matrix(
        0.6, [1, 0, 0])[:3, :3].T + [0, 0, 1.0]
    far = np.c_[square * 1.5, np.full(4, -1.0)]
    for vertices, f in ((np.r_[tilted, far], np.r_[faces, faces + 4]),
                        (np.r_[far, tilted], np.r_[faces, faces + 4])):
        both = render(vertices, f, 100, camera)
        front = render(tilted, faces, 100, camera)
        covered = front < 1
        np.testing.assert_array_equal(both[covered], front[covered])


def test_report_has_monotonicity_and_warned_meshes(tiny, tmp_path):
    dataset, csv = tiny
    scores_csv = simulated_scores(dataset, csv, tmp_path, "truth", noise=0.3, subjects=3)
    table = pd.read_csv(csv, keep_default_na=False, na_values=[""])
    table["warning"] = np.where((table.metric == "saucd") & (table.level == 4),
                                "reference: max eigenvalue 2.0e+08 x median", "")
    measured = tmp_path / "measure"
    measured.mkdir()
    table.to_csv(measured / "metrics.csv", index=False)
    (measured / "measure.json").write_text((csv.parent / "measure.json").read_text())
    weights_dir = tmp_path / "weights"
    weights_dir.mkdir()
    table[table.metric == "truth"][["object", "kind", "level", "value"]].to_csv(
        weights_dir / "heldout_scores.csv", index=False)                # stand-in LOOO output
    index = report(dataset, tmp_path / "report", measured / "metrics.csv", scores_csv,
                   weights_dir, n_boot=0, progress=False, draw=False)
    cells = pd.read_csv(index.parent / "monotonicity.csv")
    assert set(cells.metric) == {"truth", "noisy", "random", "saucd", "saucd_weighted"}
    warned = pd.read_csv(index.parent / "warnings.csv")
    assert len(warned) == 2 * 7 and set(warned.level) == {4}
    page = index.read_text()
    assert "Monotonicity with distortion level" in page and "Ill-conditioned spectra (14" in page
    assert "ball_whiteNoise_4" in page
    summary = json.loads((index.parent / "report.json").read_text())
    assert summary["warned_meshes"] == 14 and summary["monotonicity"]["truth"] > 0.5


def test_report_shows_na_and_why_for_a_metric_not_defined_everywhere(tiny, tmp_path):
    """A connectivity-bound metric ("n/a: …" cells from measure on the remeshing kinds):
    correlated on the other meshes, n/a with the reason in the tables, the page and the
    monotonicity table."""
    dataset, csv = tiny
    scores_csv = simulated_scores(dataset, csv, tmp_path, "truth", noise=0.3, subjects=3)
    table = pd.read_csv(csv, keep_default_na=False, na_values=[""])
    extra = table[table.metric == "truth"].assign(metric="dihedral_error")
    remeshing = extra["kind"].isin(["lowerResolution", "outlyingReconNoise", "poissonReconNoise"])
    reason = "needs shared connectivity: the test mesh has 40 vertices, the reference 42"
    extra.loc[remeshing, ["value", "error"]] = [np.nan, f"n/a: {reason}"]
    measured = tmp_path / "measure"
    measured.mkdir()
    pd.concat([table, extra]).to_csv(measured / "metrics.csv", index=False)
    info = json.loads((csv.parent / "measure.json").read_text())
    info["metrics"]["dihedral_error"] = {"lower_is_better": True}
    write_json(measured / "measure.json", info)
    index = report(dataset, tmp_path / "report", measured / "metrics.csv", scores_csv, None,
                   n_boot=0, progress=False, draw=False)
    tidy = pd.read_csv(index.parent / "benchmark.csv")
    rows = tidy[(tidy.metric == "dihedral_error") & (tidy.criterion == "srocc")]
    per_object = rows[rows.object != "average"]
    assert np.isfinite(per_object.value).all() and (per_object.n == 16).all()
    assert per_object.note.str.startswith("defined on 16 of 28 meshes (12 not applicable: "
                                          "needs shared connectivity").all()
    md = (index.parent / "tables" / "srocc.md").read_text()
    assert "Not applicable to every mesh" in md and "dihedral_error: defined on 32 of 56" in md
    page = index.read_text()
    assert "Not applicable (no value" in page and "dihedral_error on 24 meshes" in page
    assert "on lowerResolution, outlyingReconNoise, poissonReconNoise — needs shared " \
           "connectivity" in page
    assert not re.search(r"\bnan\b", page, re.IGNORECASE)
    summary = json.loads((index.parent / "report.json").read_text())
    assert summary["counts"]["not_applicable"]["dihedral_error"]["meshes"] == 24
    cells = pd.read_csv(index.parent / "monotonicity.csv")
    assert set(cells[cells.metric == "dihedral_error"].kind) == {
        "impulse", "smoothness", "unproportionalScaling", "whiteNoise"}


def test_report_says_which_levels_are_not_nested_and_ranks_without_figures(tiny, tmp_path):
    """The tiny dataset with Table 1's parameters recorded and no quality records: the per-kind
    and monotonicity tables mark impulse, report.json says why, the first screen ranks the
    metrics in a table (no figures) with groups that agree with paired_tests.csv."""
    dataset, csv = tiny
    scores_csv = simulated_scores(dataset, csv, tmp_path, "truth", noise=0.3, subjects=2)
    edited = tmp_path / "dataset"
    shutil.copytree(dataset, edited)
    info = json.loads((edited / "dataset.json").read_text())
    recipe = resolve(profile="default")
    for m in info["meshes"]:
        m["params"] = recipe.params[m["kind"]][m["level"]]
        del m["quality"]
    for rec in info["objects"].values():
        del rec["quality"]
    write_json(edited / "dataset.json", info)
    index = report(edited, tmp_path / "report", csv, scores_csv, None, n_boot=50,
                   progress=False, draw=False)
    page = index.read_text()
    summary = json.loads((index.parent / "report.json").read_text())
    assert summary["levels"]["not_nested"] == {
        "impulse": "r 1, 5, 8, 1 (not monotone); sigma 0.5, 2, 3, 5 over levels 1-4"}
    for section in ("kinds", "monotonicity"):
        html = page[page.index(f'<section id="{section}">'):]
        html = html[:html.index("</section>")]
        assert html.count("levels not nested") == 1            # the impulse column only
        assert "impulse — r 1, 5, 8, 1 (not monotone)" in html
    assert "No quality records" in page
    # groups: consecutive metrics of the ranking with no pair separated in paired_tests.csv
    paired = pd.read_csv(index.parent / "paired_tests.csv")
    order = summary["ranking"]["order"]
    separated = {frozenset((r.a, r.b)) for r in paired.itertuples()
                 if min(r.p_value, paired[(paired.a == r.b) & (paired.b == r.a)].p_value.iloc[0])
                 < 0.025}
    for group in summary["ranking"]["groups"]:
        assert order[order.index(group[0]):order.index(group[-1]) + 1] == group
        assert not any(frozenset(p) in separated for p in itertools.combinations(group, 2))
    first = page[page.index('<section id="overview">'):page.index('<section id="metrics">')]
    assert "<img" not in first and first.count("<tr><th>") == 1 + len(order)  # header, metrics
