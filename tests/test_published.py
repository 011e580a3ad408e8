"""Published formats: per-subject JSON files and user_study_stats.json."""
import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from shape_grading import cli
from shape_grading.dataset.published import (PublishedFormatError, parse_subject_name,
                                             read_subject_file, read_user_study_stats,
                                             subject_file_name, user_study_stats,
                                             write_user_study_stats)
from shape_grading.study.subjects import export_subjects, import_subjects
from shape_grading.study.scores import compute_scores
from shape_grading.study.store import JudgmentStore
from helpers.fake_study import play_random
from helpers.sqlite_rows import dump

FIXTURES = Path(__file__).parent / "fixtures" / "published"
FILES = sorted(FIXTURES.glob("*.json"))


def test_fixture_names_parse_and_rebuild_exactly():
    assert len(FILES) == 6
    for path in FILES:
        f = read_subject_file(path)
        assert len(f.points) == 28 and sum(f.points.values()) == 84
        rebuilt = subject_file_name(f.object, f.render, f.user, f.created, f.gender, f.points,
                                    f.accepted, f.error)
        assert rebuilt == path.name
    f = parse_subject_name("animal_Mid_alice_20220728_101500_woman_f28_s84_T0.8125.json")
    assert f == {"object": "animal", "render": "mid", "user": "alice",
                 "created": "2022-07-28T10:15:00", "gender": "woman", "n": 28, "total": 84,
                 "accepted": True, "error": "0.8125"}
    f = parse_subject_name("animal_Diff_tyluan_20220727_080943_f28_s84_F.json")
    assert (f["gender"], f["accepted"], f["error"], f["render"]) == (None, False, None, "diffuse")


def test_import_then_export_round_trips_byte_for_byte(tmp_path):
    store = JudgmentStore(tmp_path / "j.sqlite", durable=False)
    report = import_subjects(store, FIXTURES)
    assert sorted(report["imported"]) == [p.name for p in FILES] and report["skipped"] == []
    written = export_subjects(store, tmp_path / "out")
    assert sorted(p.name for p in written) == [p.name for p in FILES]
    for path in FILES:
        assert (tmp_path / "out" / path.name).read_bytes() == path.read_bytes()
    # alice (woman) graded two objects: one subject; the files' fields are kept
    subjects = {(s["label"], s["gender"]) for s in store.subjects()}
    assert subjects == {("tyluan", None), ("alice", "woman"), ("bob", "man"), ("carol", "others")}
    renders = {s["source"]: s["render"] for s in store.sessions()}
    assert renders["animal_Spec_bob_20220728_111111_man_f28_s84_F3.2500.json"] == "specular"
    # importing again skips every file and changes nothing
    before = dump(store.path)
    assert import_subjects(store, FIXTURES)["skipped"] == [p.name for p in FILES]
    assert dump(store.path) == before


def test_scores_from_imported_files_skip_sessions_flagged_F(tmp_path):
    store = JudgmentStore(tmp_path / "j.sqlite", durable=False)
    import_subjects(store, FIXTURES)
    result = compute_scores(store, max_error=1e9, bootstrap=0)
    t = result.table
    assert result.sidecar["n_sessions"]["rejected at source"] == 1
    assert result.sidecar["observers"] == "human"
    animal = [json.loads(p.read_text()) for p in FILES
              if p.name.startswith("animal") and "_F" not in p.name]
    assert len(animal) == 3
    for r in t[t.object == "animal"].itertuples():
        key = f"{r.kind}_{r.level}"
        assert r.miu == pytest.approx(np.mean([d[key] for d in animal]))
        assert r.n_sessions == 3
    assert t["bt"].isna().all()  # no pairwise choices in published files


def _bad(tmp_path, name, content):
    folder = tmp_path / "in"
    folder.mkdir(exist_ok=True)
    shutil.copy(FILES[0], folder / FILES[0].name)
    (folder / name).write_text(content)
    return folder


GOOD = json.loads(FILES[0].read_text())


@pytest.mark.parametrize("name, content, message", [
    ("animal_Diff_x_20220727.json", json.dumps(GOOD), "not a per-subject file name"),
    ("animal_Glossy_x_20220727_080943_f28_s84_T.json", json.dumps(GOOD), "render 'Glossy'"),
    ("animal_Diff_x_20221327_080943_f28_s84_T.json", json.dumps(GOOD), "bad date/time"),
    ("animal_Diff_x_20220727_080943_f28_s84_Tabc.json", json.dumps(GOOD), "screening error 'abc'"),
    ("animal_Diff_x_20220727_080943_f28_s84_T.json", json.dumps(GOOD)[:-3], "unreadable JSON"),
    ("animal_Diff_x_20220727_080943_f28_s84_T.json", "[1, 2]", "expected a non-empty object"),
    ("animal_Diff_x_20220727_080943_f27_s84_T.json", json.dumps(GOOD), "says f27 but the file grades 28"),
    ("animal_Diff_x_20220727_080943_f28_s80_T.json", json.dumps(GOOD), "says s80 but the points sum to 84"),
    ("animal_Diff_x_20220727_080943_f28_s84_T.json", json.dumps({**GOOD, "impulse_1": 7}), "integer in 0..6"),
    ("animal_Diff_x_20220727_080943_f28_s84_T.json", json.dumps({**GOOD, "impulse_1": 2.5}), "integer in 0..6"),
    ("animal_Diff_x_20220727_080943_f29_s84_T.json", json.dumps({**GOOD, "impulse 9": 0}), "is not '{kind}_{level}'"),
])
def test_malformed_files_are_refused_and_the_store_is_unchanged(tmp_path, name, content, message):
    store = JudgmentStore(tmp_path / "j.sqlite", durable=False)
    play_random(store, store.add_subject(), "animal", 0)
    before = dump(store.path)
    with pytest.raises(PublishedFormatError, match=message):
        import_subjects(store, _bad(tmp_path, name, content))
    assert dump(store.path) == before


def test_played_sessions_export_and_import_back(tmp_path):
    store = JudgmentStore(tmp_path / "j.sqlite", durable=False)
    dan = store.add_subject(label="dan_the_man", gender="man")
    eve, fay = store.add_subject(label="eve"), store.add_subject(label="fay")
    plays = ((dan, "animal"), (eve, "animal"), (fay, "animal"), (dan, "plant"))
    for seed, (subject, obj) in enumerate(plays):
        play_random(store, subject, obj, seed)
    store.start_session(dan, "plant", [f"plant_impulse_{i}" for i in (1, 2)], seed=0)  # incomplete
    result = compute_scores(store, max_error=1e9, bootstrap=0)
    paths = export_subjects(store, tmp_path / "out", result.verdicts)
    assert len(paths) == 4
    for path in paths:
        f = parse_subject_name(path.name)
        assert (f["render"], f["n"], f["total"], f["accepted"]) == ("diffuse", 28, 84, True)
        assert (f["user"], f["gender"]) in {("dan-the-man", "man"), ("eve", None), ("fay", None)}
        assert (f["error"] is None) == (f["object"] == "plant")  # a lone session is unscreened
    back = JudgmentStore(tmp_path / "back.sqlite", durable=False)
    import_subjects(back, tmp_path / "out")
    got = {(s["object"], s["label"]): back.points(s["id"]) for s in back.sessions()}
    want = {(s["object"], s["label"].replace("_", "-")): store.points(s["id"])
            for s in store.sessions() if s["complete"]}
    assert got == want and len(got) == 4


def test_user_study_stats_round_trip(tmp_path):
    table = pd.DataFrame([("cow", "impulse", 1, 3.5), ("cow", "whiteNoise", 4, 1.25),
                          ("pig", "smoothness", 2, 6.0)], columns=["object", "kind", "level", "miu"])
    write_user_study_stats(tmp_path / "s.json", table)
    data = json.loads((tmp_path / "s.json").read_text())
    assert data == {"cow": {"miu": {"impulse_1": 3.5, "whiteNoise_4": 1.25}},
                    "pig": {"miu": {"smoothness_2": 6.0}}}
    back = read_user_study_stats(tmp_path / "s.json")
    pd.testing.assert_frame_equal(back, table)
    assert user_study_stats(back) == data
    for bad, message in (("[]", "expected"), ('{"cow": {"mu": {}}}', "expected"),
                         ('{"cow": {"miu": {"impulse": 1}}}', "not '{kind}_{level}'"),
                         ('{"cow": {"miu": {"impulse_1": "x"}}}', "finite number"), ("{", "unreadable")):
        (tmp_path / "bad.json").write_text(bad)
        with pytest.raises(PublishedFormatError, match=message):
            read_user_study_stats(tmp_path / "bad.json")


def test_scores_command_imports_and_exports_subject_files(tmp_path):
    db = tmp_path / "j.sqlite"
    assert cli.main(["scores", "--db", str(db), "--import-subjects", str(FIXTURES),
                     "--export-subjects", str(tmp_path / "subjects"), "--out", str(tmp_path / "h")]) == 0
    for path in FILES:
        assert (tmp_path / "subjects" / path.name).read_bytes() == path.read_bytes()
    stats = json.loads((tmp_path / "h" / "user_study_stats.json").read_text())
    assert set(stats) == {"animal", "building"} and len(stats["animal"]["miu"]) == 28
