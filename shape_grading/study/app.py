"""The browser study's web application (FastAPI): page, mesh buffers, session API, admin export.

A subject is a browser: ``POST /api/subjects`` creates a subject in the judgment store and returns
an unguessable token (``secrets.token_urlsafe(32)``) that the page keeps in ``localStorage`` and
sends as ``Authorization: Bearer <token>``. Only the token's SHA-256 is stored, in the table
``study_tokens(token_sha256 TEXT PRIMARY KEY, subject_id INTEGER NOT NULL, created TEXT NOT NULL)``
of the same SQLite file (the judgment store has no token table of its own).

A subject grades the study's objects one session at a time, in the study's object list rotated
by the subject id (so objects are covered evenly); a session is one Swiss tournament over the
object's distorted meshes (docs/tournament.md). The server shows the first pending pair of the current round
and accepts a judgment only for that pair; left/right placement is a deterministic coin flip per
(session, round, pair). Judgments go through :meth:`JudgmentStore.record` (one transaction each).

Errors: every bad request gets a 4xx JSON ``{"error": message}``; a judgment the tournament refuses
is 409, a malformed one 400/422, an unknown token 401, an unknown mesh 404, a body over 16 KiB 413
(counted as it arrives, so a chunked body is refused before more than 16 KiB of it is read).
"""
from __future__ import annotations

import datetime as _dt
import functools
import hashlib
import hmac
import secrets
import sqlite3
import threading
from importlib import resources
from pathlib import Path
from typing import Annotated, Literal, Optional

from fastapi import FastAPI, Header, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, ConfigDict, Field
from starlette.exceptions import HTTPException
from starlette.middleware.trustedhost import TrustedHostMiddleware

from ..dataset.reader import Dataset
from ..errors import ShapeGradingError
from ..fileio import OutputError
from ..meshio import load_mesh
from .store import RENDERS, JudgmentStore
from . import designs
from .tournament import TournamentError
from . import export, meshbuf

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


class SubjectIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    age_band: Optional[Literal[AGE_BANDS]] = None  # type: ignore[valid-type]
    gender: Optional[Literal[GENDERS]] = None  # type: ignore[valid-type]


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


class TokenTable:
    """Subject tokens, stored as SHA-256 digests in ``study_tokens`` of the judgment file."""

    def __init__(self, db_path: Path):
        self.db_path = db_path
        con = self._connect()
        try:
            with con:
                con.execute("CREATE TABLE IF NOT EXISTS study_tokens (token_sha256 TEXT PRIMARY KEY,"
                            " subject_id INTEGER NOT NULL REFERENCES subjects(id),"
                            " created TEXT NOT NULL)")
        finally:
            con.close()

    def _connect(self) -> sqlite3.Connection:
        return sqlite3.connect(self.db_path, timeout=30)

    @staticmethod
    def _digest(token: str) -> str:
        return hashlib.sha256(token.encode("utf-8")).hexdigest()

    def issue(self, subject_id: int) -> str:
        token = secrets.token_urlsafe(32)
        now = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="milliseconds")
        con = self._connect()
        try:
            with con:  # one transaction
                con.execute("INSERT INTO study_tokens VALUES (?, ?, ?)",
                            (self._digest(token), subject_id, now))
        finally:
            con.close()
        return token

    def subject(self, token: str) -> int | None:
        con = self._connect()
        try:
            row = con.execute("SELECT subject_id FROM study_tokens WHERE token_sha256 = ?",
                              (self._digest(token),)).fetchone()
        finally:
            con.close()
        return None if row is None else int(row[0])


class Study:
    """Everything the routes share: dataset, store, tokens, objects, render style."""

    def __init__(self, dataset_dir, db_path, objects=None, render="diffuse",
                 design=designs.DEFAULT):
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
        self.store = JudgmentStore(db_path)
        self.tokens = TokenTable(Path(db_path))
        self.lock = threading.Lock()  # makes "is this the shown pair?" + record atomic
        index = self.dataset.root / "dataset.json"
        self.dataset_sha = hashlib.sha256(index.read_bytes()).hexdigest()
        self.distorted = {m.name: m for m in self.dataset.meshes}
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

    # ---- subjects and sessions ---------------------------------------------------------------
    def order_for(self, subject_id: int) -> list[str]:
        k = (subject_id - 1) % len(self.objects)
        return self.objects[k:] + self.objects[:k]

    def own_sessions(self, subject_id: int) -> list[dict]:
        """The subject's sessions on this study's objects, oldest first."""
        return [s for s in self.store.sessions()
                if s["subject_id"] == subject_id and s["object"] in self.objects]

    @staticmethod
    def active_session(mine: list[dict]) -> dict | None:
        active = [s for s in mine if not s["complete"]]
        return active[-1] if active else None

    def next_object(self, subject_id: int, mine: list[dict]) -> str | None:
        done = {s["object"] for s in mine if s["complete"]}
        return next((o for o in self.order_for(subject_id) if o not in done), None)

    def start_next(self, subject_id: int) -> None:
        """Start the next object's session unless one is active; 409 when all are done."""
        with self.lock:
            mine = self.own_sessions(subject_id)
            if self.active_session(mine) is not None:
                return
            obj = self.next_object(subject_id, mine)
            if obj is None:
                raise HTTPException(409, "every object of this study is already graded")
            stimuli = [m.name for m in self.dataset.meshes_of(obj)]
            self.store.start_session(subject_id, obj, stimuli, seed=secrets.randbelow(2**31),
                                     render=self.render, rounds=ROUNDS, design=self.design)

    @staticmethod
    def shown(session_id: int, rnd: int, pair: tuple[str, str]) -> tuple[str, str]:
        """(left, right): the pair in a per-(session, round, pair) deterministic random order."""
        coin = hashlib.sha256(f"{session_id}:{rnd}:{pair[0]}:{pair[1]}".encode()).digest()[0] & 1
        return (pair[1], pair[0]) if coin else pair

    def state(self, subject_id: int) -> dict:
        mine = self.own_sessions(subject_id)
        out = {"subject": subject_id, "render": self.render, "objects_total": len(self.objects),
               "objects_done": sum(1 for s in mine if s["complete"]),
               "next_object": self.next_object(subject_id, mine), "session": None}
        active = self.active_session(mine)
        if active is not None:
            t = self.store.tournament(active["id"])
            per_round = len(t.stimuli) // 2
            pending = t.pending()
            left, right = self.shown(active["id"], t.round, pending[0])
            out["session"] = {
                "id": active["id"], "object": active["object"], "render": active["render"],
                "round": t.round,
                "rounds": t.rounds, "judged": sum(t.points.values()),
                "total": t.rounds * per_round, "stimuli": list(t.stimuli),
                "left": left, "right": right,
            }
        return out

    def judge(self, subject_id: int, j: JudgmentIn) -> None:
        with self.lock:
            mine = self.own_sessions(subject_id)
            active = self.active_session(mine)
            if j.session not in {s["id"] for s in mine}:
                raise HTTPException(404, f"session {j.session} is not a session of this subject")
            if active is None or active["id"] != j.session:
                raise HTTPException(409, f"session {j.session} is complete; no more judgments")
            t = self.store.tournament(j.session)
            for name in (*j.pair, j.winner):
                if name not in t.points:
                    raise HTTPException(400, f"unknown mesh {name!r}: not a stimulus of "
                                             f"session {j.session}")
            if j.winner not in j.pair:
                raise HTTPException(400, f"winner {j.winner!r} is not in the pair {list(j.pair)}")
            if j.round != t.round:
                raise HTTPException(409, f"round {j.round} is not the current round ({t.round})")
            current = t.pending()[0]
            if set(j.pair) != set(current):
                if any(set(j.pair) == set(p) for p in t.pending()):
                    why = "not the current pair"
                elif any(set(j.pair) == set(p) for p in t.pairs()):
                    why = "already judged"
                else:
                    why = f"not a pair of round {t.round}"
                raise HTTPException(409, f"pair {list(j.pair)} is {why}")
            self.store.record(j.session, current, j.winner, response_ms=j.response_ms)


def create_app(dataset_dir, db_path, objects=None, render="diffuse", admin_token=None,
               allowed_hosts=None, design=designs.DEFAULT) -> FastAPI:
    """The study's FastAPI app; ``app.state.admin_token`` guards ``/api/admin/*``.

    ``allowed_hosts``: Host header names accepted (others get 400), which stops DNS-rebinding
    pages from reaching a loopback-bound study; None accepts any host.
    """
    study = Study(dataset_dir, db_path, objects, render, design)
    app = FastAPI(title="Shape Grading study", docs_url=None, redoc_url=None, openapi_url=None)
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

    @app.middleware("http")
    async def _security_headers(request: Request, call_next):
        response = await call_next(request)
        response.headers.update(SECURITY_HEADERS)
        return response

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
    def index():
        return FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-cache"})

    app.mount("/static", StaticFiles(directory=STATIC), name="static")

    @app.get("/api/config")
    def config():
        return {"render": study.render, "objects": study.objects, "rounds": ROUNDS,
                "design": study.design,
                "age_bands": list(AGE_BANDS), "genders": list(GENDERS)}

    # ---- meshes -------------------------------------------------------------------------------
    def mesh_response(kind: str, name: str, if_none_match: str | None) -> Response:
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
    def new_subject(body: SubjectIn):
        subject = study.store.add_subject(age_band=body.age_band, gender=body.gender)
        return {"token": study.tokens.issue(subject), **study.state(subject)}

    @app.get("/api/state")
    def state(authorization: Optional[str] = Header(None)):
        return study.state(subject_of(authorization))

    @app.post("/api/sessions")
    def next_session(authorization: Optional[str] = Header(None)):
        subject = subject_of(authorization)
        study.start_next(subject)
        return study.state(subject)

    @app.post("/api/judgments")
    def judgment(body: JudgmentIn, authorization: Optional[str] = Header(None)):
        subject = subject_of(authorization)
        study.judge(subject, body)
        return study.state(subject)

    # ---- admin --------------------------------------------------------------------------------
    @app.get("/api/admin/sessions")
    def admin_sessions(authorization: Optional[str] = Header(None)):
        require_admin(authorization)
        return {"sessions": study.store.sessions()}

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
