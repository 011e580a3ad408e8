"""SQLite judgment store: sessions, validated writes, crash safety, schema upgrade, concurrency."""
import json
import os
import signal
import sqlite3
import subprocess
import sys
import threading

import numpy as np
import pytest

from shape_grading.study import schema
from shape_grading.study.store import SCHEMA_VERSION, JudgmentStore, StoreError
from shape_grading.study.tournament import SwissTournament, TournamentError
from helpers.sqlite_rows import dump

NAMES = [f"cow_kind{k}_{lvl}" for k in range(7) for lvl in range(1, 5)]


def play(store, sid, rng, until=None):
    t = store.tournament(sid)
    while not t.complete and (until is None or len(t.history) < until):
        a, b = t.pending()[0]
        t = store.record(sid, (a, b), (a, b)[rng.integers(2)], response_ms=float(rng.integers(300, 5000)))
    return t


@pytest.fixture
def store(tmp_path):
    return JudgmentStore(tmp_path / "j.sqlite")


def test_complete_session_through_the_store(store, tmp_path):
    subject = store.add_subject(label="ann", age_band="20-29", gender="woman")
    sid = store.start_session(subject, "cow", NAMES, seed=11, render="specular")
    t = play(store, sid, np.random.default_rng(0))
    assert sum(t.points.values()) == 84 and set(t.points.values()) <= set(range(7))
    # a fresh store on the same file rebuilds the same tournament from the rows alone
    again = JudgmentStore(tmp_path / "j.sqlite")
    assert again.tournament(sid).to_dict() == t.to_dict()
    assert again.points(sid) == t.points
    (s,) = again.sessions("cow")
    assert s["complete"] and s["status"] == "complete" and s["n_judgments"] == 84
    assert (s["render"], s["seed"], s["stimuli"], s["label"], s["simulated"]) == \
        ("specular", 11, NAMES, "ann", False)
    rows = again.judgments(sid)
    assert [r["position"] for r in rows] == list(range(84))
    assert [r["round"] for r in rows] == [r for r in range(1, 7) for _ in range(14)]
    assert all(r["response_ms"] >= 300 for r in rows)
    assert again.sessions("other") == []
    assert again.schema_version() == SCHEMA_VERSION


def test_a_choice_replays_no_history_unless_another_writer_added_one(store, tmp_path,
                                                                     monkeypatch):
    """A store keeps the tournament it last replayed or recorded: a whole session recorded through
    it replays nothing (one tournament step per choice, not one per stored judgment), and a
    choice another store (another process) added in between is seen: that store's pair is
    refused here, the next one accepted, and the points are those of a full replay."""
    steps = []
    original = SwissTournament.record
    monkeypatch.setattr(SwissTournament, "record",
                        lambda self, pair, winner: steps.append(1) or original(self, pair, winner))
    subject = store.add_subject(label="ann")
    sid = store.start_session(subject, "cow", NAMES, seed=4)
    t = play(store, sid, np.random.default_rng(0), until=30)
    assert len(steps) == 30
    other = JudgmentStore(tmp_path / "j.sqlite")
    pair = other.tournament(sid).pending()[0]
    other.record(sid, pair, pair[0])
    with pytest.raises(TournamentError, match="already judged"):
        store.record(sid, pair, pair[1])    # this store's own copy is stale: it replays
    t = play(store, sid, np.random.default_rng(1))
    assert t.complete and len(t.history) == 84
    assert JudgmentStore(tmp_path / "j.sqlite").tournament(sid).to_dict() == t.to_dict()


def test_bad_records_are_refused_and_leave_the_database_unchanged(store):
    subject = store.add_subject()
    sid = store.start_session(subject, "cow", NAMES, seed=2)
    t = play(store, sid, np.random.default_rng(1), until=20)  # mid round 2
    assert t.round == 2
    (a, b), (c, d) = t.pending()[:2]
    old_a, old_b = store.judgments(sid)[0]["mesh_a"], store.judgments(sid)[0]["mesh_b"]
    done = next(p for p in t.pairs() if p not in t.pending())
    before = dump(store.path)
    cases = [
        (TournamentError, "unknown mesh 'cow_kind9_9'", lambda: store.record(sid, (a, "cow_kind9_9"), a)),
        (TournamentError, "not a pair of round 2", lambda: store.record(sid, (old_a, old_b), old_a)),
        (TournamentError, "already judged", lambda: store.record(sid, done, done[1])),
        (TournamentError, "not in the pair", lambda: store.record(sid, (a, b), c)),
        (TournamentError, "not a pair of round 2", lambda: store.record(sid, (a, c), a)),
        (TournamentError, "response_ms", lambda: store.record(sid, (a, b), a, response_ms=-1)),
        (StoreError, "unknown session 999", lambda: store.record(999, (a, b), a)),
        (StoreError, "unknown subject 42", lambda: store.start_session(42, "cow", NAMES, seed=0)),
        (StoreError, "render", lambda: store.start_session(subject, "cow", NAMES, 0, render="x")),
        (TournamentError, "duplicate", lambda: store.start_session(subject, "cow", NAMES + NAMES[:1], 0)),
        (StoreError, "points must be an integer", lambda: store.import_session(
            subject, "cow", {"cow_a_1": 7}, render="diffuse", created="2022-01-01T00:00:00")),
    ]
    for error, message, call in cases:
        with pytest.raises(error, match=message):
            call()
        assert dump(store.path) == before, message
    # the refused attempts did not disturb the session: it still completes normally
    t = play(store, sid, np.random.default_rng(2))
    assert t.complete
    before = dump(store.path)
    with pytest.raises(TournamentError, match="complete"):
        store.record(sid, (a, b), a)
    assert dump(store.path) == before


def test_imported_session_keeps_points_and_refuses_judgments(store):
    subject = store.add_subject(label="bob")
    pts = {"cow_b_2": 3, "cow_a_1": 0, "cow_c_1": 6}
    sid = store.import_session(subject, "cow", pts, render="mid", created="2022-07-27T08:09:43",
                               accepted=False, source="f.json", source_error="1.25")
    assert list(store.points(sid).items()) == list(pts.items())  # file order kept
    (s,) = store.sessions()
    assert s["imported"] and s["complete"] and s["accepted"] == 0 and s["source_error"] == "1.25"
    before = dump(store.path)
    with pytest.raises(TournamentError, match="imported"):
        store.record(sid, ("cow_b_2", "cow_a_1"), "cow_a_1")
    assert dump(store.path) == before


CHILD = r"""
import sys, numpy as np
from shape_grading.study.store import JudgmentStore
store = JudgmentStore(sys.argv[1])
sid = int(sys.argv[2])
rng = np.random.default_rng(5)
t = store.tournament(sid)
while not t.complete:
    a, b = t.pending()[0]
    w = (a, b)[rng.integers(2)]
    t = store.record(sid, (a, b), w)
    print(len(t.history) - 1, a, b, w, flush=True)   # reported only after the commit
"""


def test_killed_process_loses_nothing_already_recorded(tmp_path):
    path = tmp_path / "j.sqlite"
    store = JudgmentStore(path)
    sid = store.start_session(store.add_subject(), "cow", NAMES, seed=3)
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(path), str(sid)],
                             stdout=subprocess.PIPE, text=True)
    reported = []
    for line in child.stdout:
        reported.append(line.split())
        if len(reported) == 40:
            os.kill(child.pid, signal.SIGKILL)
            break
    child.wait()
    child.stdout.close()
    assert child.returncode == -signal.SIGKILL
    con = sqlite3.connect(path)
    assert con.execute("PRAGMA integrity_check").fetchone() == ("ok",)
    con.close()
    rows = JudgmentStore(path).judgments(sid)
    stored = [[str(r["position"]), r["mesh_a"], r["mesh_b"], r["winner"]] for r in rows]
    assert len(stored) >= 40 and stored[:40] == reported
    # the database is consistent: the session replays and can be finished
    t = play(JudgmentStore(path), sid, np.random.default_rng(0))
    assert t.complete and sum(t.points.values()) == 84


# The version-1 layout as an old file on disk would have it (written independently of the store).
V1 = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE subjects (id INTEGER PRIMARY KEY, label TEXT,
    simulated INTEGER NOT NULL DEFAULT 0 CHECK (simulated IN (0, 1)), created TEXT NOT NULL);
CREATE TABLE sessions (id INTEGER PRIMARY KEY, subject_id INTEGER NOT NULL REFERENCES subjects(id),
    object TEXT NOT NULL, stimuli TEXT NOT NULL, seed INTEGER, created TEXT NOT NULL,
    status TEXT NOT NULL);
CREATE TABLE judgments (id INTEGER PRIMARY KEY, session_id INTEGER NOT NULL REFERENCES sessions(id),
    round INTEGER NOT NULL, mesh_a TEXT NOT NULL, mesh_b TEXT NOT NULL, winner TEXT NOT NULL,
    created TEXT NOT NULL, response_ms REAL);
CREATE INDEX judgments_session ON judgments(session_id);
INSERT INTO meta VALUES ('schema_version', '1');
"""


def test_upgrade_from_schema_version_1(tmp_path):
    path = tmp_path / "old.sqlite"
    con = sqlite3.connect(path)
    con.executescript(V1)
    con.execute("INSERT INTO subjects VALUES (1, 'old', 0, '2023-01-01T00:00:00')")
    rng = np.random.default_rng(4)
    expected = {}
    for sid, n in ((1, 84), (2, 30)):
        t = SwissTournament(NAMES, seed=sid)
        con.execute("INSERT INTO sessions VALUES (?, 1, 'cow', ?, ?, 'x', ?)",
                    (sid, json.dumps(NAMES), sid, "complete" if n == 84 else "active"))
        for _ in range(n):
            a, b = t.pending()[0]
            w = (a, b)[rng.integers(2)]
            con.execute("INSERT INTO judgments (session_id, round, mesh_a, mesh_b, winner, created,"
                        " response_ms) VALUES (?, ?, ?, ?, ?, 'x', 100)", (sid, t.round, a, b, w))
            t.record((a, b), w)
        expected[sid] = t
    con.commit()
    con.close()

    store = JudgmentStore(path)
    assert store.schema_version() == SCHEMA_VERSION
    assert all(s["design"] == "swiss" for s in store.sessions())
    for sid, t in expected.items():
        assert store.tournament(sid).to_dict() == t.to_dict()
        assert [j["position"] for j in store.judgments(sid)] == list(range(len(t.history)))
    s1, s2 = store.sessions()
    assert s1["complete"] and not s2["complete"]
    assert (s1["render"], s1["rounds"], s1["accepted"]) == ("diffuse", 6, None)
    assert store.subjects()[0]["gender"] is None
    t = play(store, 2, np.random.default_rng(0))  # the unfinished session continues on v2
    assert t.complete and store.sessions()[1]["status"] == "complete"
    # re-opening an upgraded file is a no-op
    before = dump(path)
    JudgmentStore(path)
    assert dump(path) == before


def test_newer_or_foreign_files_are_refused(tmp_path):
    newer = tmp_path / "newer.sqlite"
    JudgmentStore(newer)
    con = sqlite3.connect(newer)
    con.execute("UPDATE meta SET value = '99'")
    con.commit()
    con.close()
    with pytest.raises(StoreError, match="schema version 99 is newer"):
        JudgmentStore(newer)
    foreign = tmp_path / "foreign.sqlite"
    con = sqlite3.connect(foreign)
    con.execute("CREATE TABLE t (x)")
    con.commit()
    con.close()
    with pytest.raises(StoreError, match="not a judgment database"):
        JudgmentStore(foreign)
    garbage = tmp_path / "garbage.sqlite"
    garbage.write_bytes(b"this is not sqlite at all" * 100)
    with pytest.raises(StoreError, match="garbage.sqlite: not a usable SQLite database"):
        JudgmentStore(garbage)


def test_concurrent_writers_on_one_file(tmp_path):
    path = tmp_path / "j.sqlite"
    shared = JudgmentStore(path)
    subject = shared.add_subject()
    sessions = [shared.start_session(subject, "cow", NAMES, seed=s) for s in range(4)]
    errors = []

    def player(sid, seed):
        try:
            own = JudgmentStore(path) if seed % 2 else shared  # own instance or shared one
            play(own, sid, np.random.default_rng(seed))
        except Exception as exc:  # pragma: no cover - reported below
            errors.append(exc)

    threads = [threading.Thread(target=player, args=(sid, i)) for i, sid in enumerate(sessions)]
    # two racers on one extra session: each pending pair may be judged by one of them only
    race = shared.start_session(subject, "cow", NAMES, seed=9)
    wins = []

    def racer(name):
        rng = np.random.default_rng(len(name))
        while True:
            t = shared.tournament(race)
            if t.complete:
                return
            a, b = t.pending()[0]
            try:
                shared.record(race, (a, b), (a, b)[rng.integers(2)])
                wins.append(name)
            except TournamentError as exc:  # lost the race for this pair
                if not any(m in str(exc) for m in ("already judged", "not a pair", "complete")):
                    errors.append(exc)

    threads += [threading.Thread(target=racer, args=(n,)) for n in ("r", "rr")]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert errors == []
    for sid in sessions + [race]:
        t = shared.tournament(sid)
        assert t.complete and sum(t.points.values()) == 84
        assert len(shared.judgments(sid)) == 84
    assert len(wins) == 84


def test_durability_setting(tmp_path):
    # FULL (2): every commit synced before record() returns; NORMAL (1) for regenerable data
    assert JudgmentStore(tmp_path / "a.sqlite")._con().execute("PRAGMA synchronous").fetchone()[0] == 2
    fast = JudgmentStore(tmp_path / "b.sqlite", durable=False)
    assert fast._con().execute("PRAGMA synchronous").fetchone()[0] == 1
    assert fast._con().execute("PRAGMA journal_mode").fetchone()[0] == "wal"


def test_upgrade_from_schema_version_4_keeps_the_study_servers_tokens(tmp_path):
    """A file of schema 4, with the token table its study server made outside the schema: the
    tokens stay valid (last used = made), and the columns and tables of version 5 are there."""
    path = tmp_path / "v4.sqlite"
    con = sqlite3.connect(path)
    for script in [schema.SCHEMA_V1] + [schema.UPGRADES[v] for v in (1, 2, 3)]:
        for statement in schema.statements(script):
            con.execute(statement)
    con.execute("INSERT INTO meta VALUES ('participant_secret', 'x')")
    con.execute("CREATE TABLE study_tokens (token_sha256 TEXT PRIMARY KEY, subject_id INTEGER"
                " NOT NULL REFERENCES subjects(id), created TEXT NOT NULL)")
    con.execute("INSERT INTO subjects (id, label, simulated, created) VALUES (1, 'a', 0, 'x')")
    con.execute("INSERT INTO study_tokens VALUES ('d1', 1, '2024-05-01T10:00:00.000+00:00')")
    con.commit()
    con.close()
    store = JudgmentStore(path)
    assert store.schema_version() == SCHEMA_VERSION == 5
    assert store.token("d1") == (1, "2024-05-01T10:00:00.000+00:00")
    sid = store.start_session(1, "cow", NAMES, seed=2)
    a, b = store.tournament(sid).pending()[0]
    store.record(sid, (a, b), a, response_ms=420.0)
    (j,) = store.judgments(sid)
    assert (j["response_ms"], j["client_response_ms"]) == (420.0, None)
    assert store.last_answer(sid) == {"position": 0, "catch": False, "pair": (a, b), "winner": a}
    ids = store.stimulus_ids([("distorted", n) for n in NAMES[:3]] + [("reference", "cow")])
    again = store.stimulus_ids([("reference", "cow")])  # made once, then found
    assert again == {("reference", "cow"): ids["reference", "cow"]}
    assert len(set(ids.values())) == 4
