"""The judgment database: one SQLite file holding subjects, sessions and every pairwise choice.

Durability and concurrency:

- WAL journal, ``synchronous=FULL`` (each commit is on disk before ``record`` returns) and a
  30 s busy timeout, so several threads and processes may write to one file. ``durable=False``
  selects ``synchronous=NORMAL``: a killed process still loses nothing committed, only a power
  cut or OS crash may lose the last commits (meant for regenerable data: simulated observers).
- :meth:`JudgmentStore.record` makes one choice its own transaction: ``BEGIN IMMEDIATE`` (takes
  the write lock), check the choice against the session's tournament as stored, insert, commit.
  An invalid choice leaves the database unchanged.
- The study server instead writes through one group commit
  (:mod:`shape_grading.study.server.groupcommit`): the choices, subjects and sessions that
  arrived while the previous transaction was syncing go into the next one, each in its own
  savepoint, through the ``insert_*`` methods below that work inside a caller's transaction.
  Either way a crash loses nothing that was answered, at most the writes in flight.
- One connection per thread (and per process: a forked child opens its own).

The tables are described in :mod:`shape_grading.study.schema`.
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
import statistics
import threading
from pathlib import Path
from typing import Iterator, Mapping, Sequence

from ..errors import ShapeGradingError
from ..fileio import output_error
from . import designs
from .schema import SCHEMA_V1, SCHEMA_VERSION, UPGRADES, statements
from .tournament import SwissTournament, TournamentError

RENDERS = ("diffuse", "mid", "specular")
BUSY_TIMEOUT_MS = 30_000
KNOWN_SESSIONS = 256  # sessions whose replayed tournament a store keeps (most recently used)


class StoreError(ShapeGradingError):
    """The database file is unusable or a request names something that is not in it."""


def _disk_full(exc: sqlite3.DatabaseError) -> bool:
    """SQLite's "database or disk is full" (SQLITE_FULL)."""
    return getattr(exc, "sqlite_errorcode", None) == 13 or "disk is full" in str(exc)


def _full_error(exc: sqlite3.DatabaseError) -> OSError:
    return OSError(errno.ENOSPC, f"{os.strerror(errno.ENOSPC)} (SQLite: {exc})")


def _ms(value: float | None) -> float | None:
    return None if value is None else float(value)


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="milliseconds")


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

    def connection(self) -> sqlite3.Connection:
        """This thread's connection (the study server's group commit runs its transactions on
        its writer thread's)."""
        return self._con()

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
        """The schema version of the database file."""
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
            scripts = [SCHEMA_V1] if version == 0 else []
            scripts += [UPGRADES[v] for v in range(max(version, 1), SCHEMA_VERSION)]
            for script in scripts:
                for statement in statements(script):
                    con.execute(statement)
            if version < 4:
                con.execute("INSERT INTO meta VALUES ('participant_secret', ?)",
                            (secrets.token_hex(32),))

    # ---- subjects and sessions ----------------------------------------------------------
    def add_subject(self, *, label: str | None = None, simulated: bool = False,
                    age_band: str | None = None, gender: str | None = None) -> int:
        """A new subject, in its own transaction; returns its id."""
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
        """The subject ``subject_id``'s row as a dict; StoreError when unknown."""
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
        """The label of a platform participant's subject: the platform and the first 16 characters
        of their key."""
        return f"{platform}-{key[:16]}"

    def participant(self, platform: str, key: str) -> dict | None:
        """The participant of ``key`` (:meth:`participant_key`): subject_id, fields (the URL fields
        stored at their first visit), secret_sha256; None when they are new here."""
        row = self._con().execute(
            "SELECT subject_id, fields, secret_sha256 FROM participants WHERE platform = ? AND"
            " participant_key = ?", (platform, key)).fetchone()
        return None if row is None else dict(row, fields=json.loads(row["fields"]))

    @staticmethod
    def insert_participant(con: sqlite3.Connection, subject_id: int, platform: str, key: str,
                           fields: Mapping[str, str], secret_sha256: str | None = None) -> None:
        """Record the platform participant ``key`` of ``subject_id`` with their URL ``fields`` (and
        resume secret's SHA-256), in the caller's transaction."""
        con.execute("INSERT INTO participants (subject_id, platform, participant_key, fields,"
                    " created, secret_sha256) VALUES (?, ?, ?, ?, ?, ?)",
                    (subject_id, platform, key, json.dumps(dict(fields)), _now(), secret_sha256))

    def participants(self) -> list[dict]:
        """Every platform participant with the raw URL fields (for paying them; never exported)."""
        rows = self._con().execute(
            "SELECT p.subject_id, p.platform, p.fields, p.created, u.label, u.completion_code"
            " FROM participants p JOIN subjects u ON u.id = p.subject_id ORDER BY p.subject_id")
        return [dict(r, fields=json.loads(r["fields"])) for r in rows]

    def subjects(self) -> list[dict]:
        """Every subject's row, in id order."""
        rows = self._con().execute("SELECT * FROM subjects ORDER BY id").fetchall()
        return [dict(r, simulated=bool(r["simulated"])) for r in rows]

    def count_subjects(self, simulated: bool = False) -> int:
        """How many subjects there are, simulated or not."""
        return self._con().execute("SELECT COUNT(*) FROM subjects WHERE simulated = ?",
                                   (int(simulated),)).fetchone()[0]

    # ---- the study server's tokens ------------------------------------------------------
    @staticmethod
    def insert_token(con: sqlite3.Connection, digest: str, subject_id: int) -> None:
        """A new token (its SHA-256 ``digest``) of ``subject_id``, in the caller's transaction."""
        now = _now()
        con.execute("INSERT INTO study_tokens (token_sha256, subject_id, created, last_used)"
                    " VALUES (?, ?, ?, ?)", (digest, subject_id, now, now))

    def token(self, digest: str) -> tuple[int, str] | None:
        """(subject_id, last_used) of the token with SHA-256 ``digest``; None if unknown."""
        row = self._con().execute("SELECT subject_id, last_used FROM study_tokens"
                                  " WHERE token_sha256 = ?", (digest,)).fetchone()
        return None if row is None else (int(row[0]), row[1])

    @staticmethod
    def touch_token(con: sqlite3.Connection, digest: str) -> None:
        """Set the last use of the token with SHA-256 ``digest`` to now, in the caller's
        transaction."""
        con.execute("UPDATE study_tokens SET last_used = ? WHERE token_sha256 = ?",
                    (_now(), digest))

    @staticmethod
    def expire_tokens(con: sqlite3.Connection, unused_since: str,
                      subject_id: int | None = None, keep: int | None = None) -> list[str]:
        """Delete the tokens last used before ``unused_since`` (ISO time) and, for ``subject_id``,
        all but its ``keep`` most recent; return the digests deleted."""
        gone = [r[0] for r in con.execute(
            "SELECT token_sha256 FROM study_tokens WHERE last_used < ?", (unused_since,))]
        if subject_id is not None and keep is not None:
            gone += [r[0] for r in con.execute(
                "SELECT token_sha256 FROM study_tokens WHERE subject_id = ? AND last_used >= ?"
                " ORDER BY created DESC, rowid DESC LIMIT -1 OFFSET ?",
                (subject_id, unused_since, keep))]
        con.executemany("DELETE FROM study_tokens WHERE token_sha256 = ?", [(d,) for d in gone])
        return gone

    def delete_stale_tokens(self, unused_since: str) -> list[str]:
        """:meth:`expire_tokens` in a transaction of its own."""
        with self._write() as con:
            return self.expire_tokens(con, unused_since)

    def count_tokens(self) -> int:
        """How many subject tokens are stored."""
        return self._con().execute("SELECT COUNT(*) FROM study_tokens").fetchone()[0]

    # ---- the opaque identifiers of the study page's meshes -------------------------------
    def stimulus_ids(self, wanted: Sequence[tuple[str, str]]) -> dict[tuple[str, str], str]:
        """The public id of each ``(role, name)`` in ``wanted`` (role ``distorted`` or
        ``reference``), made (random, 12 URL-safe characters) for those that have none yet."""
        with self._write() as con:
            known = {(r["role"], r["name"]): r["public_id"] for r in con.execute(
                "SELECT public_id, role, name FROM stimulus_ids")}
            for key in wanted:
                if key not in known:
                    known[key] = secrets.token_urlsafe(9)
                    con.execute("INSERT INTO stimulus_ids (public_id, role, name) VALUES (?, ?, ?)",
                                (known[key], *key))
        return {key: known[key] for key in wanted}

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
                        completes: bool, client_response_ms: float | None = None) -> None:
        """Insert one judgment already checked against the session's tournament (inside the
        caller's transaction); ``completes`` marks the session complete."""
        con.execute(
            "INSERT INTO judgments (session_id, round, position, mesh_a, mesh_b, winner,"
            " created, response_ms, client_response_ms) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (session_id, rnd, position, pair[0], pair[1], winner, _now(),
             _ms(response_ms), _ms(client_response_ms)))
        if completes:
            con.execute("UPDATE sessions SET status = 'complete' WHERE id = ?", (session_id,))

    # ---- catch trials ---------------------------------------------------------------------
    @staticmethod
    def insert_catch(con: sqlite3.Connection, session_id: int, position: int, mesh: str,
                     reference_left: bool, winner: str, correct: bool,
                     response_ms: float | None, client_response_ms: float | None = None) -> None:
        """Record one catch trial of session ``session_id``, in the caller's transaction."""
        con.execute(
            "INSERT INTO catch_trials (session_id, position, mesh, reference_left, winner,"
            " correct, created, response_ms, client_response_ms)"
            " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (session_id, position, mesh, int(reference_left), winner, int(correct), _now(),
             _ms(response_ms), _ms(client_response_ms)))

    def catch_trials(self, session_id: int | None = None) -> list[dict]:
        """Catch trials (of one session if given) in recording order."""
        sql, args = "SELECT * FROM catch_trials", ()
        if session_id is not None:
            sql, args = sql + " WHERE session_id = ?", (session_id,)
        return [dict(r, correct=bool(r["correct"]))
                for r in self._con().execute(sql + " ORDER BY session_id, position", args)]

    def last_answer(self, session_id: int) -> dict | None:
        """The session's most recent answer: ``{"position", "catch": False, "pair", "winner"}``
        for a judgment, ``{"position", "catch": True, "mesh", "reference_left", "correct"}`` for a
        catch trial (shown before the judgment of the same position); None before the first."""
        con = self._con()
        judged = con.execute("SELECT position, mesh_a, mesh_b, winner FROM judgments WHERE"
                             " session_id = ? ORDER BY position DESC LIMIT 1",
                             (session_id,)).fetchone()
        caught = con.execute("SELECT position, mesh, reference_left, correct FROM catch_trials"
                             " WHERE session_id = ? ORDER BY position DESC LIMIT 1",
                             (session_id,)).fetchone()
        if caught is not None and (judged is None or caught["position"] > judged["position"]):
            return {"position": caught["position"], "catch": True, "mesh": caught["mesh"],
                    "reference_left": bool(caught["reference_left"]),
                    "correct": bool(caught["correct"])}
        if judged is None:
            return None
        return {"position": judged["position"], "catch": False,
                "pair": (judged["mesh_a"], judged["mesh_b"]), "winner": judged["winner"]}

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

    # ---- the study's progress -------------------------------------------------------------
    def progress(self, objects: Sequence[str], per_subject: int, idle_since: str,
                 since: str, recent: int) -> dict:
        """Live figures of the people (not simulated subjects) grading ``objects``.

        ``subjects``: started (a session of these objects) and finished (``per_subject`` of them
        complete); ``sessions`` per object: complete, active and abandoned (active, no answer
        since ``idle_since``, an ISO time); ``catch_trials``: shown, failed, sessions with a
        failure; ``judgments``: total, made since ``since`` (ISO time), and the median response
        time (ms, as screening reads it) of the ``recent`` most recent with one.
        """
        con = self._con()
        marks = ",".join("?" * len(objects))
        people = ("FROM sessions s JOIN subjects u ON u.id = s.subject_id WHERE u.simulated = 0"
                  f" AND s.object IN ({marks})")
        con.execute("BEGIN")  # one consistent snapshot
        try:
            started = con.execute(f"SELECT COUNT(DISTINCT s.subject_id) {people}",
                                  objects).fetchone()[0]
            finished = con.execute(
                f"SELECT COUNT(*) FROM (SELECT s.subject_id {people} AND s.status = 'complete'"
                " GROUP BY s.subject_id HAVING COUNT(*) >= ?)",
                (*objects, per_subject)).fetchone()[0]
            per_object = {o: {"complete": 0, "active": 0, "abandoned": 0} for o in objects}
            for obj, state, n in con.execute(
                    "SELECT object, state, COUNT(*) FROM (SELECT s.object, CASE"
                    " WHEN s.status != 'active' THEN 'complete'"
                    " WHEN MAX(s.created, COALESCE((SELECT MAX(created) FROM judgments j"
                    "   WHERE j.session_id = s.id), ''), COALESCE((SELECT MAX(created) FROM"
                    "   catch_trials c WHERE c.session_id = s.id), '')) < ? THEN 'abandoned'"
                    f" ELSE 'active' END AS state {people}) GROUP BY object, state",
                    (idle_since, *objects)):
                per_object[obj][state] += n
            shown, failed, failing = con.execute(
                "SELECT COUNT(*), COALESCE(SUM(1 - correct), 0), COUNT(DISTINCT CASE WHEN"
                " correct = 0 THEN session_id END) FROM catch_trials").fetchone()
            total = con.execute("SELECT COUNT(*) FROM judgments").fetchone()[0]
            last = con.execute("SELECT COUNT(*) FROM judgments WHERE created >= ?",
                               (since,)).fetchone()[0]
            times = [r[0] for r in con.execute(
                "SELECT response_ms FROM judgments WHERE response_ms IS NOT NULL"
                " ORDER BY id DESC LIMIT ?", (recent,))]
        finally:
            con.execute("COMMIT")
        return {"subjects": {"started": started, "finished": finished}, "sessions": per_object,
                "catch_trials": {"shown": shown, "failed": failed,
                                 "sessions_with_a_failure": failing},
                "judgments": {"total": total, "since": last,
                              "median_response_ms": statistics.median(times) if times else None,
                              "median_over": len(times)}}
