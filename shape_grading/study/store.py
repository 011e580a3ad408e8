"""The judgment database: one SQLite file holding subjects, sessions and every pairwise choice.

Durability and concurrency:

- WAL journal, ``synchronous=FULL`` (each commit is on disk before ``record`` returns) and a
  30 s busy timeout, so several threads and processes may write to one file. ``durable=False``
  selects ``synchronous=NORMAL``: a killed process still loses nothing committed, only a power
  cut or OS crash may lose the last commits (meant for regenerable data: simulated observers).
- Every judgment is its own transaction: ``BEGIN IMMEDIATE`` (takes the write lock), re-read the
  session and its judgments, replay the tournament, validate the choice, insert, commit. A crash
  loses at most the judgment in flight; an invalid choice leaves the database unchanged.
- One connection per thread (and per process: a forked child opens its own).

Tables (schema version 4, kept in ``meta.schema_version``):

- ``subjects(id, label, simulated, age_band, gender, created, consent_at, completion_code)`` —
  ``consent_at``: when the subject accepted the study's consent text (NULL: none was asked);
  ``completion_code``: the code shown when the subject's sessions are complete.
- ``sessions(id, subject_id, object, stimuli, rounds, seed, render, created, status, accepted,
  source, source_error)`` — ``stimuli`` is a JSON list of mesh names; ``status`` is ``active``,
  ``complete`` (all rounds judged) or ``imported`` (final points read from a published file;
  no pairwise judgments); ``accepted`` / ``source`` / ``source_error`` hold an imported file's
  screening flag (1 = T, 0 = F), file name and raw error token, NULL for played sessions;
  ``design`` (schema 3) names the pair design (:mod:`.designs`, ``swiss`` for older files).
- ``judgments(id, session_id, round, position, mesh_a, mesh_b, winner, created, response_ms)``
  — ``position`` is the 0-based order of recording within the session.
- ``imported_points(session_id, position, mesh, points)`` — final points of imported sessions,
  ``position`` keeping the file's key order.
- ``participants(subject_id, platform, participant_key, fields, created)`` — a subject who came
  from a recruiting platform: ``fields`` is the JSON of the platform's URL fields as received
  (the only place raw platform IDs are kept), ``participant_key`` the keyed hash
  (HMAC-SHA256 with the file's own random ``meta.participant_secret``) of platform and
  participant ID that finds a returning participant and stands in for the ID in the subject's
  label (``{platform}-{first 16 hex digits}``), so exports never carry the raw ID.
- ``catch_trials(id, session_id, position, mesh, reference_left, winner, correct, created,
  response_ms)`` — a catch pair (the reference against a strongly distorted mesh) shown after
  ``position`` judgments of the session; ``correct`` is 1 when the reference was picked. Never
  part of the tournament.

Times are ISO 8601 strings (UTC with offset for new rows; imported sessions keep the file's
local date and time, without offset). ``response_ms`` is in milliseconds.
"""
from __future__ import annotations

import collections
import contextlib
import datetime as _dt
import errno
import json
import math
import hashlib
import hmac
import os
import secrets
import sqlite3
import threading
from pathlib import Path
from typing import Iterator, Mapping, Sequence

from ..errors import ShapeGradingError
from ..fileio import output_error
from . import designs
from .tournament import SwissTournament, TournamentError

SCHEMA_VERSION = 4
RENDERS = ("diffuse", "mid", "specular")
BUSY_TIMEOUT_MS = 30_000
KNOWN_SESSIONS = 256  # sessions whose replayed tournament a store keeps (most recently used)

# Version 1: the first layout (no demographics, render, rounds, positions or imports).
_SCHEMA_V1 = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE subjects (
    id INTEGER PRIMARY KEY,
    label TEXT,
    simulated INTEGER NOT NULL DEFAULT 0 CHECK (simulated IN (0, 1)),
    created TEXT NOT NULL
);
CREATE TABLE sessions (
    id INTEGER PRIMARY KEY,
    subject_id INTEGER NOT NULL REFERENCES subjects(id),
    object TEXT NOT NULL,
    stimuli TEXT NOT NULL,
    seed INTEGER,
    created TEXT NOT NULL,
    status TEXT NOT NULL
);
CREATE TABLE judgments (
    id INTEGER PRIMARY KEY,
    session_id INTEGER NOT NULL REFERENCES sessions(id),
    round INTEGER NOT NULL,
    mesh_a TEXT NOT NULL,
    mesh_b TEXT NOT NULL,
    winner TEXT NOT NULL,
    created TEXT NOT NULL,
    response_ms REAL
);
CREATE INDEX judgments_session ON judgments(session_id);
INSERT INTO meta VALUES ('schema_version', '1');
"""

# Version 1 -> 2: demographics, render, rounds, recording positions, imported sessions.
_UPGRADE_1_TO_2 = """
ALTER TABLE subjects ADD COLUMN age_band TEXT;
ALTER TABLE subjects ADD COLUMN gender TEXT;
ALTER TABLE sessions ADD COLUMN rounds INTEGER NOT NULL DEFAULT 6;
ALTER TABLE sessions ADD COLUMN render TEXT NOT NULL DEFAULT 'diffuse';
ALTER TABLE sessions ADD COLUMN accepted INTEGER;
ALTER TABLE sessions ADD COLUMN source TEXT;
ALTER TABLE sessions ADD COLUMN source_error TEXT;
ALTER TABLE judgments ADD COLUMN position INTEGER;
UPDATE judgments SET position = (
    SELECT COUNT(*) FROM judgments AS earlier
    WHERE earlier.session_id = judgments.session_id AND earlier.id < judgments.id);
CREATE UNIQUE INDEX judgments_position ON judgments(session_id, position);
CREATE TABLE imported_points (
    session_id INTEGER NOT NULL REFERENCES sessions(id),
    position INTEGER NOT NULL,
    mesh TEXT NOT NULL,
    points INTEGER NOT NULL,
    PRIMARY KEY (session_id, position)
);
CREATE INDEX sessions_object ON sessions(object);
UPDATE meta SET value = '2' WHERE key = 'schema_version';
"""

# Version 2 -> 3: the pair design of each session (sessions before it are Swiss).
_UPGRADE_2_TO_3 = """
ALTER TABLE sessions ADD COLUMN design TEXT NOT NULL DEFAULT 'swiss';
UPDATE meta SET value = '3' WHERE key = 'schema_version';
"""

# Version 3 -> 4: consent and completion codes, platform participants, catch trials; the indexes
# the server's per-subject reads and the live progress use. The participant secret is written
# by JudgmentStore._upgrade (random per file).
_UPGRADE_3_TO_4 = """
ALTER TABLE subjects ADD COLUMN consent_at TEXT;
ALTER TABLE subjects ADD COLUMN completion_code TEXT;
CREATE TABLE participants (
    subject_id INTEGER PRIMARY KEY REFERENCES subjects(id),
    platform TEXT NOT NULL,
    participant_key TEXT NOT NULL,
    fields TEXT NOT NULL,
    created TEXT NOT NULL,
    UNIQUE (platform, participant_key)
);
CREATE TABLE catch_trials (
    id INTEGER PRIMARY KEY,
    session_id INTEGER NOT NULL REFERENCES sessions(id),
    position INTEGER NOT NULL,
    mesh TEXT NOT NULL,
    reference_left INTEGER NOT NULL,
    winner TEXT NOT NULL,
    correct INTEGER NOT NULL CHECK (correct IN (0, 1)),
    created TEXT NOT NULL,
    response_ms REAL,
    UNIQUE (session_id, position)
);
CREATE INDEX sessions_subject ON sessions(subject_id);
CREATE INDEX judgments_created ON judgments(created);
UPDATE meta SET value = '4' WHERE key = 'schema_version';
"""

# from-version -> script bringing the file to from-version + 1
_UPGRADES = {1: _UPGRADE_1_TO_2, 2: _UPGRADE_2_TO_3, 3: _UPGRADE_3_TO_4}


class StoreError(ShapeGradingError):
    """The database file is unusable or a request names something that is not in it."""


def _disk_full(exc: sqlite3.DatabaseError) -> bool:
    """SQLite's "database or disk is full" (SQLITE_FULL)."""
    return getattr(exc, "sqlite_errorcode", None) == 13 or "disk is full" in str(exc)


def _full_error(exc: sqlite3.DatabaseError) -> OSError:
    return OSError(errno.ENOSPC, f"{os.strerror(errno.ENOSPC)} (SQLite: {exc})")


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="milliseconds")


def _statements(script: str) -> list[str]:
    return [s.strip() for s in script.split(";") if s.strip()]


class JudgmentStore:
    """One SQLite judgment file; safe to share between threads and processes."""

    def __init__(self, path: str | os.PathLike, *, durable: bool = True):
        self.path = Path(path)
        self._synchronous = "FULL" if durable else "NORMAL"
        if self.path.exists() and not self.path.is_file():
            raise StoreError(f"{self.path}: not a file")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._local = threading.local()
        # session id -> (its stored state's key, tournament): a choice replays no history when
        # the database still holds what this store last replayed or recorded (_replayed)
        self._known: collections.OrderedDict[int, tuple[tuple, SwissTournament]] = \
            collections.OrderedDict()
        self._known_lock = threading.Lock()
        self._upgrade()

    # ---- connections and transactions ---------------------------------------------------
    def _con(self) -> sqlite3.Connection:
        con = getattr(self._local, "con", None)
        if con is None or self._local.pid != os.getpid():
            try:
                con = sqlite3.connect(self.path, isolation_level=None, timeout=BUSY_TIMEOUT_MS / 1000)
                con.row_factory = sqlite3.Row
                con.execute(f"PRAGMA busy_timeout = {BUSY_TIMEOUT_MS}")
                con.execute("PRAGMA journal_mode = WAL")
                con.execute(f"PRAGMA synchronous = {self._synchronous}")
                con.execute("PRAGMA foreign_keys = ON")
            except sqlite3.DatabaseError as exc:
                if _disk_full(exc):
                    raise output_error(self.path, _full_error(exc)) from None
                raise StoreError(f"{self.path}: not a usable SQLite database ({exc})") from None
            self._local.con, self._local.pid = con, os.getpid()
        return con

    @contextlib.contextmanager
    def _write(self) -> Iterator[sqlite3.Connection]:
        """One write transaction holding the database's write lock; rolled back on any error."""
        con = self._con()
        con.execute("BEGIN IMMEDIATE")
        try:
            yield con
            con.execute("COMMIT")
        except BaseException as exc:
            if con.in_transaction:
                con.execute("ROLLBACK")
            if isinstance(exc, sqlite3.DatabaseError) and _disk_full(exc):
                raise output_error(self.path, _full_error(exc)) from None
            raise

    def close(self) -> None:
        """Close this thread's connection (a later call reopens one)."""
        con = getattr(self._local, "con", None)
        if con is not None:
            con.close()
            self._local.con = None

    def __enter__(self) -> "JudgmentStore":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---- schema ---------------------------------------------------------------------------
    def schema_version(self) -> int:
        return self._version(self._con())

    def _version(self, con: sqlite3.Connection) -> int:
        try:
            if not con.execute("SELECT 1 FROM sqlite_master WHERE name = 'meta'").fetchone():
                if con.execute("SELECT 1 FROM sqlite_master").fetchone():
                    raise StoreError(f"{self.path}: an SQLite file, but not a judgment database")
                return 0
            row = con.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()
        except sqlite3.DatabaseError as exc:
            raise StoreError(f"{self.path}: not a usable SQLite database ({exc})") from None
        if row is None:
            raise StoreError(f"{self.path}: meta table without schema_version")
        return int(row[0])

    def _upgrade(self) -> None:
        """Create the schema, or bring an older file up to SCHEMA_VERSION, in one transaction."""
        with self._write() as con:
            version = self._version(con)
            if version > SCHEMA_VERSION:
                raise StoreError(f"{self.path}: schema version {version} is newer than this "
                                 f"program's ({SCHEMA_VERSION}); upgrade shape-grading")
            scripts = [_SCHEMA_V1] if version == 0 else []
            scripts += [_UPGRADES[v] for v in range(max(version, 1), SCHEMA_VERSION)]
            for script in scripts:
                for statement in _statements(script):
                    con.execute(statement)
            if version < 4:
                con.execute("INSERT INTO meta VALUES ('participant_secret', ?)",
                            (secrets.token_hex(32),))

    # ---- subjects and sessions ----------------------------------------------------------
    def add_subject(self, *, label: str | None = None, simulated: bool = False,
                    age_band: str | None = None, gender: str | None = None) -> int:
        with self._write() as con:
            return self.insert_subject(con, label=label, simulated=simulated, age_band=age_band,
                                       gender=gender)

    @staticmethod
    def insert_subject(con: sqlite3.Connection, *, label: str | None = None,
                       simulated: bool = False, age_band: str | None = None,
                       gender: str | None = None, consent_at: str | None = None,
                       completion_code: str | None = None) -> int:
        """Insert a subject inside the caller's transaction; return its id."""
        cur = con.execute(
            "INSERT INTO subjects (label, simulated, age_band, gender, created, consent_at,"
            " completion_code) VALUES (?, ?, ?, ?, ?, ?, ?)",
            (label, int(bool(simulated)), age_band, gender, _now(), consent_at, completion_code))
        return int(cur.lastrowid)

    def subject(self, subject_id: int) -> dict:
        row = self._con().execute("SELECT * FROM subjects WHERE id = ?", (subject_id,)).fetchone()
        if row is None:
            raise StoreError(f"unknown subject {subject_id!r}")
        return dict(row, simulated=bool(row["simulated"]))

    # ---- platform participants ----------------------------------------------------------
    def participant_key(self, platform: str, participant_id: str) -> str:
        """Keyed hash (HMAC-SHA256, hex) of a platform's participant ID, with this file's secret."""
        secret = self._con().execute(
            "SELECT value FROM meta WHERE key = 'participant_secret'").fetchone()[0]
        return hmac.new(secret.encode(), f"{platform}:{participant_id}".encode(),
                        hashlib.sha256).hexdigest()

    @staticmethod
    def participant_label(platform: str, key: str) -> str:
        return f"{platform}-{key[:16]}"

    def participant_subject(self, platform: str, key: str) -> int | None:
        row = self._con().execute(
            "SELECT subject_id FROM participants WHERE platform = ? AND participant_key = ?",
            (platform, key)).fetchone()
        return None if row is None else int(row[0])

    @staticmethod
    def insert_participant(con: sqlite3.Connection, subject_id: int, platform: str, key: str,
                           fields: Mapping[str, str]) -> None:
        con.execute("INSERT INTO participants VALUES (?, ?, ?, ?, ?)",
                    (subject_id, platform, key, json.dumps(dict(fields)), _now()))

    def participants(self) -> list[dict]:
        """Every platform participant with the raw URL fields (for paying them; never exported)."""
        rows = self._con().execute(
            "SELECT p.subject_id, p.platform, p.fields, p.created, u.label, u.completion_code"
            " FROM participants p JOIN subjects u ON u.id = p.subject_id ORDER BY p.subject_id")
        return [dict(r, fields=json.loads(r["fields"])) for r in rows]

    def subjects(self) -> list[dict]:
        rows = self._con().execute("SELECT * FROM subjects ORDER BY id").fetchall()
        return [dict(r, simulated=bool(r["simulated"])) for r in rows]

    @staticmethod
    def _check_subject(con: sqlite3.Connection, subject_id: int) -> None:
        if not con.execute("SELECT 1 FROM subjects WHERE id = ?", (subject_id,)).fetchone():
            raise StoreError(f"unknown subject {subject_id!r}")

    @staticmethod
    def _check_session_fields(obj: str, render: str) -> None:
        if not isinstance(obj, str) or not obj:
            raise StoreError(f"object must be a non-empty name, got {obj!r}")
        if render not in RENDERS:
            raise StoreError(f"render must be one of {', '.join(RENDERS)}, got {render!r}")

    def start_session(self, subject_id: int, object: str, stimuli: Sequence[str], seed: int,
                      render: str = "diffuse", rounds: int = 6,
                      design: str = designs.DEFAULT) -> int:
        """A new session of ``subject_id`` grading ``stimuli`` (mesh names) of ``object``, its
        pairs drawn by ``design`` (:mod:`.designs`; the paper's Swiss system by default)."""
        with self._write() as con:
            return self.insert_session(con, subject_id, object, stimuli, seed, render, rounds,
                                       design)

    @classmethod
    def insert_session(cls, con: sqlite3.Connection, subject_id: int, object: str,
                       stimuli: Sequence[str], seed: int, render: str = "diffuse",
                       rounds: int = 6, design: str = designs.DEFAULT) -> int:
        """:meth:`start_session` inside the caller's transaction."""
        cls._check_session_fields(object, render)
        # validates design/stimuli/rounds/seed
        t = designs.get(design).Session(stimuli, rounds=rounds, seed=seed)
        cls._check_subject(con, subject_id)
        cur = con.execute(
            "INSERT INTO sessions (subject_id, object, stimuli, rounds, seed, render, created,"
            " status, design) VALUES (?, ?, ?, ?, ?, ?, ?, 'active', ?)",
            (subject_id, object, json.dumps(list(t.stimuli)), t.rounds, t.seed, render, _now(),
             design))
        return int(cur.lastrowid)

    def import_session(self, subject_id: int, object: str, points: Mapping[str, int], *,
                       render: str, created: str, accepted: bool | None = None,
                       source: str | None = None, source_error: str | None = None,
                       rounds: int = 6) -> int:
        """Store a finished session known only by its final points (e.g. a published file)."""
        self._check_session_fields(object, render)
        if not points:
            raise StoreError(f"{source or 'imported session'}: no points")
        for mesh, p in points.items():
            if not isinstance(mesh, str) or not mesh:
                raise StoreError(f"{source or 'imported session'}: bad mesh name {mesh!r}")
            if isinstance(p, bool) or not isinstance(p, int) or not 0 <= p <= rounds:
                raise StoreError(f"{source or 'imported session'}: {mesh}: points must be an "
                                 f"integer in 0..{rounds}, got {p!r}")
        with self._write() as con:
            self._check_subject(con, subject_id)
            cur = con.execute(
                "INSERT INTO sessions (subject_id, object, stimuli, rounds, seed, render, created,"
                " status, accepted, source, source_error)"
                " VALUES (?, ?, ?, ?, NULL, ?, ?, 'imported', ?, ?, ?)",
                (subject_id, object, json.dumps(list(points)), rounds, render, created,
                 None if accepted is None else int(bool(accepted)), source, source_error))
            sid = int(cur.lastrowid)
            con.executemany(
                "INSERT INTO imported_points (session_id, position, mesh, points) VALUES (?,?,?,?)",
                [(sid, i, m, p) for i, (m, p) in enumerate(points.items())])
            return sid

    def sessions(self, object: str | None = None, subject_id: int | None = None) -> list[dict]:
        """Every session (of ``object`` / ``subject_id`` if given), oldest first, with its
        subject's fields.

        Keys: id, subject_id, label, simulated, age_band, gender, object, stimuli (list), rounds,
        seed, render, design, created, status, complete (bool), imported (bool), accepted, source,
        source_error, n_judgments.
        """
        sql = ("SELECT s.*, u.label, u.simulated, u.age_band, u.gender,"
               " (SELECT COUNT(*) FROM judgments j WHERE j.session_id = s.id) AS n_judgments"
               " FROM sessions s JOIN subjects u ON u.id = s.subject_id")
        where, args = [], []
        if object is not None:
            where, args = where + ["s.object = ?"], args + [object]
        if subject_id is not None:
            where, args = where + ["s.subject_id = ?"], args + [subject_id]
        if where:
            sql += " WHERE " + " AND ".join(where)
        rows = self._con().execute(sql + " ORDER BY s.id", args).fetchall()
        out = []
        for r in rows:
            d = dict(r)
            d["stimuli"] = json.loads(d["stimuli"])
            d["simulated"] = bool(d["simulated"])
            d["complete"] = d["status"] in ("complete", "imported")
            d["imported"] = d["status"] == "imported"
            out.append(d)
        return out

    # ---- judgments ------------------------------------------------------------------------
    def _session_row(self, con: sqlite3.Connection, session_id: int) -> sqlite3.Row:
        row = con.execute("SELECT * FROM sessions WHERE id = ?", (session_id,)).fetchone()
        if row is None:
            raise StoreError(f"unknown session {session_id!r}")
        return row

    def _replay(self, con: sqlite3.Connection, session_id: int) -> SwissTournament:
        return self._replayed(con, session_id)[0]

    def _replayed(self, con: sqlite3.Connection,
                  session_id: int) -> tuple[SwissTournament, tuple]:
        """The session's tournament rebuilt from its stored judgments, and the key of that stored
        state: the session's fields, how many judgments and the last position. Judgments are only
        ever appended, so when the key is the one this store last saw, the tournament it kept
        then is the same state and is copied instead of replayed (another process's choice
        changes the count: replayed again)."""
        row = self._session_row(con, session_id)
        if row["status"] == "imported":
            raise TournamentError(f"session {session_id} was imported with final points only; "
                                  "it has no tournament to replay or continue")
        count, last = con.execute("SELECT COUNT(*), MAX(position) FROM judgments"
                                  " WHERE session_id = ?", (session_id,)).fetchone()
        key = (row["design"], row["stimuli"], row["rounds"], row["seed"], row["created"],
               count, last)
        with self._known_lock:
            known = self._known.get(session_id)
            if known is not None and known[0] == key:
                self._known.move_to_end(session_id)
                return known[1].copy(), key
        session = designs.get(row["design"]).Session
        t = session(json.loads(row["stimuli"]), rounds=row["rounds"], seed=row["seed"])
        for j in con.execute("SELECT round, mesh_a, mesh_b, winner FROM judgments"
                             " WHERE session_id = ? ORDER BY position", (session_id,)):
            if j["round"] != t.round:
                raise StoreError(f"{self.path}: session {session_id}: stored judgment for round "
                                 f"{j['round']} where round {t.round} was expected")
            t.record((j["mesh_a"], j["mesh_b"]), j["winner"])
        self._keep(session_id, key, t)
        return t, key

    def _keep(self, session_id: int, key: tuple, t: SwissTournament) -> None:
        """Remember a copy of ``t`` as the state stored under ``key`` (the last KNOWN_SESSIONS)."""
        with self._known_lock:
            self._known[session_id] = (key, t.copy())
            self._known.move_to_end(session_id)
            while len(self._known) > KNOWN_SESSIONS:
                self._known.popitem(last=False)

    def tournament(self, session_id: int) -> SwissTournament:
        """The session's tournament, rebuilt from its stored judgments."""
        con = self._con()
        con.execute("BEGIN")  # one consistent snapshot
        try:
            return self._replay(con, session_id)
        finally:
            con.execute("COMMIT")

    def record(self, session_id: int, pair: Sequence[str], winner: str,
               response_ms: float | None = None) -> SwissTournament:
        """Record one choice in its own transaction; return the updated tournament.

        Invalid (unknown session or mesh, pair not in the current round, already judged,
        winner not in the pair, complete session) → TournamentError / StoreError, nothing written.
        """
        if response_ms is not None:
            if isinstance(response_ms, bool) or not isinstance(response_ms, (int, float)) \
                    or not math.isfinite(response_ms) or response_ms < 0:
                raise TournamentError(f"response_ms must be a non-negative number of "
                                      f"milliseconds, got {response_ms!r}")
        with self._write() as con:
            t, key = self._replayed(con, session_id)
            a, b = t.check(pair, winner)
            rnd, position = t.round, len(t.history)
            t.record((a, b), winner)
            self.insert_judgment(con, session_id, rnd, position, (a, b), winner, response_ms,
                                 t.complete)
        self._keep(session_id, key[:-2] + (key[-2] + 1, position), t)  # committed: now stored
        return t

    @staticmethod
    def insert_judgment(con: sqlite3.Connection, session_id: int, rnd: int, position: int,
                        pair: Sequence[str], winner: str, response_ms: float | None,
                        completes: bool) -> None:
        """Insert one judgment already checked against the session's tournament (inside the
        caller's transaction); ``completes`` marks the session complete."""
        con.execute(
            "INSERT INTO judgments (session_id, round, position, mesh_a, mesh_b, winner,"
            " created, response_ms) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
            (session_id, rnd, position, pair[0], pair[1], winner, _now(),
             None if response_ms is None else float(response_ms)))
        if completes:
            con.execute("UPDATE sessions SET status = 'complete' WHERE id = ?", (session_id,))

    # ---- catch trials ---------------------------------------------------------------------
    @staticmethod
    def insert_catch(con: sqlite3.Connection, session_id: int, position: int, mesh: str,
                     reference_left: bool, winner: str, correct: bool,
                     response_ms: float | None) -> None:
        con.execute(
            "INSERT INTO catch_trials (session_id, position, mesh, reference_left, winner,"
            " correct, created, response_ms) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
            (session_id, position, mesh, int(reference_left), winner, int(correct), _now(),
             None if response_ms is None else float(response_ms)))

    def catch_trials(self, session_id: int | None = None) -> list[dict]:
        """Catch trials (of one session if given) in recording order."""
        sql, args = "SELECT * FROM catch_trials", ()
        if session_id is not None:
            sql, args = sql + " WHERE session_id = ?", (session_id,)
        return [dict(r, correct=bool(r["correct"]))
                for r in self._con().execute(sql + " ORDER BY session_id, position", args)]

    def judgments(self, session_id: int) -> list[dict]:
        """The session's judgments in recording order (keys as the table's columns)."""
        con = self._con()
        self._session_row(con, session_id)
        rows = con.execute("SELECT * FROM judgments WHERE session_id = ? ORDER BY position",
                           (session_id,)).fetchall()
        return [dict(r) for r in rows]

    def points(self, session_id: int) -> dict[str, int]:
        """Final (or, for an unfinished session, current) points, keyed by mesh name.

        Played sessions list meshes in stimulus order, imported ones in the file's order.
        """
        con = self._con()
        con.execute("BEGIN")
        try:
            row = self._session_row(con, session_id)
            if row["status"] == "imported":
                return {r["mesh"]: r["points"] for r in con.execute(
                    "SELECT mesh, points FROM imported_points WHERE session_id = ?"
                    " ORDER BY position", (session_id,))}
            return dict(self._replay(con, session_id).points)
        finally:
            con.execute("COMMIT")
