"""The limits an operator sets: new subjects and resumes per minute and address, subjects in
all, stale tokens, and idle sessions counted as abandoned."""
from __future__ import annotations

import datetime as _dt
import sqlite3

import pytest
from fastapi.testclient import TestClient

from helpers.study_api import SimClock, bearer
from helpers.study_data import make_dataset
from shape_grading.errors import ShapeGradingError
from shape_grading.study.server import tokens
from shape_grading.study.server.app import create_app

ADMIN = "limits-admin-token"


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("limits_dataset"), objects=("bunny",),
                        names=[("whiteNoise", 1), ("whiteNoise", 2), ("smoothness", 4),
                               ("impulse", 1)])


def pid(k: int) -> dict:
    return {"PROLIFIC_PID": f"{k:024x}", "STUDY_ID": "s" * 24, "SESSION_ID": f"{k:024d}"}


def test_new_subjects_and_resumes_per_minute_and_address(dataset, tmp_path):
    clock = SimClock()
    client = TestClient(create_app(dataset, tmp_path / "j.sqlite", recruitment="prolific",
                                   clock=clock, max_new_subjects_per_minute=10))
    codes = [client.post("/api/subjects", json={"participant": pid(k)}).status_code
             for k in range(50)]
    assert codes == [200] * 10 + [429] * 40
    r = client.post("/api/subjects", json={"participant": pid(60)})
    assert r.status_code == 429 and int(r.headers["retry-after"]) == 60
    assert "too many new participants" in r.json()["error"]
    resumes = [client.post("/api/resume", json=pid(0)).status_code for _ in range(20)]
    assert resumes == [200] * 10 + [429] * 10
    clock.advance(30)   # the window slides: not yet
    assert client.post("/api/subjects", json={"participant": pid(61)}).status_code == 429
    clock.advance(31)
    assert client.post("/api/subjects", json={"participant": pid(62)}).status_code == 200
    with sqlite3.connect(tmp_path / "j.sqlite") as con:
        assert con.execute("SELECT COUNT(*) FROM subjects").fetchone()[0] == 11
    # 0: no limit
    free = TestClient(create_app(dataset, tmp_path / "f.sqlite", max_new_subjects_per_minute=0))
    assert {free.post("/api/subjects", json={}).status_code for _ in range(30)} == {200}


def test_a_full_study_refuses_new_subjects_and_keeps_its_own(dataset, tmp_path):
    client = TestClient(create_app(dataset, tmp_path / "j.sqlite", recruitment="prolific",
                                   max_subjects=2))
    assert [client.post("/api/subjects", json={"participant": pid(k)}).status_code
            for k in range(3)] == [200, 200, 403]
    r = client.post("/api/subjects", json={"participant": pid(3)})
    assert r.status_code == 403 and "all the participants it needs" in r.json()["error"]
    assert client.post("/api/resume", json=pid(1)).status_code == 200   # a participant returns
    assert client.post("/api/subjects", json={"participant": pid(0)}).json()["resumed"]
    again = TestClient(create_app(dataset, tmp_path / "j.sqlite", recruitment="prolific",
                                  max_subjects=2))  # after a restart: counted from the file
    assert again.post("/api/subjects", json={"participant": pid(4)}).status_code == 403
    with pytest.raises(ShapeGradingError, match="--max-subjects must be at least 1"):
        create_app(dataset, tmp_path / "k.sqlite", max_subjects=0)


def test_tokens_are_bounded_per_subject_and_expire_unused(dataset, tmp_path):
    db = tmp_path / "j.sqlite"
    client = TestClient(create_app(dataset, db, recruitment="prolific",
                                   max_new_subjects_per_minute=0))
    first = client.post("/api/subjects", json={"participant": pid(1)}).json()["token"]
    returns = [client.post("/api/resume", json=pid(1)).json()["token"] for _ in range(10)]
    with sqlite3.connect(db) as con:
        assert con.execute("SELECT COUNT(*) FROM study_tokens").fetchone()[0] == tokens.PER_SUBJECT
    for old in [first] + returns[:-tokens.PER_SUBJECT]:
        assert client.get("/api/state", headers=bearer(old)).status_code == 401
    for kept in returns[-tokens.PER_SUBJECT:]:
        assert client.get("/api/state", headers=bearer(kept)).status_code == 200
    # a token unused for longer than IDLE_DAYS is refused, and gone after a restart
    stale = (_dt.datetime.now(_dt.timezone.utc) - _dt.timedelta(days=tokens.IDLE_DAYS + 1))
    other = client.post("/api/subjects", json={"participant": pid(2)}).json()["token"]
    with sqlite3.connect(db) as con:
        con.execute("UPDATE study_tokens SET last_used = ? WHERE token_sha256 = ?",
                    (stale.isoformat(timespec="milliseconds"), tokens.digest(other)))
    fresh = TestClient(create_app(dataset, db, recruitment="prolific"))
    assert fresh.get("/api/state", headers=bearer(other)).status_code == 401
    with sqlite3.connect(db) as con:
        digests = {r[0] for r in con.execute("SELECT token_sha256 FROM study_tokens")}
    assert tokens.digest(other) not in digests and len(digests) == tokens.PER_SUBJECT
    # the participant comes back with their IDs: a new token
    assert fresh.post("/api/resume", json=pid(2)).status_code == 200


def test_idle_sessions_count_as_abandoned(dataset, tmp_path):
    db = tmp_path / "j.sqlite"
    client = TestClient(create_app(dataset, db, admin_token=ADMIN, abandon_after=30,
                                   max_new_subjects_per_minute=0))
    sessions = []
    for _ in range(3):
        token = client.post("/api/subjects", json={}).json()["token"]
        state = client.post("/api/sessions", headers=bearer(token)).json()
        sessions.append((token, state))
    token, state = sessions[0]
    s = state["session"]
    client.post("/api/judgments", headers=bearer(token), json={
        "session": s["id"], "round": 1, "pair": [s["left"], s["right"]], "winner": s["left"]})
    long_ago = (_dt.datetime.now(_dt.timezone.utc) - _dt.timedelta(minutes=45)).isoformat(
        timespec="milliseconds")
    with sqlite3.connect(db) as con:  # the first two went quiet 45 minutes ago
        for sid in (sessions[0][1]["session"]["id"], sessions[1][1]["session"]["id"]):
            con.execute("UPDATE sessions SET created = ? WHERE id = ?", (long_ago, sid))
            con.execute("UPDATE judgments SET created = ? WHERE session_id = ?", (long_ago, sid))
    p = client.get("/api/admin/progress", headers=bearer(ADMIN)).json()
    assert p["abandon_after_minutes"] == 30
    (bunny,) = p["objects"]
    assert (bunny["complete"], bunny["active"], bunny["abandoned"]) == (0, 1, 2)
    # an abandoned session that gets an answer is in progress again
    token, state = sessions[1]
    s = state["session"]
    client.post("/api/judgments", headers=bearer(token), json={
        "session": s["id"], "round": 1, "pair": [s["left"], s["right"]], "winner": s["left"]})
    (bunny,) = client.get("/api/admin/progress", headers=bearer(ADMIN)).json()["objects"]
    assert (bunny["active"], bunny["abandoned"]) == (2, 1)
