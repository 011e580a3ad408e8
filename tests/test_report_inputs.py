"""Scores that would silently skew the report: an object without scores, duplicate rows."""
from __future__ import annotations

import json

import pandas as pd
import pytest

from shape_grading.cli import main as cli_main
from shape_grading.errors import ShapeGradingError
from shape_grading.benchmark.report import report
from helpers.tiny_report import simulated_scores


@pytest.fixture(scope="module")
def scored(tiny, tmp_path_factory):
    dataset, csv = tiny
    return dataset, csv, simulated_scores(dataset, csv, tmp_path_factory.mktemp("scored"),
                                           "truth", noise=0.3, subjects=2)


def _edited(scores_csv, tmp_path, edit):
    out = tmp_path / "edited" / "human_scores.csv"
    out.parent.mkdir()
    edit(pd.read_csv(scores_csv)).to_csv(out, index=False)
    return out


def test_an_object_without_scores_is_an_error_naming_it(scored, tmp_path, capsys):
    dataset, csv, scores_csv = scored
    partial = _edited(scores_csv, tmp_path, lambda t: t[t.object != "box"])
    with pytest.raises(ShapeGradingError, match="no human scores for object.s. box "):
        report(dataset, tmp_path / "report", csv, partial, n_boot=0, progress=False, draw=False)
    code = cli_main(["report", "--dataset", str(dataset), "--measure", str(csv), "--scores",
                     str(partial), "--out", str(tmp_path / "cli"), "--no-figures"])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and "--allow-missing" in err
    assert not (tmp_path / "report").exists() and not (tmp_path / "cli").exists()


def test_allow_missing_averages_over_the_scored_objects_and_says_so(scored, tmp_path, capsys):
    dataset, csv, scores_csv = scored
    partial = _edited(scores_csv, tmp_path, lambda t: t[t.object != "box"])
    out = tmp_path / "report"
    assert cli_main(["report", "--dataset", str(dataset), "--measure", str(csv), "--scores",
                     str(partial), "--out", str(out), "--no-figures", "--bootstrap", "0",
                     "--allow-missing"]) == 0
    grid = pd.read_csv(out / "tables" / "srocc.csv", index_col="metric")
    assert list(grid.columns) == ["ball", "average", "observers"]
    assert grid["average"].equals(grid["ball"])  # not (ball + 0) / 2
    sentence = "Averages over the 1 of 2 objects with human scores (none for box)."
    assert sentence in (out / "tables" / "srocc.md").read_text()
    assert sentence in (out / "tables" / "srocc.tex").read_text()
    assert sentence in (out / "index.html").read_text()


def test_duplicate_score_rows_are_an_error_naming_the_rows(scored, tmp_path):
    dataset, csv, scores_csv = scored
    doubled = _edited(scores_csv, tmp_path, lambda t: pd.concat([t, t.iloc[[0, 1]]]))
    n = len(pd.read_csv(scores_csv))
    first = pd.read_csv(scores_csv).iloc[0]
    name = f"{first.object}_{first.kind}_{first.level}"
    with pytest.raises(ShapeGradingError, match=rf"duplicate score rows for {name} "
                                                rf"\(rows 2, {n + 2}\); "):
        report(dataset, tmp_path / "report", csv, doubled, n_boot=0, progress=False, draw=False)
    assert not (tmp_path / "report").exists()


def test_report_finds_the_outputs_where_run_writes_them(scored, tmp_path):
    """``run`` builds into OUT/dataset and writes measure, human scores and weights under OUT."""
    import shutil

    from shape_grading.fileio import write_json
    from shape_grading.outputs import MEASURE_TABLE, SCORES_TABLE, STATE_FILE, WEIGHTS_DIR

    dataset, csv, scores_csv = scored
    out = tmp_path / "out"
    shutil.copytree(dataset, out / "dataset")
    for source, target in ((csv, MEASURE_TABLE), (scores_csv, SCORES_TABLE)):
        shutil.copytree(source.parent, (out / target).parent)  # with measure.json beside it
    (out / WEIGHTS_DIR).mkdir()
    write_json(out / STATE_FILE, {})
    report(out / "dataset", out / "report", n_boot=0, progress=False, draw=False)
    summary = json.loads((out / "report" / "report.json").read_text())
    assert summary["measure"] == str(out / MEASURE_TABLE)
    assert summary["scores"] == str(out / SCORES_TABLE)
    assert summary["weights_dir"] == str(out / WEIGHTS_DIR)
