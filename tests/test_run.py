"""End to end: ``shape-grading run --profile quick`` (slow). The run checked here is the session's
one run of the installed wheel (installed_wheel.py), the same command a user types."""
import json

import numpy as np
import pandas as pd
import pytest

import metrics
from shape_grading.cli import main
from shape_grading.dataset.reader import Dataset
from shape_grading.run import run
from shape_grading.benchmark.metric_calls import parse_metrics
from shape_grading.benchmark.train import objects_from_tables
from helpers.tiny_report import KINDS, OBJECTS, tiny_dataset

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def quick_run(installed_quick_run):
    """(dataset folder, run folder, report index, the run's messages) of the session's run."""
    out, log = installed_quick_run.out, installed_quick_run.log
    assert log["returncode"] == 0, log["stderr"]
    return out / "dataset", out, out / "report" / "index.html", log["stderr"].splitlines()


def test_report_has_every_metric_row_and_every_object_column(quick_run):
    dataset, out, index, _ = quick_run
    objects = Dataset(dataset).objects
    for criterion in ("plcc", "srocc", "krocc", "plcc_logistic"):
        grid = pd.read_csv(index.parent / "tables" / f"{criterion}.csv", index_col="metric")
        assert list(grid.columns) == objects + ["average", "observers"]
        rows = {name.replace(" (LOOO)", "") for name in grid.index}
        # the installed example plugin's metric too, labelled as external
        assert rows == set(parse_metrics("default")) | {"area_change (external)"}
        assert "saucd_weighted (LOOO)" in grid.index
        md = (index.parent / "tables" / f"{criterion}.md").read_text()
        assert md.splitlines()[0].endswith(
            "simulated observers (oracle: distortion level, noise σ = 0.5, 4 subjects)")
        for metric in parse_metrics("default") + ["area_change (external)"]:
            assert f"| {metric}" in md
    summary = json.loads((index.parent / "report.json").read_text())["metric_records"]
    assert summary["area_change"]["external"] is True
    assert summary["area_change"]["source"]["distribution"] == "shape-grading-area-change"
    assert summary["area_change"]["values"] == ("measured by the plugin "
                                                "shape-grading-area-change 0.1.0")
    assert 'area_change</span><span class="external">external</span>' in index.read_text()
    tidy = pd.read_csv(index.parent / "benchmark.csv")
    assert set(tidy.loc[tidy["external"], "metric"]) == {"area_change"}
    plugin = tidy[(tidy.metric == "area_change") & (tidy.object == "average")
                  & (tidy.criterion == "srocc")]
    assert plugin["ci_low"].notna().all() and plugin["ci_high"].notna().all()
    # values are real correlations: SAUCD and Chamfer agree positively with the level order
    srocc = pd.read_csv(index.parent / "tables" / "srocc.csv", index_col="metric")
    assert srocc.loc["chamfer", "average"] > 0.3
    page = index.read_text()
    assert "simulated observers" in page[:page.index("<h1>")]
    for obj in objects:
        assert f"figures/contact_{obj}.png" in page
        assert (index.parent / "figures" / f"contact_{obj}.png").is_file()


def test_all_ones_weights_reproduce_measured_saucd(quick_run):
    _, out, _, _ = quick_run
    table = pd.read_csv(out / "measure" / "metrics.csv", keep_default_na=False, na_values=[""])
    saucd = table[table.metric == "saucd"].set_index(["object", "kind", "level"])["value"]
    masses = pd.read_csv(out / "measure" / "knot_masses.csv")
    objects = objects_from_tables(masses, saucd.rename("miu").reset_index())
    assert sum(len(o.kinds) for o in objects) == len(saucd) == 56
    for o in objects:
        index = [(o.name, k, lv) for k, lv in zip(o.kinds, o.levels)]
        np.testing.assert_allclose(o.masses @ np.ones(20), saucd.loc[index].to_numpy(),
                                   rtol=1e-9, atol=1e-12)


def test_weights_and_heldout_predictions_are_written(quick_run):
    dataset, out, _, _ = quick_run
    doc = json.loads((out / "weights" / "weights.json").read_text())
    assert doc["objects"] == Dataset(dataset).objects
    np.testing.assert_allclose(metrics.load_weights(out / "weights" / "weights.json"),
                               doc["weights"])
    heldout = pd.read_csv(out / "weights" / "heldout_scores.csv")
    assert len(heldout) == 56
    masses = pd.read_csv(out / "measure" / "knot_masses.csv")
    one = heldout.iloc[0]
    b = masses[(masses.object == one.object) & (masses.kind == one.kind)
               & (masses.level == one.level)].sort_values("k").value.to_numpy()
    assert one.value == pytest.approx(b @ np.asarray(doc["looo"][one.object]["weights"]))


def test_second_run_is_up_to_date_and_prints_the_headline_table(quick_run, capsys,
                                                                 installed_quick_run, monkeypatch,
                                                                 clean_registry):
    dataset, out, index, messages = quick_run
    # the example plugin the run was measured with, installed for this process too
    monkeypatch.syspath_prepend(str(installed_quick_run.plugin))
    assert any(m.startswith("scores: no human judgments — simulating 4") for m in messages)
    before = index.stat().st_mtime_ns
    assert main(["run", "--profile", "quick", "--dataset", str(dataset), "--out", str(out)]) == 0
    captured = capsys.readouterr()
    for step in ("measure", "train-weights", "report"):
        assert f"{step}: up to date" in captured.err
    assert index.stat().st_mtime_ns == before
    assert f"report: {index}" in captured.out
    assert "## SROCC — simulated observers" in captured.out
    assert "| saucd_weighted (LOOO) |" in captured.out


def _measured_tiny(root):
    """The tiny report dataset plus an up-to-date measure folder with knot masses."""
    from shape_grading.fileio import write_json

    dataset = tiny_dataset(root / "dataset")
    rng = np.random.default_rng(5)
    rows, masses = [], []
    for obj in OBJECTS:
        for kind in KINDS:
            for level in range(1, 5):
                b = rng.gamma(1.0, 0.01 * level, size=20)
                masses += [[obj, kind, level, k, v] for k, v in enumerate(b)]
                rows += [[obj, kind, level, "saucd", b.sum(), 0.0, ""],
                         [obj, kind, level, "chamfer", level + rng.normal(), 0.0, ""]]
    folder = root / "out" / "measure"
    folder.mkdir(parents=True)
    pd.DataFrame(masses, columns=["object", "kind", "level", "k", "value"]).to_csv(
        folder / "knot_masses.csv", index=False)
    pd.DataFrame(rows, columns=["object", "kind", "level", "metric", "value", "seconds",
                                "error"]).to_csv(folder / "metrics.csv", index=False)
    write_json(folder / "measure.json", {
        "complete": True, "failed_cells": 0, "saucd_weights": "all ones",
        "metrics": {"saucd": {"lower_is_better": True}, "chamfer": {"lower_is_better": True}}})
    # mark the measure step done for this dataset, as a run that measured it would have
    from shape_grading.run import STATE_FILE, _fingerprint
    write_json(root / "out" / STATE_FILE, {"measure": _fingerprint([dataset / "dataset.json"],
                                                                   {})})
    return dataset, root / "out"


def test_run_prefers_a_judgment_database_then_the_datasets_human_scores(tmp_path, counted_pools):
    from shape_grading.study.scores import scores
    from shape_grading.study.simulate import simulate

    dataset, out = _measured_tiny(tmp_path)
    # 1. the dataset's own human scores (as import-official writes them)
    scores(_simulated_db(dataset, tmp_path / "elsewhere.sqlite"), out=dataset / "human",
           dataset=dataset, bootstrap=0)
    table = pd.read_csv(dataset / "human" / "human_scores.csv").assign(observers="human")
    table.to_csv(dataset / "human" / "human_scores.csv", index=False)
    (dataset / "human" / "human_scores.json").write_text('{"observers": "human"}')
    messages = []
    index = run("quick", dataset=dataset, out=out, progress=False, say=messages.append,
                bootstrap=20, jobs=1, draw=False)
    assert any(m.startswith("measure: up to date") for m in messages)
    assert any(m.startswith("scores: the dataset's own") for m in messages)
    md = (index.parent / "tables" / "srocc.md").read_text()
    assert md.splitlines()[0] == "## SROCC" and "simulated" not in index.read_text()
    assert not list(index.parent.glob("figures/*.png"))  # draw=False (run --no-figures)
    # 2. a judgment database with complete sessions wins (here from simulated subjects); with
    # two jobs, one pool serves the run: the scores' fits run on it (per object, the estimate,
    # then its 200 bootstrap replicates in tasks of 25)
    simulate(dataset, out / "judgments.sqlite", 2, noise=0.2, seed=9)
    messages.clear()
    index = run("quick", dataset=dataset, out=out, progress=False, say=messages.append,
                bootstrap=20, jobs=2, draw=False)
    assert any(m.startswith("scores: from the judgment database") for m in messages)
    assert [(p.jobs, p.tasks) for p in counted_pools] == [
        (2, ["fit_models"] * 2 + ["fit_replicates"] * 16)]
    md = (index.parent / "tables" / "srocc.md").read_text()
    assert md.splitlines()[0] == "## SROCC — simulated observers (2 subjects)"
    messages.clear()
    run("quick", dataset=dataset, out=out, progress=False, say=messages.append, bootstrap=20,
        jobs=1, draw=False)
    assert not any("from the judgment database" in m for m in messages)  # unchanged: reused
    assert {m.split(":")[0] for m in messages if "up to date" in m} == {
        "measure", "train-weights", "report"}


def _simulated_db(dataset, db):
    from shape_grading.study.simulate import simulate

    simulate(dataset, db, 2, noise=0.2, seed=1)
    return db
