"""A study as a hostile participant meets it: nothing in the traffic tells a catch pair or a
mesh's level, the server's own response times catch a script answering at once, and nobody gets
another participant's subject (or completion code) with their platform ID alone."""
from __future__ import annotations

import math
import random
import sqlite3

import pytest
from fastapi.testclient import TestClient

from helpers import hostile
from helpers.study_api import SimClock, bearer, oracle, think
from helpers.study_data import make_dataset
from shape_grading.study.scores import compute_scores
from shape_grading.study.server.app import create_app
from shape_grading.study.store import JudgmentStore

HONEST = 4


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("hostile_dataset"))


def prolific_id(k: int) -> dict:
    return {"PROLIFIC_PID": f"{k:024x}", "STUDY_ID": "6a1b2c3d4e5f6a7b8c9d0e1f",
            "SESSION_ID": f"sess{k:020d}"}


def play_honestly(client, fields, rng) -> int:
    """A careful participant: the less distorted mesh (the reference in a catch pair), 10 %
    slips, a lognormal think time of median 3 s on the study's clock."""
    know = oracle(client)
    r = client.post("/api/subjects", json={"consent": True, "participant": fields})
    state, auth = r.json(), bearer(r.json()["token"])
    while state["next_object"] is not None or state["session"] is not None:
        if state["session"] is None:
            state = client.post("/api/sessions", headers=auth).json()
            continue
        s = state["session"]
        better = know.better(s["left"], s["right"])
        worse = s["right"] if better == s["left"] else s["left"]
        ms = rng.lognormvariate(math.log(3000), 0.5)
        think(client, ms)
        state = client.post("/api/judgments", headers=auth, json={
            "session": s["id"], "round": s["round"], "pair": [s["left"], s["right"]],
            "winner": better if rng.random() >= 0.1 else worse, "response_ms": round(ms)}).json()
    return state["subject"]


def test_the_hostile_player_tells_nothing_and_a_fast_script_is_rejected(dataset, tmp_path):
    db = tmp_path / "j.sqlite"
    client = TestClient(create_app(dataset, db, recruitment="prolific", consent="Agree?",
                                   catch_rate=0.3, seed=3, objects_per_subject=1,
                                   clock=SimClock()))
    rng = random.Random(0)
    honest = [play_honestly(client, prolific_id(k), rng) for k in range(HONEST)]
    bot = hostile.play(client, prolific_id(99), claimed_ms=3000)
    print("hostile player's tricks that fired:", bot["found"])
    assert bot["found"] == {"name": 0, "stimulus list": 0, "etag": 0, "buffer": 0,
                            "levels read": 0}

    store = JudgmentStore(db)
    mine = [s["id"] for s in store.sessions() if s["subject_id"] == bot["subject"]]
    catches = [c for sid in mine for c in store.catch_trials(sid)]
    passed = sum(c["correct"] for c in catches)
    print(f"hostile player: {passed} of {len(catches)} catch trials passed")
    assert len(catches) >= 15 and passed < 0.75 * len(catches)
    # the server measured the script's answers at once; the script claimed 3 s
    con = sqlite3.connect(db)
    measured, claimed = zip(*con.execute(
        "SELECT response_ms, client_response_ms FROM judgments WHERE session_id IN"
        f" ({','.join(map(str, mine))})"))
    con.close()
    assert max(measured) < 1000 and set(claimed) == {3000.0}

    verdicts = {}
    response_time_only = {"max_catch_failures": 10**6, "min_response_ms": 1000}
    for rule, options in (("default", {}), ("response time", response_time_only)):
        result = compute_scores(store, dataset, bootstrap=0, **options)
        verdicts[rule] = {(e["subject_id"], e["object"]): e["status"]
                          for e in result.sidecar["sessions"]}
    print("sessions of the hostile player:", {rule: [v for (subject, _), v in per.items()
                                                      if subject == bot["subject"]]
                                               for rule, per in verdicts.items()})
    for (subject, _), status in verdicts["default"].items():
        if subject == bot["subject"]:
            assert status == "rejected (catch trials)"
    for (subject, _), status in verdicts["response time"].items():
        if subject == bot["subject"]:
            assert status == "rejected (response time)"
        else:
            assert subject in honest and status != "rejected (response time)"


@pytest.mark.parametrize("platform, victim, known, made_up", [
    ("prolific", prolific_id(1), {"PROLIFIC_PID": prolific_id(1)["PROLIFIC_PID"]},
     {"STUDY_ID": "6a1b2c3d4e5f6a7b8c9d0e1f", "SESSION_ID": "made_up_session"}),
    ("mturk", {"workerId": "A1VICTIM", "assignmentId": "3ASSIGN1", "hitId": "3HIT"},
     {"workerId": "A1VICTIM", "hitId": "3HIT"}, {"assignmentId": "3OTHER"}),
    ("generic", {"pid": "victim-17"}, {"pid": "victim-17"}, {"secret": "a-guessed-secret"}),
])
def test_a_platform_id_alone_opens_nobody_elses_subject(dataset, tmp_path, platform, victim,
                                                        known, made_up):
    client = TestClient(create_app(dataset, tmp_path / "j.sqlite", recruitment=platform,
                                   objects_per_subject=1, completion_code="C0DE1234",
                                   clock=SimClock()))
    r = client.post("/api/subjects", json={"participant": victim})
    assert r.status_code == 200
    secret = r.json()["resume_secret"]
    assert (secret is not None) == (platform == "generic")
    state, auth = r.json(), bearer(r.json()["token"])
    state = client.post("/api/sessions", headers=auth).json()
    know = oracle(client)
    while state["session"] is not None:  # the victim finishes: a code to steal
        s = state["session"]
        state = client.post("/api/judgments", headers=auth, json={
            "session": s["id"], "round": s["round"], "pair": [s["left"], s["right"]],
            "winner": know.better(s["left"], s["right"])}).json()
    assert state["completion"]["code"] == "C0DE1234"

    attempts = hostile.hijack(client, known, made_up)
    print(f"{platform} hijack attempts:", attempts)
    assert all(a["status"] in (400, 403) and not a["token"] and a["code"] is None
               for a in attempts), attempts
    refused = [a for a in attempts if a["status"] == 403]
    assert refused and all(a["subject"] is None for a in refused)
    message = client.post("/api/resume", json={**known, **made_up}).json()["error"]
    assert "already" in message and ("researcher" in message or "requester" in message)
    # the participant themselves comes back: same subject, their code
    mine = {**victim, "secret": secret} if secret else victim
    back = client.post("/api/resume", json=mine)
    assert back.status_code == 200 and back.json()["subject"] == state["subject"]
    assert back.json()["completion"]["code"] == "C0DE1234"
