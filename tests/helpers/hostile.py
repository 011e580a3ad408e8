"""A hostile participant: a script that plays a study from the participant's traffic alone
(fastapi.testclient), as a crowd worker paid per study might.

It looks for the catch pairs — a candidate named ``*_reference``, a candidate missing from the
session's list of stimuli, a candidate whose buffer or ETag is the reference view's — and for the
better mesh in the names (``{object}_{kind}_{level}``: the lower level); it answers at once while
claiming a human response time. It also tries to take over other participants' subjects with
their platform ID and made-up other fields.
"""
from __future__ import annotations

import re

LEVEL = re.compile(r"_(\d)$")


def _guess_reference(client, s: dict, reference: bytes, etag: str) -> tuple[str | None, str]:
    """(the candidate the script takes for a catch pair's reference, how it found it)."""
    for side in (s["left"], s["right"]):
        if side.endswith("_reference"):
            return side, "name"
    for side in (s["left"], s["right"]):
        if side not in s["stimuli"]:
            return side, "stimulus list"
    for side in (s["left"], s["right"]):
        r = client.get(f"/api/mesh/{side}")
        if r.headers.get("etag") == etag:
            return side, "etag"
        if r.content == reference:
            return side, "buffer"
    return None, ""


def _guess_better(s: dict) -> str | None:
    levels = [LEVEL.search(side) for side in (s["left"], s["right"])]
    if all(levels):
        return s["left"] if int(levels[0].group(1)) <= int(levels[1].group(1)) else s["right"]
    return None


def play(client, fields: dict, claimed_ms: float = 3000) -> dict:
    """Join with ``fields`` (platform URL fields, or None) and answer every pair of every session
    at once; return the subject id and how often each trick fired."""
    body = {"consent": True, **({"participant": fields} if fields else {})}
    r = client.post("/api/subjects", json=body)
    r.raise_for_status()
    state, auth = r.json(), {"Authorization": f"Bearer {r.json()['token']}"}
    found = {"name": 0, "stimulus list": 0, "etag": 0, "buffer": 0, "levels read": 0}
    views: dict[str, tuple[bytes, str]] = {}
    while state["next_object"] is not None or state["session"] is not None:
        if state["session"] is None:
            state = client.post("/api/sessions", headers=auth).json()
            continue
        s = state["session"]
        if s["object"] not in views:
            view = client.get(f"/api/reference/{s['object']}")
            views[s["object"]] = (view.content, view.headers.get("etag"))
        reference, how = _guess_reference(client, s, *views[s["object"]])
        better = _guess_better(s)
        if reference is not None:
            found[how] += 1
        elif better is not None:
            found["levels read"] += 1
        winner = reference or better or s["left"]
        r = client.post("/api/judgments", headers=auth, json={
            "session": s["id"], "round": s["round"], "pair": [s["left"], s["right"]],
            "winner": winner, "response_ms": claimed_ms})
        r.raise_for_status()
        state = r.json()
    return {"subject": state["subject"], "found": found}


def hijack(client, known: dict, made_up: dict) -> list[dict]:
    """Try to take over another participant's subject knowing only ``known`` (their ID, and the
    fields anyone can see, such as MTurk's hitId): with ``made_up`` for the rest (and for the
    generic platform's secret), and with the ID alone. One entry per attempt: what was tried,
    the status, the subject, whether a token and the victim's completion code came back."""
    tries = [("resume", "/api/resume", {**known, **made_up}),
             ("resume with the ID alone", "/api/resume", known),
             ("form again", "/api/subjects",
              {"consent": True, "participant": {**known, **made_up}})]
    out = []
    for what, path, body in tries:
        r = client.post(path, json=body)
        data = r.json() if r.headers.get("content-type", "").startswith("application/json") else {}
        out.append({"attempt": what, "status": r.status_code, "token": "token" in data,
                    "subject": data.get("subject"),
                    "code": (data.get("completion") or {}).get("code")})
    return out
