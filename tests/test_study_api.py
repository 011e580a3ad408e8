"""The browser study's HTTP API, in process (fastapi.testclient): sessions, resume, rejections,
mesh buffers, admin export, concurrent subjects."""
from __future__ import annotations

import io
import json
import sqlite3
import threading
import zipfile

import numpy as np
import pytest
import trimesh
from fastapi.testclient import TestClient

from helpers.study_api import SimClock, bearer, oracle, think
from helpers.study_data import KINDS, level_of, make_dataset
from shape_grading.dataset.reader import Dataset
from shape_grading.errors import ShapeGradingError
from shape_grading.meshio import load_mesh
from shape_grading.study.server import meshbuf
from shape_grading.study.server.app import create_app
from shape_grading.study.store import JudgmentStore

ADMIN = "test-admin-token"


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("study_dataset"))


@pytest.fixture
def db(tmp_path):
    return tmp_path / "judgments.sqlite"


@pytest.fixture
def client(dataset, db):
    return TestClient(create_app(dataset, db, admin_token=ADMIN, clock=SimClock()))


def new_subject(client, **fields):
    r = client.post("/api/subjects", json=fields)
    assert r.status_code == 200, r.text
    token = r.json()["token"]
    r = client.post("/api/sessions", headers=bearer(token))
    assert r.status_code == 200, r.text
    return token, r.json()


def judge(client, token, state, pick=min):
    """Post the judgment for the shown pair after 800 ms; ``pick`` chooses by level (min: less
    distorted)."""
    s = state["session"]
    winner = pick(s["left"], s["right"], key=oracle(client).level)
    think(client, 800)
    return client.post("/api/judgments", headers=bearer(token), json={
        "session": s["id"], "round": s["round"], "pair": [s["left"], s["right"]],
        "winner": winner, "response_ms": 800})


def n_judgments(db):
    with sqlite3.connect(db) as con:
        return con.execute("SELECT COUNT(*) FROM judgments").fetchone()[0]


def test_full_session_of_84_judgments_then_the_next_object(client, db):
    token, state = new_subject(client, age_band="25-34", gender="woman")
    s = state["session"]
    assert (s["object"], s["round"], s["judged"], s["total"]) == ("bunny", 1, 0, 84)
    assert len(s["stimuli"]) == 28 and {s["left"], s["right"]} <= set(s["stimuli"])
    seen = []
    for k in range(84):
        s = state["session"]
        assert s["judged"] == k and s["round"] == k // 14 + 1
        seen.append((s["round"], frozenset((s["left"], s["right"]))))
        r = judge(client, token, state)
        assert r.status_code == 200, r.text
        state = r.json()
    assert len(set(seen)) == 84  # no pair shown twice within a round
    assert state["session"] is None and state["objects_done"] == 1
    assert state["next_object"] == "cup"

    store = JudgmentStore(db)
    (session,) = store.sessions()
    assert session["complete"] and session["n_judgments"] == 84 and session["render"] == "diffuse"
    assert (session["age_band"], session["gender"]) == ("25-34", "woman")
    points = store.points(session["id"])
    assert sum(points.values()) == 84 and set(points.values()) <= set(range(7))
    # the observer always preferred the lower level: on average level 1 must beat level 4
    by_level = {lv: np.mean([p for m, p in points.items() if level_of(m) == lv]) for lv in (1, 4)}
    assert by_level[1] > by_level[4]
    # response times reached the store
    assert {j["response_ms"] for j in store.judgments(session["id"])} == {800.0}

    r = client.post("/api/sessions", headers=bearer(token))
    assert r.json()["session"]["object"] == "cup"
    assert r.json()["session"]["judged"] == 0


def test_left_right_placement_is_mixed(client):
    token, state = new_subject(client)
    study = client.app.state.study
    sid = state["session"]["id"]
    t = study.store.tournament(sid)
    shown = state["session"]["left"], state["session"]["right"]  # public ids
    assert shown == tuple(study.stimuli.ids(study.shown(sid, 1, t.pending()[0])))
    assert set(shown) == set(study.stimuli.ids(t.pending()[0]))
    swaps = [study.shown(sid, 1, p) != p for p in t.pairs()]
    assert 0 < sum(swaps) < len(swaps)


def test_resume_after_reload_and_server_restart(dataset, db, client):
    token, state = new_subject(client)
    for _ in range(20):
        state = judge(client, token, state).json()
    # a reload: a fresh app on the same database, same token from localStorage
    again = TestClient(create_app(dataset, db, admin_token=ADMIN))
    resumed = again.get("/api/state", headers=bearer(token)).json()
    assert resumed["session"] == state["session"]
    assert resumed["session"]["judged"] == 20 and resumed["session"]["round"] == 2
    r = judge(again, token, resumed)
    assert r.status_code == 200 and r.json()["session"]["judged"] == 21
    # starting a session again while one is active resumes it rather than opening another
    r = again.post("/api/sessions", headers=bearer(token))
    assert r.json()["session"]["id"] == state["session"]["id"]
    assert len(JudgmentStore(db).sessions()) == 1


def post(client, token, body):
    return client.post("/api/judgments", headers=bearer(token), json=body)


def test_rejections_leave_the_database_unchanged(client, db):
    token, state = new_subject(client)
    other_token, other_state = new_subject(client)
    s = state["session"]
    study = client.app.state.study
    t = study.store.tournament(s["id"])
    current, later = (tuple(study.stimuli.ids(p)) for p in t.pending()[:2])  # public ids
    outside = next(m for m in study.stimuli.ids(t.stimuli) if m not in current)
    good = {"session": s["id"], "round": 1, "pair": [s["left"], s["right"]], "winner": s["left"]}
    cases = [
        ("a pair of this round that is not the one shown", 409,
         dict(good, pair=list(later), winner=later[0]), "not the current pair"),
        ("a pair of two meshes never paired", 409,
         dict(good, pair=[current[0], later[0]], winner=current[0]), "not a pair of round 1"),
        ("winner not in the pair", 400, dict(good, winner=outside), "not in the pair"),
        ("unknown mesh", 400, dict(good, winner="cup_nothing_9", pair=["cup_nothing_9", s["left"]]),
         "unknown mesh"),
        ("wrong round", 409, dict(good, round=2), "not the current round"),
        ("another subject's session", 404, dict(good, session=other_state["session"]["id"]),
         "not a session of this subject"),
        ("a session that does not exist", 404, dict(good, session=999), "not a session"),
    ]
    for what, status, body, words in cases:
        r = post(client, token, body)
        assert r.status_code == status, (what, r.text)
        assert words in r.json()["error"], (what, r.text)
    assert n_judgments(db) == 0

    assert post(client, token, good).status_code == 200
    r = post(client, token, good)  # the same judgment again
    assert r.status_code == 409 and "already judged" in r.json()["error"]
    assert n_judgments(db) == 1

    for headers in ({}, bearer("x" * 43), {"Authorization": "Basic abc"}, bearer("")):
        r = client.post("/api/judgments", headers=headers, json=good)
        assert r.status_code == 401 and r.json()["error"]
        assert client.get("/api/state", headers=headers).status_code == 401
    assert n_judgments(db) == 1


def test_a_judgment_sent_many_times_at_once_counts_once(client, db):
    token, state = new_subject(client)
    s = state["session"]
    body = {"session": s["id"], "round": 1, "pair": [s["left"], s["right"]], "winner": s["right"]}
    barrier = threading.Barrier(6)
    codes = []

    def send():
        barrier.wait()
        codes.append(post(client, token, body).status_code)

    threads = [threading.Thread(target=send) for _ in range(6)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert sorted(codes) == [200] + [409] * 5
    assert n_judgments(db) == 1


def test_an_answer_sent_again_with_its_position_is_stored_once(dataset, client, db):
    """The page sends an answer again when its acknowledgment was lost (a restart, the network):
    with its position the server recognises it, also after a restart and after the session's
    last answer, and stores it once."""
    token, state = new_subject(client)

    def answer(c, state):
        s = state["session"]
        return {"session": s["id"], "round": s["round"], "pair": [s["left"], s["right"]],
                "winner": s["left"], "response_ms": 700, "position": s["judged"]}

    body = answer(client, state)
    first = post(client, token, body)
    assert first.status_code == 200 and first.json()["session"]["judged"] == 1
    again = post(client, token, body)
    assert again.status_code == 200 and again.json() == first.json()
    assert n_judgments(db) == 1
    r = post(client, token, dict(answer(client, first.json()), position=5))
    assert r.status_code == 409 and "for judgment 6" in r.json()["error"]
    body = answer(client, first.json())
    assert post(client, token, body).status_code == 200
    restarted = TestClient(create_app(dataset, db, admin_token=ADMIN))
    r = post(restarted, token, body)  # its acknowledgment was lost in the restart
    assert r.status_code == 200 and r.json()["session"]["judged"] == 2 and n_judgments(db) == 2
    state = r.json()
    while True:
        body = answer(restarted, state)
        state = post(restarted, token, body).json()
        if state["session"] is None:
            break
    r = post(restarted, token, body)  # the session's last answer, sent again
    assert r.status_code == 200 and r.json() == state and n_judgments(db) == 84
    assert post(restarted, token, dict(body, position=None)).status_code == 409


def test_a_resumed_session_keeps_its_render_style(dataset, db):
    token, state = new_subject(TestClient(create_app(dataset, db, render="specular")))
    again = TestClient(create_app(dataset, db, render="diffuse"))
    resumed = again.get("/api/state", headers=bearer(token)).json()
    assert resumed["render"] == "diffuse" and resumed["session"]["render"] == "specular"


def test_finished_session_accepts_nothing(client, db):
    token, state = new_subject(client)
    for _ in range(84):
        last = state
        state = judge(client, token, state).json()
    r = judge(client, token, last)
    assert r.status_code == 409 and "complete" in r.json()["error"]
    assert n_judgments(db) == 84


@pytest.mark.parametrize("body, content_type", [
    (b"{not json", "application/json"),
    (b"", "application/json"),
    (b"[1, 2, 3]", "application/json"),
    (b'"a string"', "application/json"),
    (b"null", "application/json"),
    (b'{"session": 1}', "application/json"),                                     # missing fields
    (b'{"session": "one", "round": 1, "pair": ["a", "b"], "winner": "a"}', "application/json"),
    (b'{"session": 1, "round": 1, "pair": "ab", "winner": "a"}', "application/json"),
    (b'{"session": 1, "round": 1, "pair": ["a", "b", "c"], "winner": "a"}', "application/json"),
    (b'{"session": 1, "round": 1, "pair": [1, 2], "winner": 3}', "application/json"),
    (b'{"session": 99999999999999999999999999, "round": 1, "pair": ["a", "b"], "winner": "a"}',
     "application/json"),                                                        # huge integer
    (b'{"session": 1, "round": 1e308, "pair": ["a", "b"], "winner": "a"}', "application/json"),
    (b'{"session": 1, "round": 1, "pair": ["a", "b"], "winner": "a", "response_ms": -5}',
     "application/json"),
    (b'{"session": 1, "round": 1, "pair": ["a", "b"], "winner": "a", "response_ms": 1e400}',
     "application/json"),
    (b'{"session": 1, "round": 1, "pair": ["a", "b"], "winner": "a", "extra": 1}',
     "application/json"),
    (json.dumps({"session": 1, "round": 1, "pair": ["a" * 5000, "b"], "winner": "a"}).encode(),
     "application/json"),                                                        # long name
    (b"session=1&round=1", "application/x-www-form-urlencoded"),
])
def test_malformed_judgments_get_4xx_with_a_message(client, db, body, content_type):
    token, _ = new_subject(client)
    r = client.post("/api/judgments", content=body,
                    headers={**bearer(token), "Content-Type": content_type})
    assert 400 <= r.status_code < 500, r.text
    assert isinstance(r.json()["error"], str) and r.json()["error"]
    if body.startswith(b"{not"):
        assert r.json()["error"].startswith("request body is not valid JSON")
    assert n_judgments(db) == 0


def test_malformed_subjects_and_oversized_bodies(client, db):
    for body in ({"gender": "robot"}, {"age_band": 17}, {"name": "x"}):
        r = client.post("/api/subjects", json=body)
        assert r.status_code == 422 and r.json()["error"]
    r = client.post("/api/subjects", content=b"{" + b" " * 20000 + b"}",
                    headers={"Content-Type": "application/json"})
    assert r.status_code == 413 and "larger than" in r.json()["error"]
    assert JudgmentStore(db).subjects() == []


@pytest.mark.parametrize("url", [
    "/api/mesh/..%2F..%2Fetc%2Fpasswd",
    "/api/mesh/../../etc/passwd",
    "/api/mesh/%2Fetc%2Fpasswd",
    "/api/mesh/..%2Fdataset.json",
    "/api/mesh/cup_impulse_9",
    "/api/mesh/reference%2Fcup",
    "/api/reference/..%2Freference%2Fcup",
    "/api/reference/cup.ply",
    "/api/reference/cup_impulse_1",
    "/static/..%2F..%2Fapp.py",
    "/static/../app.py",
])
def test_mesh_urls_cannot_escape_the_dataset(client, url):
    r = client.get(url)
    assert r.status_code == 404, (url, r.status_code, r.content[:80])
    assert b"root:" not in r.content and b"shape-grading-dataset" not in r.content


def test_mesh_buffers_are_framed_by_the_reference_and_cached(client, dataset):
    ds = Dataset(dataset)
    mesh_url = {m: f"/api/mesh/{client.app.state.study.stimuli.id(m)}"
                for m in ("bunny_whiteNoise_2", "bunny_whiteNoise_3")}
    centre, scale = meshbuf.framing(ds.reference("bunny"))
    for url, path in (("/api/reference/bunny", ds.reference_path("bunny")),
                      (mesh_url["bunny_whiteNoise_3"], dataset / "distorted/bunny_whiteNoise_3.ply")):
        r = client.get(url)
        assert r.status_code == 200 and r.headers["content-type"] == "application/octet-stream"
        positions, faces, c, s = meshbuf.decode(r.content)
        mesh = load_mesh(path)
        np.testing.assert_allclose(positions, (mesh.vertices - centre) / scale, atol=1e-6)
        np.testing.assert_array_equal(faces, mesh.faces)
        np.testing.assert_allclose(c, centre, rtol=1e-6)
        assert s == pytest.approx(scale, rel=1e-6)
        assert faces.dtype == np.dtype("<u2") and len(r.content) % 4 == 0
        etag = r.headers["etag"]
        again = client.get(url, headers={"If-None-Match": etag})
        assert again.status_code == 304 and again.content == b""
    # the reference fits the unit sphere exactly; a different mesh has a different tag
    ref = meshbuf.decode(client.get("/api/reference/bunny").content)[0]
    assert np.linalg.norm(ref, axis=1).max() == pytest.approx(1.0, abs=1e-6)
    assert client.get(mesh_url["bunny_whiteNoise_2"]).headers["etag"] != etag


def test_meshes_go_by_opaque_ids_of_their_judgment_file(dataset, client, db, tmp_path):
    """Neither the state nor a URL names a mesh's kind or level; the ids stay with the file."""
    token, state = new_subject(client)
    text = json.dumps(client.get("/api/state", headers=bearer(token)).json())
    assert not any(kind in text for kind in KINDS)
    names = [m.name for m in Dataset(dataset).meshes_of("bunny")]
    assert sorted(state["session"]["stimuli"]) == state["session"]["stimuli"]
    assert client.get("/api/mesh/bunny_whiteNoise_3").status_code == 404
    ids = client.app.state.study.stimuli.ids(names)
    assert len(set(ids)) == len(ids) and all(len(i) == 12 for i in ids)
    restarted = TestClient(create_app(dataset, db))
    assert restarted.app.state.study.stimuli.ids(names) == ids
    other = TestClient(create_app(dataset, tmp_path / "other.sqlite"))
    assert not set(other.app.state.study.stimuli.ids(names)) & set(ids)
    with sqlite3.connect(db) as con:
        stored = dict(con.execute("SELECT name, public_id FROM stimulus_ids"
                                  " WHERE role = 'distorted'"))
    assert [stored[m] for m in names] == ids


def test_meshbuf_uses_uint32_indices_for_large_meshes():
    mesh = trimesh.creation.icosphere(subdivisions=7)  # 163842 vertices
    data = meshbuf.encode(mesh, *meshbuf.framing(mesh))
    positions, faces, _, _ = meshbuf.decode(data)
    assert faces.dtype == np.dtype("<u4") and len(positions) == len(mesh.vertices) > 65536
    np.testing.assert_array_equal(faces, mesh.faces)
    with pytest.raises(ValueError):
        meshbuf.decode(data[:-4])


def test_admin_export_needs_the_token(client, db):
    token, state = new_subject(client, gender="man")
    r = client.get("/api/admin/export", headers=bearer(ADMIN))
    assert r.status_code == 409 and "no complete sessions" in r.json()["error"]
    for _ in range(84):
        state = judge(client, token, state).json()
    for headers in ({}, bearer("wrong"), {"Authorization": ADMIN}):
        for url in ("/api/admin/export", "/api/admin/sessions"):
            r = client.get(url, headers=headers)
            assert r.status_code == 401 and r.json()["error"]
    r = client.get("/api/admin/export", headers=bearer(ADMIN))
    assert r.status_code == 200 and r.headers["content-type"] == "application/zip"
    archive = zipfile.ZipFile(io.BytesIO(r.content))
    (name,) = [n for n in archive.namelist() if n.startswith("subjects/")]
    assert name.startswith("subjects/bunny_Diff_subject1_") and name.endswith("_man_f28_s84_T.json")
    points = json.loads(archive.read(name))
    store = JudgmentStore(db)
    session = store.sessions()[0]
    assert points == {m.removeprefix("bunny_"): p for m, p in store.points(session["id"]).items()}
    assert sorted(n for n in archive.namelist() if n.startswith("human/")) == [
        "human/human_scores.csv", "human/human_scores.json", "human/user_study_stats.json"]
    stats = json.loads(archive.read("human/user_study_stats.json"))
    assert stats == {"bunny": {"miu": {k: float(p) for k, p in points.items()}}}  # one session
    sidecar = json.loads(archive.read("human/human_scores.json"))
    assert sidecar["observers"] == "human" and sidecar["n_subjects"] == 1
    assert client.get("/api/admin/export", headers=bearer(ADMIN)).content == r.content
    listing = client.get("/api/admin/sessions", headers=bearer(ADMIN)).json()["sessions"]
    assert [(x["object"], x["n_judgments"]) for x in listing] == [("bunny", 84)]


def test_concurrent_subjects_on_one_database(dataset, db):
    app = create_app(dataset, db, render="specular", admin_token=ADMIN)
    results, errors = {}, []

    def subject(k):
        try:
            c = TestClient(app)
            token, state = new_subject(c)
            pick = min if k % 2 else max
            for _ in range(84):
                r = judge(c, token, state, pick)
                assert r.status_code == 200, r.text
                state = r.json()
            results[k] = state
        except Exception as exc:  # reported below, in the main thread
            errors.append(exc)

    threads = [threading.Thread(target=subject, args=(k,)) for k in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert not errors, errors
    store = JudgmentStore(db)
    sessions = store.sessions()
    assert len(sessions) == 4 and all(s["complete"] and s["n_judgments"] == 84 for s in sessions)
    assert {s["render"] for s in sessions} == {"specular"}
    # subjects alternate objects (rotation by subject id), and each kept its own preference
    assert sorted(s["object"] for s in sessions) == ["bunny", "bunny", "cup", "cup"]
    for s in sessions:
        pts = store.points(s["id"])
        mean = {lv: np.mean([p for m, p in pts.items() if level_of(m) == lv]) for lv in (1, 4)}
        assert sum(pts.values()) == 84 and mean[1] != mean[4]
    assert n_judgments(db) == 4 * 84


def test_objects_and_render_are_checked(dataset, db):
    app = create_app(dataset, db, objects=["bunny"], render="mid")
    c = TestClient(app)
    assert c.get("/api/config").json()["objects"] == ["bunny"]
    token, state = new_subject(c)
    assert state["session"]["object"] == "bunny" and state["render"] == "mid"
    for bad in ({"objects": ["teapot"]}, {"render": "glossy"}, {"objects": ["cup", "cup"]}):
        with pytest.raises(ShapeGradingError, match="teapot|render|twice"):
            create_app(dataset, db, **bad)


def test_page_and_static_files_are_served(client):
    page = client.get("/")
    assert page.status_code == 200 and "view-reference" in page.text
    for name in ("study.js", "viewer.js", "study.css"):
        r = client.get(f"/static/{name}")
        assert r.status_code == 200 and len(r.content) > 500
    assert "cdn" not in page.text.lower() and "https://" not in page.text
    assert page.headers["content-security-policy"].startswith("default-src 'self'")


def test_cli_rejects_unknown_objects(dataset, db, capsys):
    from shape_grading.cli import main as cli_main

    code = cli_main(["study", "serve", "--dataset", str(dataset), "--db", str(db),
                     "--objects", "cup,teapot"])
    assert code == 2
    assert "unknown object 'teapot'" in capsys.readouterr().err


@pytest.mark.parametrize("host, foreign_host_status", [("127.0.0.1", 400), ("0.0.0.0", 200)])
def test_a_loopback_study_answers_only_to_loopback_host_names(dataset, db, monkeypatch, capsys,
                                                              host, foreign_host_status):
    """DNS rebinding: a page served from evil.example that resolves to 127.0.0.1 sends
    'Host: evil.example'; a study bound to loopback refuses it."""
    import uvicorn

    from shape_grading.study.serve import serve

    served = {}
    monkeypatch.setattr(uvicorn, "run", lambda app, **kwargs: served.update(app=app))
    serve(dataset, db, host=host, port=8123)
    app = served["app"]
    assert TestClient(app, base_url="http://127.0.0.1:8123").get("/").status_code == 200
    assert TestClient(app, base_url="http://localhost:8123").get("/").status_code == 200
    assert TestClient(app, base_url="http://evil.example:8123").get("/").status_code == foreign_host_status


def test_a_study_served_with_the_asap_design_plays_asap_sessions(dataset, db):
    client = TestClient(create_app(dataset, db, admin_token=ADMIN, design="asap"))
    assert client.get("/api/config").json()["design"] == "asap"
    token, state = new_subject(client)
    assert state["session"]["total"] == 84
    first_round = []
    for k in range(84):
        if state["session"]["round"] == 1:
            first_round.append(frozenset((state["session"]["left"], state["session"]["right"])))
        r = judge(client, token, state)
        assert r.status_code == 200, r.text
        state = r.json()
    assert state["objects_done"] == 1
    assert len(first_round) == 27 == len(set(first_round))  # a spanning tree of the 28 meshes
    (session,) = JudgmentStore(db).sessions()
    assert session["design"] == "asap" and session["complete"]
    with pytest.raises(ShapeGradingError, match="unknown design"):
        create_app(dataset, db, design="elo")
