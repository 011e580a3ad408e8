"""The study server under load and SIGKILL: the real ``shape-grading study serve`` process, real
HTTP on 127.0.0.1, a few simulated subjects driving the page's endpoints concurrently (the
bounded version of benchmarks/bench_study.py)."""
from __future__ import annotations

import pytest

from helpers import study_load as bench
from helpers.study_data import make_dataset

pytest.importorskip("uvicorn")
SUBJECTS = 3
PER_SESSION = 84  # 6 Swiss rounds × 14 pairs of 28 meshes


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    # two objects of 28 meshes each, as in the quick profile
    return make_dataset(tmp_path_factory.mktemp("load_dataset"), objects=("bunny", "cup"))


@pytest.mark.slow
def test_sigkill_mid_study_loses_no_acknowledged_judgment(dataset, tmp_path):
    r = bench.run_phase(dataset, tmp_path, n_subjects=SUBJECTS, kill_at=0.5)
    print(bench.summary("fault", r))
    assert r["killed_after_acked"] >= SUBJECTS * PER_SESSION // 2
    assert r["transport_errors"] > 0  # the subjects did meet a dead server, and resumed
    assert r["p50_ms"] <= r["p95_ms"] <= r["max_ms"]
    assert r["integrity"] == "ok"
    assert r["acked_kept"] == r["acked"] and r["acked_lost"] == 0
    assert r["acked_duplicated"] == 0 and r["acked_changed"] == 0
    assert r["phantom_judgments"] == 0  # nothing stored that no subject sent
    assert r["sessions"] == SUBJECTS and r["corrupted_sessions"] == []
    # every session holds its 84 judgments: the answered ones, plus those whose answer the kill
    # cut off although they were committed
    assert r["acked"] + r["in_flight_committed"] == SUBJECTS * PER_SESSION
    # the answers the kill cut off were sent again once the server was back, and stored once
    assert r["resent_stored_once"] == r["resent"] and r["in_flight_at_kill"] == 0
    assert r["exported_files"] == r["complete_sessions"] == SUBJECTS
    assert r["export_mismatches"] == []
    assert r["scores_equal"]
