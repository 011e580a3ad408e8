"""The browser study's web application (FastAPI): page, mesh buffers, session API, admin export.

A subject is a browser: ``POST /api/subjects`` creates a subject in the judgment store and returns
an unguessable token (``secrets.token_urlsafe(32)``) that the page keeps in ``localStorage`` and
sends as ``Authorization: Bearer <token>``. Only the token's SHA-256 is stored, in the table
``study_tokens(token_sha256 TEXT PRIMARY KEY, subject_id INTEGER NOT NULL, created TEXT NOT NULL)``
of the same SQLite file (the judgment store has no token table of its own).

A subject grades the study's objects one session at a time, in the study's object list rotated
by the subject id (so objects are covered evenly), the first ``objects_per_subject`` of it; a
session is one Swiss tournament over the object's distorted meshes (docs/tournament.md). The
server shows the first pending pair of the current round (or a catch pair, see
:meth:`Study.catch_pair`) and accepts a judgment only for that pair; left/right placement is a
deterministic coin flip per (session, round, pair). Writes go through one group commit
(:mod:`shape_grading.study.groupcommit`): a judgment is answered only once it is on disk.

With a recruiting platform (:mod:`shape_grading.study.recruitment`) the page sends the
platform's URL fields; ``POST /api/resume`` gives a returning participant a token of their own
subject, ``POST /api/subjects`` creates one (after consent, when the study asks for it).

Errors: every bad request gets a 4xx JSON ``{"error": message}``; a judgment the tournament refuses
is 409, a malformed one 400/422, an unknown token 401, an unknown mesh 404, a body over 16 KiB 413
(counted as it arrives, so a chunked body is refused before more than 16 KiB of it is read).
"""
from __future__ import annotations

import datetime as _dt
import functools
import hashlib
import hmac
import html
import math
import secrets
import sqlite3
import statistics
import threading
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Annotated, Literal, Optional

from fastapi import FastAPI, Header, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, ConfigDict, Field
from starlette.exceptions import HTTPException
from starlette.middleware.trustedhost import TrustedHostMiddleware

from ..dataset.reader import Dataset
from ..errors import ShapeGradingError
from ..fileio import OutputError
from ..meshio import load_mesh
from .groupcommit import GroupCommit, WriteFailed
from .store import RENDERS, JudgmentStore
from . import designs
from .tournament import SwissTournament, TournamentError
from . import export, meshbuf
from . import recruitment as recruit

# package data of shape_grading.study, found through the package (an installed wheel or a checkout)
STATIC = Path(str(resources.files(__package__).joinpath("static")))
ROUNDS = 6
MAX_BODY_BYTES = 16 * 1024
AGE_BANDS = ("under 18", "18-24", "25-34", "35-44", "45-54", "55-64", "65 or over")
GENDERS = ("man", "woman", "others")  # as in the published result file names
# the page loads nothing from elsewhere and is not to be framed
SECURITY_HEADERS = {"Content-Security-Policy": "default-src 'self'; frame-ancestors 'none'",
                    "X-Content-Type-Options": "nosniff", "Referrer-Policy": "no-referrer"}
MeshName = Annotated[str, Field(min_length=1, max_length=200)]
# catch pairs: the reference against a level-4 mesh of one of these kinds (plainly different)
CATCH_KINDS = ("unproportionalScaling", "poissonReconNoise", "smoothness")
REFERENCE_CANDIDATE = "reference"   # a catch pair names the reference "{object}_reference"
PROGRESS_RECENT = 1000              # the admin page's median response is over the last 1000


class SubjectIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    age_band: Optional[Literal[AGE_BANDS]] = None  # type: ignore[valid-type]
    gender: Optional[Literal[GENDERS]] = None  # type: ignore[valid-type]
    consent: Optional[bool] = None           # required (true) when the study has a consent text
    participant: Optional[dict[str, Annotated[str, Field(max_length=1000)]]] = None  # URL fields


class JudgmentIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    session: int = Field(ge=1, le=2**62)
    round: int = Field(ge=1, le=1000)
    pair: tuple[MeshName, MeshName]
    winner: MeshName
    response_ms: Optional[float] = Field(default=None, ge=0, le=86_400_000)


def _error(status: int, message: str) -> JSONResponse:
    return JSONResponse({"error": message}, status_code=status)


def _validation_message(exc: RequestValidationError) -> str:
    parts = []
    for e in exc.errors():
        if e.get("type") == "json_invalid":
            parts.append(f"request body is not valid JSON ({e.get('ctx', {}).get('error', '?')})")
            continue
        where = ".".join(str(x) for x in e.get("loc", ()) if x != "body") or "body"
        parts.append(f"{where}: {e.get('msg', 'invalid')}")
    return "; ".join(parts) or "invalid request"


class BodyLimit:
    """Pure ASGI middleware: a request body over ``max_bytes`` gets 413 before more is read.

    A Content-Length over the limit is refused at once; otherwise the body is read as it arrives
    (chunked or not) and the request refused as soon as the bytes received pass the limit, so a
    100 MB chunked body costs at most one chunk beyond the limit. An accepted body (at most
    ``max_bytes``, kept in memory) is replayed to the app. The 413 closes the connection, so the
    server does not drain the rest.
    """

    def __init__(self, app, max_bytes: int = MAX_BODY_BYTES):
        self.app, self.max_bytes = app, max_bytes

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        length = dict(scope["headers"]).get(b"content-length")
        if length is not None and (not length.isdigit() or int(length) > self.max_bytes):
            return await self._refuse(scope, receive, send)
        body, more = bytearray(), True
        while more:
            message = await receive()
            if message["type"] != "http.request":  # the client went away
                return None
            body += message.get("body", b"")
            if len(body) > self.max_bytes:
                return await self._refuse(scope, receive, send)
            more = message.get("more_body", False)
        replayed = False

        async def replay():
            nonlocal replayed
            if replayed:
                return await receive()
            replayed = True
            return {"type": "http.request", "body": bytes(body), "more_body": False}

        return await self.app(scope, replay, send)

    async def _refuse(self, scope, receive, send):
        response = _error(413, f"request body larger than {self.max_bytes} bytes")
        response.headers.update({"Connection": "close", **SECURITY_HEADERS})
        await response(scope, receive, send)


class SecurityHeaders:
    """Pure ASGI middleware adding SECURITY_HEADERS to every response (cheaper per request than
    Starlette's BaseHTTPMiddleware)."""

    _headers = [(k.lower().encode(), v.encode()) for k, v in SECURITY_HEADERS.items()]

    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)

        async def with_headers(message):
            if message["type"] == "http.response.start":
                names = {k for k, _ in self._headers}
                message["headers"] = [h for h in message.get("headers", []) if h[0] not in names]
                message["headers"] += self._headers
            await send(message)

        return await self.app(scope, receive, with_headers)


class TokenTable:
    """Subject tokens, stored as SHA-256 digests in ``study_tokens`` of the judgment file; lookups
    are cached in memory (a token never changes hands)."""

    def __init__(self, store: JudgmentStore):
        self.store = store
        with store._write() as con:
            con.execute("CREATE TABLE IF NOT EXISTS study_tokens (token_sha256 TEXT PRIMARY KEY,"
                        " subject_id INTEGER NOT NULL REFERENCES subjects(id),"
                        " created TEXT NOT NULL)")
        self._known: dict[str, int] = {}

    @staticmethod
    def _digest(token: str) -> str:
        return hashlib.sha256(token.encode("utf-8")).hexdigest()

    @classmethod
    def insert(cls, con: sqlite3.Connection, subject_id: int) -> str:
        """A new token of ``subject_id``, inserted inside the caller's transaction."""
        token = secrets.token_urlsafe(32)
        now = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="milliseconds")
        con.execute("INSERT INTO study_tokens VALUES (?, ?, ?)",
                    (cls._digest(token), subject_id, now))
        return token

    def subject(self, token: str) -> int | None:
        digest = self._digest(token)
        subject = self._known.get(digest)
        if subject is None:
            row = self.store._con().execute(
                "SELECT subject_id FROM study_tokens WHERE token_sha256 = ?", (digest,)).fetchone()
            if row is None:
                return None
            subject = self._known[digest] = int(row[0])
        return subject


@dataclass
class SubjectState:
    """What the server keeps in memory about one subject (rebuilt from the database on demand)."""

    completion_code: str | None
    sessions: list[dict]                                        # id, object, render, complete
    tournaments: dict[int, SwissTournament] = field(default_factory=dict)   # active sessions
    catches: dict[int, dict[int, bool]] = field(default_factory=dict)       # position -> correct
    starting: bool = False                                      # a session is being started


class Study:
    """Everything the routes share: dataset, store, tokens, objects, render style, recruitment.

    The server keeps each subject's sessions, active tournaments and catch trials in memory
    (loaded from the database at the subject's first request) and writes through one
    :class:`GroupCommit`; one server process per judgment file. ``lock`` makes "is this the
    shown pair?" + the in-memory update atomic; it is never held while waiting for a commit.
    """

    def __init__(self, dataset_dir, db_path, objects=None, render="diffuse", *,
                 recruitment: str | None = None, consent: str | None = None,
                 completion_code: str | None = None, completion_url: str | None = None,
                 catch_rate: float = 0.0, catch_kinds=CATCH_KINDS,
                 objects_per_subject: int | None = None, target_sessions: int | None = None,
                 seed: int | None = None, design: str = designs.DEFAULT):
        designs.get(design)  # an unknown design is refused at start-up
        self.design = design
        self.dataset = Dataset(dataset_dir)
        if render not in RENDERS:
            raise ShapeGradingError(f"render must be one of {', '.join(RENDERS)}, got {render!r}")
        self.render = render
        self.objects = list(objects) if objects else list(self.dataset.objects)
        if len(set(self.objects)) != len(self.objects):
            raise ShapeGradingError(f"objects listed twice: {', '.join(self.objects)}")
        for obj in self.objects:
            if obj not in self.dataset.objects:
                raise ShapeGradingError(f"{self.dataset.root}: unknown object {obj!r} "
                                        f"(objects: {', '.join(self.dataset.objects)})")
            if len(self.dataset.meshes_of(obj)) < 2:
                raise ShapeGradingError(f"{self.dataset.root}: object {obj!r} has fewer than "
                                        "2 distorted meshes; nothing to compare")
        if recruitment is not None and recruitment not in recruit.PLATFORMS:
            raise ShapeGradingError(f"--recruitment must be one of "
                                    f"{', '.join(recruit.PLATFORMS)}, got {recruitment!r}")
        if not (math.isfinite(catch_rate) and 0 <= catch_rate < 1):
            raise ShapeGradingError(f"--catch-rate must be in [0, 1), got {catch_rate}")
        if objects_per_subject is not None and objects_per_subject < 1:
            raise ShapeGradingError(f"--objects-per-subject must be at least 1, "
                                    f"got {objects_per_subject}")
        if target_sessions is not None and target_sessions < 1:
            raise ShapeGradingError(f"--target-sessions must be at least 1, got {target_sessions}")
        if completion_code is not None:
            recruit.check_completion_code(completion_code)
        self.recruitment, self.consent = recruitment, consent
        self.completion_code = completion_code
        self.completion_url = (recruit.check_completion_url(completion_url)
                               if completion_url else None)
        self.catch_rate = float(catch_rate)
        self.per_subject = min(objects_per_subject or len(self.objects), len(self.objects))
        self.target_sessions = target_sessions
        self.seed = seed  # None: session seeds from ``secrets``; else derived (simulations, tests)
        self.catch_meshes = {}
        if self.catch_rate > 0:
            for obj in self.objects:
                strong = [m.name for m in self.dataset.meshes_of(obj)
                          if m.kind in catch_kinds and m.level == 4]
                if not strong:
                    raise ShapeGradingError(f"{self.dataset.root}: object {obj!r} has no level-4 "
                                            f"mesh of the catch kinds ({', '.join(catch_kinds)})")
                self.catch_meshes[obj] = strong
        self.store = JudgmentStore(db_path)
        self.tokens = TokenTable(self.store)
        self.writer = GroupCommit(self.store)
        self.lock = threading.Lock()
        self._cache: dict[int, SubjectState] = {}
        self._epoch = self.writer.epoch
        index = self.dataset.root / "dataset.json"
        self.dataset_sha = hashlib.sha256(index.read_bytes()).hexdigest()
        self.distorted = {m.name: m for m in self.dataset.meshes}
        self.references = {reference_name(obj): obj for obj in self.dataset.objects}
        self.framing = functools.lru_cache(maxsize=None)(self._framing)
        self.buffer = functools.lru_cache(maxsize=64)(self._buffer)

    # ---- meshes ------------------------------------------------------------------------------
    def _framing(self, obj: str):
        return meshbuf.framing(self.dataset.reference(obj))

    def _buffer(self, kind: str, name: str) -> bytes:
        """Encoded mesh of a distorted mesh (kind "mesh") or a reference (kind "reference")."""
        if kind == "reference":
            obj, path = name, self.dataset.reference_path(name)
        else:
            rec = self.distorted[name]
            obj, path = rec.object, rec.path
        centre, scale = self.framing(obj)
        return meshbuf.encode(load_mesh(path), centre, scale)

    def etag(self, kind: str, name: str) -> str:
        key = f"{meshbuf.VERSION}:{self.dataset_sha}:{kind}:{name}".encode()
        return '"' + hashlib.sha256(key).hexdigest()[:32] + '"'

    # ---- the in-memory subject state ---------------------------------------------------------
    def _subject(self, subject_id: int) -> SubjectState:
        """The subject's state (call with ``lock`` held); dropped when a write failed."""
        if self._epoch != self.writer.epoch:
            self._cache.clear()
            self._epoch = self.writer.epoch
        sub = self._cache.get(subject_id)
        if sub is None:
            row = self.store.subject(subject_id)
            sessions = [{k: s[k] for k in ("id", "object", "render", "complete")}
                        for s in self.store.sessions(subject_id=subject_id)
                        if s["object"] in self.objects]
            sub = SubjectState(row["completion_code"], sessions)
            for s in sessions:
                if not s["complete"]:
                    sub.tournaments[s["id"]] = self.store.tournament(s["id"])
                    sub.catches[s["id"]] = {c["position"]: c["correct"]
                                            for c in self.store.catch_trials(s["id"])}
            self._cache[subject_id] = sub
        return sub

    # ---- subjects and sessions ---------------------------------------------------------------
    def order_for(self, subject_id: int) -> list[str]:
        """The subject's objects: the study's list rotated by the subject id, the first
        ``per_subject`` of it."""
        k = (subject_id - 1) % len(self.objects)
        return (self.objects[k:] + self.objects[:k])[:self.per_subject]

    @staticmethod
    def active_session(mine: list[dict]) -> dict | None:
        active = [s for s in mine if not s["complete"]]
        return active[-1] if active else None

    def next_object(self, subject_id: int, mine: list[dict]) -> str | None:
        done = {s["object"] for s in mine if s["complete"]}
        return next((o for o in self.order_for(subject_id) if o not in done), None)

    async def add_subject(self, body: "SubjectIn") -> tuple[int, str, bool]:
        """A new subject (or, for a known platform participant, theirs); (id, token, resumed)."""
        if self.consent is not None and body.consent is not True:
            raise HTTPException(400, "the consent text must be accepted before the study starts")
        now = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="milliseconds")
        code = self.completion_code or recruit.new_completion_code()
        platform = key = fields = None
        if self.recruitment is not None:
            platform, fields = self.recruitment, self.participant(body.participant or {})
            key = self.store.participant_key(platform, recruit.participant_id(platform, fields))

        def write(con):
            if key is not None:
                row = con.execute("SELECT subject_id FROM participants WHERE platform = ? AND"
                                  " participant_key = ?", (platform, key)).fetchone()
                if row is not None:  # came back (or sent the form twice): their own subject
                    return int(row[0]), TokenTable.insert(con, int(row[0])), True
            subject = JudgmentStore.insert_subject(
                con, label=None if key is None else JudgmentStore.participant_label(platform, key),
                age_band=body.age_band, gender=body.gender,
                consent_at=now if self.consent is not None else None, completion_code=code)
            if key is not None:
                JudgmentStore.insert_participant(con, subject, platform, key, fields)
            return subject, TokenTable.insert(con, subject), False

        return await self.writer.run(write)

    def participant(self, query) -> dict[str, str]:
        try:
            return recruit.participant_fields(self.recruitment, query)
        except recruit.ParticipantError as exc:
            raise HTTPException(400, str(exc)) from None

    async def resume(self, query) -> tuple[int, str] | None:
        """A new token for a known platform participant; None when the ID is new here."""
        fields = self.participant(query)
        key = self.store.participant_key(self.recruitment,
                                         recruit.participant_id(self.recruitment, fields))
        subject = self.store.participant_subject(self.recruitment, key)
        if subject is None:
            return None
        return subject, await self.writer.run(lambda con: TokenTable.insert(con, subject))

    async def start_next(self, subject_id: int) -> None:
        """Start the next object's session unless one is active; 409 when all are done."""
        with self.lock:
            sub, epoch = self._subject(subject_id), self._epoch
            if self.active_session(sub.sessions) is not None:
                return
            if sub.starting:
                raise HTTPException(409, "the next object is already being started")
            obj = self.next_object(subject_id, sub.sessions)
            if obj is None:
                raise HTTPException(409, "every object of this study is already graded")
            stimuli = [m.name for m in self.dataset.meshes_of(obj)]
            seed = self.session_seed(subject_id, obj)
            sub.starting = True
        try:
            sid = await self.writer.run(lambda con: JudgmentStore.insert_session(
                con, subject_id, obj, stimuli, seed, render=self.render, rounds=ROUNDS,
                design=self.design), epoch)
        finally:
            sub.starting = False
        with self.lock:
            if self._epoch == epoch and self._cache.get(subject_id) is sub:
                sub.sessions.append({"id": sid, "object": obj, "render": self.render,
                                     "complete": False})
                sub.tournaments[sid] = designs.get(self.design).Session(stimuli, rounds=ROUNDS,
                                                                        seed=seed)
                sub.catches[sid] = {}

    def session_seed(self, subject_id: int, obj: str) -> int:
        """The tournament seed of a new session (it also places the catch pairs)."""
        if self.seed is None:
            return secrets.randbelow(2**31)
        digest = hashlib.sha256(f"{self.seed}:{subject_id}:{obj}".encode()).digest()
        return int.from_bytes(digest[:4], "big") & 0x7FFFFFFF

    @staticmethod
    def shown(session_id: int, rnd: int, pair: tuple[str, str]) -> tuple[str, str]:
        """(left, right): the pair in a per-(session, round, pair) deterministic random order."""
        coin = hashlib.sha256(f"{session_id}:{rnd}:{pair[0]}:{pair[1]}".encode()).digest()[0] & 1
        return (pair[1], pair[0]) if coin else pair

    def catch_pair(self, session_id: int, obj: str, t: SwissTournament,
                   done: dict[int, bool]) -> tuple[str, str] | None:
        """(left, right) of the catch pair due before the session's next judgment, else None.

        Before each judgment position a catch trial is due with probability ``catch_rate``, drawn
        from a hash of the session's seed, id and position (so a reload shows the same one); its
        mesh is one of the object's level-4 meshes of a catch kind.
        """
        position = len(t.history)
        if self.catch_rate <= 0 or t.complete or position in done:
            return None
        digest = hashlib.sha256(f"catch:{t.seed}:{session_id}:{position}".encode()).digest()
        if int.from_bytes(digest[:8], "big") >= self.catch_rate * 2**64:
            return None
        strong = self.catch_meshes[obj]
        mesh = strong[digest[8] % len(strong)]
        ref = reference_name(obj)
        return (ref, mesh) if digest[9] & 1 else (mesh, ref)

    def state(self, subject_id: int) -> dict:
        with self.lock:
            return self._state(subject_id)

    def _state(self, subject_id: int) -> dict:
        sub = self._subject(subject_id)
        mine = sub.sessions
        out = {"subject": subject_id, "render": self.render, "objects_total": self.per_subject,
               "objects_done": sum(1 for s in mine if s["complete"]),
               "next_object": self.next_object(subject_id, mine), "session": None,
               "completion": None}
        active = self.active_session(mine)
        if active is not None:
            t = sub.tournaments[active["id"]]
            per_round = len(t.stimuli) // 2
            catch = self.catch_pair(active["id"], active["object"], t, sub.catches[active["id"]])
            left, right = catch or self.shown(active["id"], t.round, t.pending()[0])
            out["session"] = {
                "id": active["id"], "object": active["object"], "render": active["render"],
                "round": t.round,
                "rounds": t.rounds, "judged": len(t.history),
                "total": t.rounds * per_round, "stimuli": list(t.stimuli),
                "left": left, "right": right,
            }
        elif out["next_object"] is None:
            code = sub.completion_code or self.completion_code
            out["completion"] = {"code": code, "url": recruit.completion_link(
                self.completion_url, code) if self.completion_url and code else None}
        return out

    async def judge(self, subject_id: int, j: "JudgmentIn") -> dict:
        with self.lock:
            sub, epoch = self._subject(subject_id), self._epoch
            active = self.active_session(sub.sessions)
            if j.session not in {s["id"] for s in sub.sessions}:
                raise HTTPException(404, f"session {j.session} is not a session of this subject")
            if active is None or active["id"] != j.session:
                raise HTTPException(409, f"session {j.session} is complete; no more judgments")
            t = sub.tournaments[j.session]
            catch = self.catch_pair(j.session, active["object"], t, sub.catches[j.session])
            known = set(t.points) | set(catch or ())
            for name in (*j.pair, j.winner):
                if name not in known:
                    raise HTTPException(400, f"unknown mesh {name!r}: not a stimulus of "
                                             f"session {j.session}")
            if j.winner not in j.pair:
                raise HTTPException(400, f"winner {j.winner!r} is not in the pair {list(j.pair)}")
            if j.round != t.round:
                raise HTTPException(409, f"round {j.round} is not the current round ({t.round})")
            current = catch or t.pending()[0]
            if set(j.pair) != set(current):
                if catch is not None or any(set(j.pair) == set(p) for p in t.pending()):
                    why = "not the current pair"
                elif any(set(j.pair) == set(p) for p in t.pairs()):
                    why = "already judged"
                else:
                    why = f"not a pair of round {t.round}"
                raise HTTPException(409, f"pair {list(j.pair)} is {why}")
            position, sid, ms = len(t.history), j.session, j.response_ms
            if catch is not None:
                ref = reference_name(active["object"])
                mesh = catch[1] if catch[0] == ref else catch[0]
                correct = j.winner == ref
                sub.catches[sid][position] = correct
                write = functools.partial(JudgmentStore.insert_catch, session_id=sid,
                                          position=position, mesh=mesh,
                                          reference_left=catch[0] == ref, winner=j.winner,
                                          correct=correct, response_ms=ms)
            else:
                rnd = t.round
                t.record(current, j.winner)
                if t.complete:
                    active["complete"] = True
                    del sub.tournaments[sid], sub.catches[sid]
                write = functools.partial(JudgmentStore.insert_judgment, session_id=sid, rnd=rnd,
                                          position=position, pair=current, winner=j.winner,
                                          response_ms=ms, completes=t.complete)
        try:
            await self.writer.run(lambda con: write(con), epoch)
        except WriteFailed as exc:
            raise HTTPException(503, str(exc)) from None
        return self.state(subject_id)

    # ---- the operator's view ----------------------------------------------------------------
    def progress(self) -> dict:
        """Live figures for the admin page (read from the database; see docs/running-a-study.md)."""
        con = self.store._con()
        marks = ",".join("?" * len(self.objects))
        started = con.execute(
            "SELECT COUNT(DISTINCT s.subject_id) FROM sessions s JOIN subjects u ON"
            f" u.id = s.subject_id WHERE u.simulated = 0 AND s.object IN ({marks})",
            self.objects).fetchone()[0]
        finished = con.execute(
            "SELECT COUNT(*) FROM (SELECT s.subject_id FROM sessions s JOIN subjects u ON"
            f" u.id = s.subject_id WHERE u.simulated = 0 AND s.object IN ({marks}) AND"
            " s.status = 'complete' GROUP BY s.subject_id HAVING COUNT(*) >= ?)",
            (*self.objects, self.per_subject)).fetchone()[0]
        per_object = {o: {"object": o, "complete": 0, "active": 0, "target": self.target_sessions}
                      for o in self.objects}
        for obj, status, n in con.execute(
                "SELECT s.object, s.status, COUNT(*) FROM sessions s JOIN subjects u ON"
                f" u.id = s.subject_id WHERE u.simulated = 0 AND s.object IN ({marks})"
                " GROUP BY s.object, s.status", self.objects):
            key = "active" if status == "active" else "complete"
            per_object[obj][key] += n
        trials, failed, failing = con.execute(
            "SELECT COUNT(*), COALESCE(SUM(1 - correct), 0), COUNT(DISTINCT CASE WHEN correct = 0"
            " THEN session_id END) FROM catch_trials").fetchone()
        since = (_dt.datetime.now(_dt.timezone.utc) - _dt.timedelta(minutes=1)).isoformat(
            timespec="milliseconds")
        last_minute = con.execute("SELECT COUNT(*) FROM judgments WHERE created >= ?",
                                  (since,)).fetchone()[0]
        total = con.execute("SELECT COUNT(*) FROM judgments").fetchone()[0]
        recent = [r[0] for r in con.execute(
            "SELECT response_ms FROM judgments WHERE response_ms IS NOT NULL ORDER BY id DESC"
            f" LIMIT {PROGRESS_RECENT}")]
        return {
            "subjects": {"started": started, "finished": finished},
            "objects_per_subject": self.per_subject, "target_sessions": self.target_sessions,
            "objects": list(per_object.values()),
            "catch_trials": {"shown": trials, "failed": failed, "sessions_with_a_failure": failing},
            "judgments": {"total": total, "last_minute": last_minute,
                          "median_response_ms": statistics.median(recent) if recent else None,
                          "median_over": len(recent)},
            "recruitment": self.recruitment, "catch_rate": self.catch_rate,
            "time": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        }


def reference_name(obj: str) -> str:
    """The name under which a catch pair shows the object's reference as a candidate."""
    return f"{obj}_{REFERENCE_CANDIDATE}"


def _sentence(exc: Exception) -> str:
    text = str(exc)
    return text[:1].upper() + text[1:] + "."


def notice_page(title: str, text: str, status: int) -> HTMLResponse:
    """A small page saying why the study cannot start (escaped text, the study's style)."""
    body = (f"<!doctype html><html lang='en'><head><meta charset='utf-8'><title>"
            f"{html.escape(title)}</title><link rel='stylesheet' href='/static/study.css'></head>"
            f"<body data-phase='notice'><main class='notice panel'><h1>{html.escape(title)}</h1>"
            f"<p id='notice'>{html.escape(text)}</p></main></body></html>")
    return HTMLResponse(body, status_code=status, headers={"Cache-Control": "no-store"})


def create_app(dataset_dir, db_path, objects=None, render="diffuse", admin_token=None,
               allowed_hosts=None, design=designs.DEFAULT, **study_options) -> FastAPI:
    """The study's FastAPI app; ``app.state.admin_token`` guards ``/api/admin/*``.

    ``allowed_hosts``: Host header names accepted (others get 400), which stops DNS-rebinding
    pages from reaching a loopback-bound study and, behind a reverse proxy, requests for other
    names; None accepts any host. ``study_options``: the keyword options of :class:`Study`
    (recruitment, consent, completion code/URL, catch trials, objects per subject, target).
    """
    study = Study(dataset_dir, db_path, objects, render, design=design, **study_options)
    app = FastAPI(title="Shape Grading study", docs_url=None, redoc_url=None, openapi_url=None,
                  on_shutdown=[study.writer.close])
    if allowed_hosts is not None:
        app.add_middleware(TrustedHostMiddleware, allowed_hosts=list(allowed_hosts))
    app.state.study = study
    app.state.admin_token = admin_token or secrets.token_urlsafe(32)

    # ---- error handling: 4xx with a message, never a 500 for bad input ------------------------
    @app.exception_handler(RequestValidationError)
    async def _invalid(request: Request, exc: RequestValidationError):
        return _error(422, _validation_message(exc))

    @app.exception_handler(HTTPException)
    async def _http(request: Request, exc: HTTPException):
        return _error(exc.status_code, str(exc.detail))

    @app.exception_handler(TournamentError)
    async def _refused(request: Request, exc: TournamentError):
        return _error(409, str(exc))

    @app.exception_handler(ShapeGradingError)
    async def _bad(request: Request, exc: ShapeGradingError):
        return _error(400, str(exc))

    app.add_middleware(SecurityHeaders)
    app.add_middleware(BodyLimit, max_bytes=MAX_BODY_BYTES)  # outermost: before any body read

    def subject_of(authorization: str | None) -> int:
        if not authorization or not authorization.startswith("Bearer "):
            raise HTTPException(401, "missing 'Authorization: Bearer <token>' header")
        token = authorization[len("Bearer "):].strip()
        subject = study.tokens.subject(token) if 0 < len(token) <= 200 else None
        if subject is None:
            raise HTTPException(401, "unknown token: start again from the study page")
        return subject

    def require_admin(authorization: str | None) -> None:
        scheme, _, given = (authorization or "").partition(" ")
        if scheme != "Bearer" or not hmac.compare_digest(given.strip().encode(),
                                                         app.state.admin_token.encode()):
            raise HTTPException(401, "admin token required (Authorization: Bearer <token>)")

    # ---- page ---------------------------------------------------------------------------------
    @app.get("/", include_in_schema=False)
    def index(request: Request):
        if study.recruitment is not None:
            try:
                recruit.participant_fields(study.recruitment, request.query_params)
            except recruit.PreviewOnly as exc:
                return notice_page("Preview", _sentence(exc), 200)
            except recruit.ParticipantError as exc:
                return notice_page("This study link is not complete", _sentence(exc), 400)
        return FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-cache"})

    @app.get("/admin", include_in_schema=False)
    def admin_page():
        return FileResponse(STATIC / "admin.html", headers={"Cache-Control": "no-cache"})

    app.mount("/static", StaticFiles(directory=STATIC), name="static")

    @app.get("/api/config")
    def config():
        return {"render": study.render, "objects": study.objects, "rounds": ROUNDS,
                "design": study.design, "age_bands": list(AGE_BANDS), "genders": list(GENDERS),
                "objects_per_subject": study.per_subject, "consent": study.consent,
                "recruitment": None if study.recruitment is None else {
                    "platform": study.recruitment,
                    "fields": list(recruit.PLATFORMS[study.recruitment])}}

    # ---- meshes -------------------------------------------------------------------------------
    def mesh_response(kind: str, name: str, if_none_match: str | None) -> Response:
        if kind == "mesh" and name in study.references:  # a catch pair's reference candidate
            kind, name = "reference", study.references[name]
        known = name in study.distorted if kind == "mesh" else name in study.dataset.objects
        if not known:
            raise HTTPException(404, f"no {kind} named {name!r} in this dataset")
        etag = study.etag(kind, name)
        headers = {"ETag": etag, "Cache-Control": "no-cache"}
        if if_none_match and etag in [t.strip() for t in if_none_match.split(",")]:
            return Response(status_code=304, headers=headers)
        return Response(study.buffer(kind, name), media_type="application/octet-stream",
                        headers=headers)

    @app.get("/api/mesh/{name}")
    def mesh(name: str, if_none_match: Optional[str] = Header(None)):
        return mesh_response("mesh", name, if_none_match)

    @app.get("/api/reference/{name}")
    def reference(name: str, if_none_match: Optional[str] = Header(None)):
        return mesh_response("reference", name, if_none_match)

    # ---- subjects, sessions, judgments --------------------------------------------------------
    @app.post("/api/subjects")
    async def new_subject(body: SubjectIn):
        subject, token, resumed = await study.add_subject(body)
        return JSONResponse({"token": token, "resumed": resumed, **study.state(subject)})

    @app.post("/api/resume")
    async def resume(body: dict[str, Annotated[str, Field(max_length=1000)]]):
        if study.recruitment is None:
            raise HTTPException(404, "this study does not recruit from a platform")
        found = await study.resume(body)
        if found is None:
            raise HTTPException(404, "no subject of this participant yet")
        subject, token = found
        return JSONResponse({"token": token, "resumed": True, **study.state(subject)})

    @app.get("/api/state")
    async def state(authorization: Optional[str] = Header(None)):
        return JSONResponse(study.state(subject_of(authorization)))

    @app.post("/api/sessions")
    async def next_session(authorization: Optional[str] = Header(None)):
        subject = subject_of(authorization)
        await study.start_next(subject)
        return JSONResponse(study.state(subject))

    @app.post("/api/judgments")
    async def judgment(body: JudgmentIn, authorization: Optional[str] = Header(None)):
        return JSONResponse(await study.judge(subject_of(authorization), body))

    # ---- admin --------------------------------------------------------------------------------
    @app.get("/api/admin/sessions")
    def admin_sessions(authorization: Optional[str] = Header(None)):
        require_admin(authorization)
        return {"sessions": study.store.sessions()}

    @app.get("/api/admin/progress")
    def admin_progress(authorization: Optional[str] = Header(None)):
        require_admin(authorization)
        return study.progress()

    @app.get("/api/admin/participants")
    def admin_participants(authorization: Optional[str] = Header(None)):
        """Raw platform IDs with each subject's progress and code: for approving payments."""
        require_admin(authorization)
        done = {}
        for s in study.store.sessions():
            if s["complete"] and s["object"] in study.objects:
                done[s["subject_id"]] = done.get(s["subject_id"], 0) + 1
        return {"participants": [dict(p, objects_done=done.get(p["subject_id"], 0),
                                      finished=done.get(p["subject_id"], 0) >= study.per_subject)
                                 for p in study.store.participants()]}

    @app.get("/api/admin/export")
    def admin_export(authorization: Optional[str] = Header(None)):
        require_admin(authorization)
        try:
            data = export.zip_bytes(study.store, study.dataset.root)
        except export.NothingToExport as exc:
            raise HTTPException(409, str(exc)) from None
        except OutputError as exc:      # a full disk under the temporary folder: one line
            raise HTTPException(507, str(exc)) from None
        return Response(data, media_type="application/zip", headers={
            "Content-Disposition": 'attachment; filename="shape-grading-study.zip"'})

    return app
