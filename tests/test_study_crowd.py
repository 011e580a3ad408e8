"""An online study with a crowd: platform IDs, consent, completion codes, catch trials, the
careless-answering rules of ``scores``, the admin progress, group commit, the serve options."""
from __future__ import annotations

import asyncio
import io
import os
import sqlite3
import zipfile

import numpy as np
import pytest
from fastapi.testclient import TestClient

from helpers.scripts import load_benchmark
from helpers.study_api import SimClock, bearer, oracle, think
from helpers.study_data import make_dataset
from shape_grading.benchmark.report import rejections_note
from shape_grading.study.scores import compute_scores
from shape_grading.study.server import meshbuf
from shape_grading.study.server.app import create_app
from shape_grading.study.server.groupcommit import GroupCommit, WriteFailed
from shape_grading.study.server.options import CATCH_KINDS
from shape_grading.study.store import JudgmentStore

ADMIN = "crowd-admin-token"
PID, STUDY, SESSION = "5f3a9c1e2b7d4a6f8e0c1d2b", "6a1b2c3d4e5f6a7b8c9d0e1f", "sess_0001"
FIELDS = {"PROLIFIC_PID": PID, "STUDY_ID": STUDY, "SESSION_ID": SESSION}
CONSENT = "Taking part is voluntary.\n<b>Not bold</b> & you may stop at any time."


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("crowd_dataset"))


@pytest.fixture(scope="module")
def one_object(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("crowd_one"), objects=("bunny",))


def prolific(dataset, db, **options):
    """A Prolific study with consent; session seeds (so catch positions) derived from seed 1;
    its clock moves on by each answer's think time."""
    options = {"recruitment": "prolific", "consent": CONSENT, "seed": 1, **options}
    return TestClient(create_app(dataset, db, admin_token=ADMIN, clock=SimClock(), **options))


def join(client, fields=FIELDS, **body):
    return client.post("/api/subjects", json={"consent": True, "participant": fields, **body})


def answer(client, token, state, pick):
    s = state["session"]
    think(client, 2500)
    r = client.post("/api/judgments", headers=bearer(token), json={
        "session": s["id"], "round": s["round"], "pair": [s["left"], s["right"]],
        "winner": pick(s), "response_ms": 2500})
    assert r.status_code == 200, r.text
    return r.json()


def careful(client):
    """The reference in a catch pair, else the less distorted mesh."""
    know = oracle(client)
    return lambda s: know.better(s["left"], s["right"])  # the reference is level 0


def play_session(client, token, state, pick=None):
    pick = pick or careful(client)
    if state["session"] is None:
        state = client.post("/api/sessions", headers=bearer(token)).json()
    sid = state["session"]["id"]
    while state["session"] is not None and state["session"]["id"] == sid:
        state = answer(client, token, state, pick)
    return state


def subject_count(db):
    with sqlite3.connect(db) as con:
        return con.execute("SELECT COUNT(*) FROM subjects").fetchone()[0]


@pytest.mark.parametrize("query, words", [
    ({}, "lacks PROLIFIC_PID"),
    ({**FIELDS, "PROLIFIC_PID": "{{%PROLIFIC_PID%}}"}, "PROLIFIC_PID is malformed"),
    ({**FIELDS, "PROLIFIC_PID": "a" * 65}, "longer than 64 characters"),
    ({**FIELDS, "PROLIFIC_PID": "abc def"}, "malformed"),
    ({k: v for k, v in FIELDS.items() if k != "SESSION_ID"}, "lacks SESSION_ID"),
])
def test_missing_overlong_and_malformed_ids_are_refused(dataset, tmp_path, query, words):
    db = tmp_path / "j.sqlite"
    client = prolific(dataset, db)
    page = client.get("/", params=query)
    assert page.status_code == 400 and words in page.text
    assert "<script" not in page.text and "{{%" not in page.text  # a notice, escaped
    for path in ("/api/subjects", "/api/resume"):
        body = {"consent": True, "participant": query} if path == "/api/subjects" else query
        r = client.post(path, json=body)
        assert r.status_code == 400 and words in r.json()["error"], (path, r.text)
    assert subject_count(db) == 0
    assert client.get("/", params=FIELDS).status_code == 200


def test_mturk_preview_and_the_study_without_recruitment(dataset, tmp_path):
    mturk = TestClient(create_app(dataset, tmp_path / "m.sqlite", recruitment="mturk"))
    preview = mturk.get("/", params={"workerId": "A1B2C3", "assignmentId":
                                     "ASSIGNMENT_ID_NOT_AVAILABLE", "hitId": "3XYZ"})
    assert preview.status_code == 200 and "accept the HIT" in preview.text
    plain = TestClient(create_app(dataset, tmp_path / "p.sqlite"))
    assert plain.get("/", params={"PROLIFIC_PID": "{{%x%}}"}).status_code == 200  # as before
    assert plain.get("/api/config").json()["recruitment"] is None
    assert plain.post("/api/resume", json=FIELDS).status_code == 404
    r = plain.post("/api/subjects", json={})
    assert r.status_code == 200 and r.json()["completion"] is None


def test_consent_returning_participant_and_only_a_keyed_hash_leaves(dataset, tmp_path):
    db = tmp_path / "j.sqlite"
    client = prolific(dataset, db, objects_per_subject=1)
    config = client.get("/api/config").json()
    assert config["consent"] == CONSENT
    assert config["recruitment"] == {"platform": "prolific", "fields": list(FIELDS)}
    assert client.post("/api/resume", json=FIELDS).status_code == 404  # new here
    r = client.post("/api/subjects", json={"participant": FIELDS})
    assert r.status_code == 400 and "consent" in r.json()["error"]
    assert subject_count(db) == 0

    first = join(client, gender="woman")
    assert first.status_code == 200 and first.json()["resumed"] is False
    token, state = first.json()["token"], first.json()
    state = client.post("/api/sessions", headers=bearer(token)).json()
    for _ in range(10):
        state = answer(client, token, state, careful(client))
    # the same participant in another browser: their own subject, where they left it
    back = client.post("/api/resume", json=FIELDS).json()
    assert back["resumed"] and back["subject"] == first.json()["subject"]
    assert back["session"] == state["session"]
    again = join(client, gender="man")  # the form sent twice: still the one subject
    assert again.json()["resumed"] and again.json()["subject"] == back["subject"]
    assert subject_count(db) == 1
    other = join(client, {**FIELDS, "PROLIFIC_PID": "0" * 24})
    assert other.json()["subject"] != back["subject"] and not other.json()["resumed"]

    store = JudgmentStore(db)
    subject = store.subject(back["subject"])
    assert subject["consent_at"] and subject["gender"] == "woman"
    key = store.participant_key("prolific", PID)
    assert subject["label"] == f"prolific-{key[:16]}" and PID not in key
    play_session(client, back["token"], back)
    archive = client.get("/api/admin/export", headers=bearer(ADMIN)).content
    with zipfile.ZipFile(io.BytesIO(archive)) as z:
        names = z.namelist()
        blobs = b"".join(z.read(n) for n in names)
    assert any(key[:16] in n for n in names)
    for raw in (PID, STUDY, SESSION):
        assert raw not in " ".join(names) and raw.encode() not in blobs
        assert raw not in client.get("/api/admin/sessions", headers=bearer(ADMIN)).text
    listing = client.get("/api/admin/participants", headers=bearer(ADMIN)).json()["participants"]
    mine = next(p for p in listing if p["subject_id"] == back["subject"])
    assert mine["fields"] == FIELDS and mine["finished"]
    assert client.get("/api/admin/participants").status_code == 401


def test_completion_code_generated_or_given_and_the_link_back(dataset, tmp_path):
    url = "https://app.prolific.com/submissions/complete?cc={code}"
    client = prolific(dataset, tmp_path / "a.sqlite", objects_per_subject=1, completion_url=url)
    created = join(client).json()
    assert created["completion"] is None and created["objects_total"] == 1
    done = play_session(client, created["token"], created)
    code = done["completion"]["code"]
    assert done["session"] is None and done["next_object"] is None and len(code) == 8
    assert code == JudgmentStore(tmp_path / "a.sqlite").subject(created["subject"])["completion_code"]
    assert done["completion"]["url"] == url.replace("{code}", code)
    assert client.post("/api/sessions", headers=bearer(created["token"])).status_code == 409
    # a fixed code (one per study, as Prolific uses); no link without --completion-url
    fixed = prolific(dataset, tmp_path / "b.sqlite", objects_per_subject=1,
                     completion_code="C1A2B3C4")
    created = join(fixed).json()
    assert play_session(fixed, created["token"], created)["completion"] == {
        "code": "C1A2B3C4", "url": None}


def test_catch_trials_are_recorded_apart_and_never_score(dataset, tmp_path):
    db = tmp_path / "j.sqlite"
    client = prolific(dataset, db, catch_rate=0.2)
    created = join(client).json()
    state = client.post("/api/sessions", headers=bearer(created["token"])).json()
    obj = state["session"]["object"]
    ref = client.app.state.study.stimuli.reference_candidate(obj)
    know = oracle(client)
    # the reference as a candidate: the reference view's triangles (in an order of their own)
    as_candidate, view = (meshbuf.decode(client.get(url).content)[:2]
                          for url in (f"/api/mesh/{ref}", f"/api/reference/{obj}"))
    assert triangles(*as_candidate) == triangles(*view)
    shown, wrong = 0, None
    while state["session"] is not None:
        s = state["session"]
        if ref in (s["left"], s["right"]):
            shown += 1
            other = s["right"] if s["left"] == ref else s["left"]
            name = know.name(other)
            assert name.endswith("_4") and name.split("_")[1] in CATCH_KINDS
            # a catch pair is the pair to answer: the tournament's pair is refused meanwhile
            if wrong is None:
                wrong = other
                pick = lambda s: other  # noqa: E731 - fail this one on purpose
                state = answer(client, created["token"], state, pick)
                continue
        state = answer(client, created["token"], state, careful(client))
    store = JudgmentStore(db)
    (session,) = store.sessions()
    catches = store.catch_trials(session["id"])
    assert shown == len(catches) >= 5  # 84 positions × 0.2
    assert [c["correct"] for c in catches].count(False) == 1
    assert catches[0]["winner"] == know.name(wrong)
    assert session["complete"] and session["n_judgments"] == 84
    assert sum(store.points(session["id"]).values()) == 84
    # the tournament's judgments hold the session's distorted meshes only, never the reference
    assert all({j["mesh_a"], j["mesh_b"]} <= set(session["stimuli"])
               for j in store.judgments(session["id"]))


def triangles(positions, faces):
    """A mesh's triangles as a set of vertex-position triples (independent of the order of its
    vertices and faces)."""
    return {frozenset(map(tuple, positions[f].tolist())) for f in np.asarray(faces)}


@pytest.fixture(scope="module")
def screening():
    return load_benchmark("crowd_screening")


@pytest.mark.slow
def test_a_random_clicker_fails_catch_trials_and_scores_rejects_it(screening, one_object,
                                                                   tmp_path):
    db = tmp_path / "j.sqlite"
    careless = screening.crowd(one_object, db, subjects=5, careless_share=0.2, catch_rate=0.2)
    assert len(careless) == 1
    store = JudgmentStore(db)
    result = compute_scores(store, one_object, bootstrap=0)
    entries = {e["subject_id"]: e for e in result.sidecar["sessions"]}
    random_subject = careless[0] + 1
    assert entries[random_subject]["status"] == "rejected (catch trials)"
    assert entries[random_subject]["catch_failures"] >= 3
    assert all(e["status"] == "accepted" for k, e in entries.items() if k != random_subject)
    assert result.sidecar["rejections"]["catch_trials"]["sessions"] == 1
    assert result.sidecar["n_sessions"]["rejected (catch trials)"] == 1
    assert result.table.n_sessions.unique().tolist() == [4]
    note = rejections_note(result.sidecar)
    assert note.startswith("4 of 5 complete sessions counted") and "1 for catch trials" in note
    # the response-time rule: the random clicker answers in about 0.6 s, the others in 3 s
    fast = compute_scores(store, one_object, bootstrap=0, max_catch_failures=100,
                          min_response_ms=1000)
    entries = {e["subject_id"]: e for e in fast.sidecar["sessions"]}
    assert entries[random_subject]["status"] == "rejected (response time)"
    assert entries[random_subject]["median_response_ms"] < 1000
    assert fast.sidecar["rejections"]["response_time"]["sessions"] == 1
    assert "1 for response time (median response under 1000 ms)" in rejections_note(fast.sidecar)


def test_admin_progress(dataset, tmp_path):
    client = prolific(dataset, tmp_path / "j.sqlite", objects_per_subject=1, target_sessions=3,
                      catch_rate=0.2)
    assert client.get("/api/admin/progress").status_code == 401
    assert client.get("/api/admin/progress", headers=bearer("nope")).status_code == 401
    first = join(client).json()
    play_session(client, first["token"], first, pick=lambda s: s["left"])  # careless
    second = join(client, {**FIELDS, "PROLIFIC_PID": "b" * 24}).json()
    state = client.post("/api/sessions", headers=bearer(second["token"])).json()
    for _ in range(5):
        state = answer(client, second["token"], state, careful(client))
    p = client.get("/api/admin/progress", headers=bearer(ADMIN)).json()
    assert p["subjects"] == {"started": 2, "finished": 1}
    assert p["target_sessions"] == 3 and p["objects_per_subject"] == 1
    assert {o["object"]: (o["complete"], o["active"], o["target"]) for o in p["objects"]} == {
        "bunny": (1, 0, 3), "cup": (0, 1, 3)}
    trials = JudgmentStore(tmp_path / "j.sqlite").catch_trials()
    assert p["catch_trials"]["shown"] == len(trials) > 0
    assert p["catch_trials"]["failed"] == sum(not c["correct"] for c in trials) > 0
    assert p["judgments"]["total"] == p["judgments"]["last_minute"] == 89
    assert p["judgments"]["median_response_ms"] == 2500
    page = client.get("/admin")
    assert page.status_code == 200 and "/static/admin.js" in page.text
    assert client.get("/static/admin.js").status_code == 200


def test_group_commit_acknowledges_only_committed_writes(tmp_path):
    store = JudgmentStore(tmp_path / "j.sqlite")
    writer = GroupCommit(store)

    def insert(label):
        return lambda con: JudgmentStore.insert_subject(con, label=label)

    def broken(con):
        raise sqlite3.IntegrityError("no")

    async def batch():
        loop = asyncio.get_running_loop()
        futures = [loop.create_future() for _ in range(4)]
        items = [(insert("a"), 0), (broken, 0), (insert("b"), 0), (insert("c"), None)]
        batch = [(fn, e, loop, f) for (fn, e), f in zip(items, futures)]
        await asyncio.to_thread(lambda: writer._commit(store._con(), batch))
        return await asyncio.gather(*futures, return_exceptions=True)

    first, failed, after, untagged = asyncio.run(batch())
    assert isinstance(first, int) and isinstance(failed, sqlite3.IntegrityError)
    assert isinstance(after, WriteFailed) and isinstance(untagged, WriteFailed)
    assert writer.epoch == 1 and [s["label"] for s in store.subjects()] == ["a"]

    async def stale_then_fresh():
        with pytest.raises(WriteFailed):  # built on state older than the failure
            await writer.run(insert("d"), epoch=0)
        return await writer.run(insert("e"), epoch=writer.epoch)

    assert asyncio.run(stale_then_fresh()) > first
    writer.close()
    assert [s["label"] for s in JudgmentStore(tmp_path / "j.sqlite").subjects()] == ["a", "e"]


def test_serve_options_for_a_public_host(dataset, tmp_path, monkeypatch, capsys):
    import uvicorn

    from shape_grading.cli import main

    served = {}
    monkeypatch.setattr(uvicorn, "run", lambda app, **kwargs: served.update(app=app, **kwargs))
    consent = tmp_path / "consent.md"
    consent.write_text(CONSENT + "\n")
    token_file = tmp_path / "admin-token"
    args = ["study", "serve", "--dataset", str(dataset), "--db", str(tmp_path / "j.sqlite"),
            "--host", "127.0.0.1", "--allowed-host", "study.example.org", "--proxy",
            "--recruitment", "prolific", "--consent", str(consent), "--catch-rate", "0.1",
            "--admin-token-file", str(token_file)]
    assert main(args) == 0
    token = token_file.read_text().strip()
    assert os.stat(token_file).st_mode & 0o777 == 0o600 and len(token) >= 32
    assert served["proxy_headers"] and served["forwarded_allow_ips"] == "127.0.0.1"
    app = served["app"]
    assert app.state.admin_token == token
    public = TestClient(app, base_url="https://study.example.org")
    assert public.get("/", params=FIELDS).status_code == 200
    assert public.get("/api/config").json()["consent"] == CONSENT
    assert TestClient(app, base_url="http://127.0.0.1").get("/api/config").status_code == 200
    assert TestClient(app, base_url="https://evil.example").get("/api/config").status_code == 400
    assert main(args) == 0 and served["app"].state.admin_token == token  # same across restarts
    empty = tmp_path / "empty.md"
    empty.write_text("  \n")
    assert main(args[:-4] + ["--consent", str(empty)]) == 2
    assert "consent text is empty" in capsys.readouterr().err
    assert main(args + ["--completion-url", "ftp://x/{code}"]) == 2
    assert "--completion-url must be an http(s) URL" in capsys.readouterr().err


def test_the_operator_is_warned_and_the_admin_token_printed_only_when_made_here(
        dataset, tmp_path, monkeypatch, capsys):
    import uvicorn

    from shape_grading.cli import main

    monkeypatch.setattr(uvicorn, "run", lambda app, **kwargs: None)
    base = ["study", "serve", "--dataset", str(dataset), "--db", str(tmp_path / "j.sqlite"),
            "--recruitment", "prolific"]
    assert main(base) == 0
    out, err = capsys.readouterr()
    assert "warning: --recruitment prolific without --completion-code" in err
    assert "admin token (Authorization: Bearer ...): " in out  # made here: shown once
    token_file = tmp_path / "admin-token"
    for _ in range(2):  # written to the file, then read from it: never printed
        assert main(base + ["--completion-code", "C1A2B3C4", "--admin-token-file",
                            str(token_file)]) == 0
        out, err = capsys.readouterr()
        assert token_file.read_text().strip() not in out + err
        assert f"admin token: in {token_file}" in out and "warning" not in err


def test_consent_from_markdown_with_html_disabled_or_plain_text(dataset, tmp_path, monkeypatch):
    import uvicorn

    from shape_grading.cli import main

    served = {}
    monkeypatch.setattr(uvicorn, "run", lambda app, **kwargs: served.update(app=app))
    text = "# Consent\n\nTaking part is **voluntary**.\n<script>alert(1)</script> <b>no</b>"
    for name, html in (("consent.md", "<h1>Consent</h1>\n<p>Taking part is <strong>voluntary"
                                      "</strong>.<br />\n&lt;script&gt;alert(1)&lt;/script&gt; "
                                      "&lt;b&gt;no&lt;/b&gt;</p>\n"),
                       ("consent.txt", '<div class="plain"># Consent\n\nTaking part is '
                                       '**voluntary**.\n&lt;script&gt;alert(1)&lt;/script&gt; '
                                       '&lt;b&gt;no&lt;/b&gt;</div>')):
        (tmp_path / name).write_text(text)
        assert main(["study", "serve", "--dataset", str(dataset), "--db",
                     str(tmp_path / f"{name}.sqlite"), "--consent", str(tmp_path / name)]) == 0
        config = TestClient(served["app"], base_url="http://127.0.0.1").get("/api/config").json()
        assert config["consent"] == text and config["consent_html"] == html


def test_attention_checks_are_announced_when_there_are_catch_pairs(dataset, tmp_path):
    for rate, announced in ((0.0, False), (0.1, True)):
        client = prolific(dataset, tmp_path / f"{rate}.sqlite", catch_rate=rate)
        assert client.get("/api/config").json()["attention_checks"] is announced
