"""Human scores: aggregation, screening, Bradley–Terry, the ``scores`` command."""
import json
import math
import zlib

import numpy as np
import pandas as pd
import pytest
from scipy.optimize import minimize

from helpers.fake_study import KINDS, fake_dataset, names, play_random
from shape_grading import cli
from shape_grading.errors import ShapeGradingError
from shape_grading.study import models
from shape_grading.study.scores import (auto_thresholds, compute_scores, random_sessions,
                                        screening_errors, scores, split_mesh_name)
from shape_grading.study.simulate import simulate
from shape_grading.study.store import JudgmentStore


def test_mesh_names_split_into_kind_and_level():
    assert split_mesh_name("cow", "cow_lowerResolution_3") == ("lowerResolution", 3)
    for bad in ("cow_impulse", "bunny_impulse_1", "cow_impulse_x", "cow__1"):
        with pytest.raises(ShapeGradingError, match="is not named"):
            split_mesh_name("cow", bad)


def test_screening_error_is_mean_squared_difference_to_the_others():
    rng = np.random.default_rng(0)
    points = rng.integers(0, 7, size=(5, 28)).astype(float)
    got = screening_errors(points)
    for i in range(5):
        others = np.mean([points[j] for j in range(5) if j != i], axis=0)
        assert got[i] == pytest.approx(np.mean((points[i] - others) ** 2))
    assert np.isnan(screening_errors(points[:1])).all()


def test_random_sessions_are_valid_tournaments():
    null = random_sessions(28, 6, 50, seed=1)
    assert null.shape == (50, 28) and (null.sum(axis=1) == 84).all()
    assert null.min() >= 0 and null.max() <= 6
    assert np.array_equal(null, random_sessions(28, 6, 50, seed=1))
    # coin flips: every mesh averages about 3 points
    assert abs(null.mean() - 3) < 1e-12 and np.abs(null.mean(axis=0) - 3).max() < 0.8


def test_table_matches_an_independent_aggregation(tmp_path):
    store = JudgmentStore(tmp_path / "j.sqlite", durable=False)
    human = store.add_subject(label="h")
    ids = [play_random(store, human, "cow", s) for s in range(4)]
    play_random(store, human, "cow", 99, until=30)  # incomplete: never counted
    result = compute_scores(store, max_error=1e9, bootstrap=50)
    t = result.table
    assert list(t.columns) == ["object", "kind", "level", "miu", "std", "n_sessions", "observers",
                               "bt", "bt_ci_low", "bt_ci_high", "jod", "jod_ci_low", "jod_ci_high"]
    expected = pd.DataFrame([store.points(i) for i in ids])
    for r in t.itertuples():
        name = f"{r.object}_{r.kind}_{r.level}"
        assert r.miu == pytest.approx(expected[name].mean())
        assert r.std == pytest.approx(expected[name].std(ddof=1))
        assert r.n_sessions == 4 and r.observers == "human"
        assert r.bt_ci_low <= r.bt + 1e-9 and r.bt <= r.bt_ci_high + 1e-9
        assert r.jod_ci_low <= r.jod + 1e-9 and r.jod <= r.jod_ci_high + 1e-9
    assert [(r.kind, r.level) for r in t.itertuples()] == [(k, lvl) for k in KINDS for lvl in range(1, 5)]
    assert t["bt"].mean() == pytest.approx(0, abs=1e-9)
    n = result.sidecar["n_sessions"]
    assert (n["incomplete"], n["accepted"], n["counted"], result.sidecar["observers"]) == \
        (1, 4, 4, "human")


def test_worker_processes_do_not_change_the_scores(tmp_path):
    # each object's bootstrap has its own random stream: fitting objects in parallel is exact
    store = JudgmentStore(tmp_path / "j.sqlite", durable=False)
    human = store.add_subject(label="h")
    for obj in ("cow", "pig"):
        for s in range(3):
            play_random(store, human, obj, s + (10 if obj == "pig" else 0))
    inline = compute_scores(store, max_error=1e9, bootstrap=20, jobs=1).table
    pooled = compute_scores(store, max_error=1e9, bootstrap=20, jobs=2).table
    assert set(inline["object"]) == {"cow", "pig"}
    pd.testing.assert_frame_equal(inline, pooled, check_exact=True)


def test_bootstrap_intervals_match_a_direct_resampling(tmp_path):
    # the documented resampling, one replicate after another with the object's own stream, each
    # fit from the full-data estimate; the scores spread the replicates over tasks
    store = JudgmentStore(tmp_path / "j.sqlite", durable=False)
    human = store.add_subject()
    ids = [play_random(store, human, "cow", s) for s in range(5)]
    table = compute_scores(store, max_error=1e9, bootstrap=60).table
    index = {m: i for i, m in enumerate(names("cow"))}   # kinds then levels: the table's order
    wins = np.zeros((5, 28, 28))
    for n, sid in enumerate(ids):
        for j in store.judgments(sid):
            loser = j["mesh_b"] if j["winner"] == j["mesh_a"] else j["mesh_a"]
            wins[n, index[j["winner"]], index[loser]] += 1
    rng = np.random.default_rng([0, zlib.crc32(b"cow")])
    fits = {"bt": models.bradley_terry, "jod": models.jod}
    estimate = {name: fit(wins.sum(axis=0)) for name, fit in fits.items()}
    draws = {name: [] for name in fits}
    for _ in range(60):
        counts = np.bincount(rng.integers(5, size=5), minlength=5)
        for name, fit in fits.items():
            draws[name].append(fit(np.tensordot(counts, wins, axes=1), estimate[name]))
    for name in fits:
        low, high = np.percentile(draws[name], [2.5, 97.5], axis=0)
        assert np.abs(table[name].to_numpy() - estimate[name]).max() < 1e-12
        assert np.abs(table[f"{name}_ci_low"].to_numpy() - low).max() < 1e-12
        assert np.abs(table[f"{name}_ci_high"].to_numpy() - high).max() < 1e-12


def test_random_answer_thresholds_in_parts_equal_the_formula():
    rng = np.random.default_rng(2)
    points = rng.integers(0, 7, size=(150, 28)).astype(float)   # more than one part of sessions
    null = random_sessions(28, 6, 200, seed=3)
    others = (points.sum(axis=0) - points) / 149
    errors = ((null[None, :, :] - others[:, None, :]) ** 2).mean(axis=2)
    assert np.array_equal(auto_thresholds(points, null), np.quantile(errors, 0.01, axis=1))


def test_bradley_terry_agrees_with_a_direct_maximum_likelihood_fit(tmp_path):
    store = JudgmentStore(tmp_path / "j.sqlite", durable=False)
    human = store.add_subject()
    ids = [play_random(store, human, "cow", s) for s in range(6)]
    bt = compute_scores(store, max_error=1e9, bootstrap=0).table["bt"].to_numpy()
    index = {m: i for i, m in enumerate(names("cow"))}
    pairs = [(index[j["winner"]], index[j["mesh_b"] if j["winner"] == j["mesh_a"] else j["mesh_a"]])
             for sid in ids for j in store.judgments(sid)]
    w, lose = np.array(pairs).T

    def nll(theta):  # Bradley–Terry negative log-likelihood, tiny ridge to pin the scale
        d = theta[w] - theta[lose]
        p_lose = 1 / (1 + np.exp(d))
        grad = np.bincount(lose, p_lose, 28) - np.bincount(w, p_lose, 28) + 2e-6 * theta
        return np.logaddexp(0, -d).sum() + 1e-6 * (theta ** 2).sum(), grad

    mle = minimize(nll, np.zeros(28), jac=True, method="BFGS").x
    mle -= mle.mean()
    assert np.corrcoef(bt, mle)[0, 1] > 0.99
    assert np.abs(bt - mle).max() < 0.25 * np.abs(mle).max()


def test_screening_rejects_random_answerers_among_good_ones(tmp_path):
    ds = fake_dataset(tmp_path / "ds", objects=("cow", "bunny", "pig"))
    db = tmp_path / "j.sqlite"
    simulate(ds, db, subjects=8, noise=0.5, seed=1)            # good observers
    simulate(ds, db, subjects=2, noise=1e9, seed=2)            # answer at random
    store = JudgmentStore(db)
    random_subjects = {s["id"] for s in store.subjects() if "noise=1e+09" in s["label"]}
    result = compute_scores(store, ds, bootstrap=0)
    for s in store.sessions():
        accepted, error = result.verdicts[s["id"]]
        assert accepted == (s["subject_id"] not in random_subjects), (s["id"], error)
    assert (result.table["n_sessions"] == 8).all()
    assert result.sidecar["n_sessions"]["rejected"] == 6
    # a fixed threshold between the two groups gives the same verdicts
    errors = {i: e for i, (_, e) in result.verdicts.items()}
    good = max(e for i, e in errors.items() if result.verdicts[i][0])
    bad = min(e for i, e in errors.items() if not result.verdicts[i][0])
    assert good < bad
    fixed = compute_scores(store, ds, max_error=(good + bad) / 2, bootstrap=0)
    assert {i: v[0] for i, v in fixed.verdicts.items()} == {i: v[0] for i, v in result.verdicts.items()}
    assert fixed.sidecar["screening"]["threshold"] == (good + bad) / 2


def test_lone_session_is_unscreened_and_simulated_provenance_is_marked(tmp_path):
    store = JudgmentStore(tmp_path / "j.sqlite", durable=False)
    play_random(store, store.add_subject(), "cow", 0)
    play_random(store, store.add_subject(simulated=True), "bunny", 1)
    result = compute_scores(store, bootstrap=0)
    t = result.table
    assert set(t[t.object == "cow"].observers) == {"human"}
    assert set(t[t.object == "bunny"].observers) == {"simulated observers"}
    assert t["std"].isna().all() and t["bt_ci_low"].isna().all() and t["bt"].notna().all()
    assert result.sidecar["observers"] == "simulated observers"
    assert result.sidecar["n_sessions"]["unscreened"] == 2
    assert result.sidecar["n_subjects"] == 2 and result.sidecar["n_subjects_simulated"] == 1


def test_dataset_check_names_the_bad_session(tmp_path):
    ds = fake_dataset(tmp_path / "ds", objects=("cow",))
    store = JudgmentStore(tmp_path / "j.sqlite", durable=False)
    subject = store.add_subject()
    play_random(store, subject, "cow", 0)
    result = compute_scores(store, ds, bootstrap=0)
    assert len(result.table) == 28 and result.sidecar["objects_without_scores"] == []
    assert compute_scores(store, fake_dataset(tmp_path / "ds2", ("cow", "pig")),
                          bootstrap=0).sidecar["objects_without_scores"] == ["pig"]
    sid = store.start_session(subject, "cow", names("cow")[:27] + ["cow_impulse_9"], seed=0)
    with pytest.raises(ShapeGradingError, match=f"session {sid}: mesh 'cow_impulse_9' is not in dataset"):
        compute_scores(store, ds, bootstrap=0)
    store2 = JudgmentStore(tmp_path / "j2.sqlite", durable=False)
    store2.start_session(store2.add_subject(), "horse", names("horse"), seed=0)
    with pytest.raises(ShapeGradingError, match="object 'horse' is not in dataset"):
        compute_scores(store2, ds, bootstrap=0)


def test_sessions_of_one_object_must_grade_the_same_meshes(tmp_path):
    store = JudgmentStore(tmp_path / "j.sqlite", durable=False)
    subject = store.add_subject()
    play_random(store, subject, "cow", 0)
    sid = store.start_session(subject, "cow", names("cow")[:20], seed=1)
    rng = np.random.default_rng(0)
    t = store.tournament(sid)
    while not t.complete:
        a, b = t.pending()[0]
        t = store.record(sid, (a, b), (a, b)[rng.integers(2)])
    with pytest.raises(ShapeGradingError, match=f"session {sid} grades other meshes"):
        compute_scores(store, bootstrap=0)


def test_scores_command_writes_three_files_deterministically(tmp_path, capsys):
    ds = fake_dataset(tmp_path / "ds")
    db = tmp_path / "run" / "judgments.sqlite"
    assert cli.main(["simulate", "--dataset", str(ds), "--db", str(db), "--subjects", "3"]) == 0
    args = ["scores", "--db", str(db), "--dataset", str(ds), "--bootstrap", "20"]
    assert cli.main(args) == 0
    out = tmp_path / "run" / "human"  # default: human/ beside the database
    files = ["human_scores.csv", "user_study_stats.json", "human_scores.json"]
    first = {f: (out / f).read_bytes() for f in files}
    assert cli.main(args + ["--out", str(tmp_path / "again")]) == 0
    assert {f: (tmp_path / "again" / f).read_bytes() for f in files} == first
    table = pd.read_csv(out / "human_scores.csv")
    assert list(table.object.unique()) == ["cow", "bunny"]  # dataset order
    assert set(table.observers) == {"simulated observers"}
    stats = json.loads(first["user_study_stats.json"])
    assert set(stats) == {"cow", "bunny"}
    for r in table.itertuples():
        assert stats[r.object]["miu"][f"{r.kind}_{r.level}"] == pytest.approx(r.miu)
    side = json.loads(first["human_scores.json"])
    assert side["observers"] == "simulated observers" and side["n_subjects"] == 3
    assert side["n_sessions"]["counted"] == 6
    assert "simulated observers" in capsys.readouterr().out


def test_scores_command_errors_are_one_line(tmp_path, capsys):
    db = tmp_path / "empty.sqlite"
    JudgmentStore(db)
    assert cli.main(["scores", "--db", str(db)]) == 2
    assert "no complete sessions to score" in capsys.readouterr().err
    assert cli.main(["scores", "--db", str(db), "--max-error", "-1"]) == 2
    assert "--max-error must be a non-negative number" in capsys.readouterr().err
    assert not (tmp_path / "human").exists()


def test_nan_free_json_sidecar(tmp_path):
    store = JudgmentStore(tmp_path / "j.sqlite", durable=False)
    play_random(store, store.add_subject(), "cow", 0)
    result = scores(tmp_path / "j.sqlite", tmp_path / "out", bootstrap=0)
    text = (tmp_path / "out" / "human_scores.json").read_text()
    assert "NaN" not in text
    assert json.loads(text)["sessions"][0]["error"] is None
    assert all(math.isnan(x) for x in result.table["std"])
