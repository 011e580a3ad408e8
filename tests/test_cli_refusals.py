"""Typos that used to create or hide things: each is refused up front, with one line, exit 2,
and nothing written."""
from __future__ import annotations

import json

import pandas as pd
import pytest

from helpers.study_data import make_dataset
from shape_grading.cli import main as cli_main
from shape_grading.fileio import write_json
from shape_grading.outputs import MEASURE_TABLE, STATE_FILE
from shape_grading.study.simulate import simulate
from shape_grading.study.store import JudgmentStore


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("refusals") / "dataset", objects=("bunny",))


def _refused(argv, capsys) -> str:
    code = cli_main(argv)
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    return err


def test_scores_refuses_a_missing_database_instead_of_creating_it(tmp_path, capsys):
    typo = tmp_path / "typo.sqlite"
    err = _refused(["scores", "--db", str(typo), "--out", str(tmp_path / "human")], capsys)
    assert f"{typo}: no judgment database here" in err
    assert list(tmp_path.iterdir()) == []


def test_measure_refuses_a_non_positive_sample_count_up_front(dataset, tmp_path, capsys):
    out = tmp_path / "m" / "metrics.csv"
    err = _refused(["measure", "--dataset", str(dataset), "--metrics", "chamfer", "--samples",
                    "-1", "--out", str(out)], capsys)
    assert "--samples must be at least 1, got -1" in err
    assert not out.parent.exists()


def test_simulate_names_an_unknown_oracle_metric_and_suggests_one(dataset, tmp_path, capsys):
    db = tmp_path / "sim.sqlite"
    err = _refused(["simulate", "--dataset", str(dataset), "--db", str(db), "--subjects", "1",
                    "--oracle", "chamfr"], capsys)
    assert "unknown metric 'chamfr'; did you mean 'chamfer'" in err
    assert not db.exists()
    err = _refused(["run", "--out", str(tmp_path / "run"), "--oracle", "chamfr"], capsys)
    assert "unknown metric 'chamfr'" in err and not (tmp_path / "run").exists()


def test_simulate_finds_the_measure_table_where_run_writes_it(tmp_path):
    """``run`` builds into OUT/dataset and measures into OUT/measure (beside its state file)."""
    out = tmp_path / "out"
    ds = make_dataset(out / "dataset", objects=("bunny",))
    names = [(r["kind"], r["level"]) for r in
             json.loads((ds / "dataset.json").read_text())["meshes"]]
    table = pd.DataFrame([["bunny", k, lv, "chamfer", float(lv), 0.0, ""] for k, lv in names],
                         columns=["object", "kind", "level", "metric", "value", "seconds",
                                  "error"])
    (out / MEASURE_TABLE).parent.mkdir(parents=True)
    table.to_csv(out / MEASURE_TABLE, index=False)
    write_json(out / STATE_FILE, {})
    done = simulate(ds, tmp_path / "sim.sqlite", 1, oracle="chamfer", noise=0.0)
    assert done["sessions"] == 1
    store = JudgmentStore(tmp_path / "sim.sqlite")
    points = store.points(store.sessions()[0]["id"])
    mean = {lv: sum(p for m, p in points.items() if m.endswith(f"_{lv}")) / 7 for lv in (1, 4)}
    assert mean[1] > mean[4]  # chamfer = level, lower is better: level 1 is preferred
