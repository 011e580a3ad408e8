"""Simulated subjects driving the real study server over real HTTP, and the check of what the
judgment file holds afterwards (benchmarks/bench_study.py, tests/test_study_load.py).

Each simulated subject is one browser running static/study.js: it loads the page (``/``, its
three static files), ``GET /api/config``, ``POST /api/subjects``, ``POST /api/sessions``,
fetches the reference and every candidate of its session once (``/api/reference/{object}``,
``/api/mesh/{id}``, as the page's mesh cache does), then answers ``POST /api/judgments`` for the
pair shown until its session is complete. Like the page it sends an answer whose acknowledgment
was lost (the connection failed) again, with its ``position``, until it is answered; after a
refused answer it resynchronises with ``GET /api/state``. Choices follow the distortion level
(the lower level wins, :class:`helpers.study_data.Oracle`), with 10 % random flips.

All subjects run in one asyncio event loop on a minimal keep-alive HTTP/1.1 client
(:class:`Http`), so that the load client costs little CPU beside the server on the same cores.
"""
from __future__ import annotations

import asyncio
import io
import json
import math
import os
import random
import sqlite3
import statistics
import tempfile
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import httpx

from helpers.study_data import Oracle
from helpers.study_server import StudyServer, free_port

PAUSE = 0.05           # between retries while the server is away
PAGE = ("/", "/static/study.js", "/static/viewer.js", "/static/study.css")
THINK_MEDIAN, THINK_SIGMA = 3.0, 0.7   # seconds; lognormal think time of the people phase
# the server as the benchmark runs it: no limit on new subjects from its one address
SERVER_OPTIONS = ("--max-new-subjects-per-minute", "0")


@dataclass
class Posted:
    """One judgment a subject sent (``sends`` times: again after each lost acknowledgment), and
    what became of it."""

    session: int
    round: int
    pair: tuple[str, str]
    winner: str
    outcome: str  # "acked" (2xx), "refused" (4xx) or "unknown" (never answered)
    sends: int = 1


@dataclass
class Subject:
    index: int
    id: int | None = None
    token: str | None = None
    posted: list[Posted] = field(default_factory=list)
    latencies: list[float] = field(default_factory=list)
    transport_errors: int = 0
    first_sent: float | None = None
    last_answer: float | None = None
    think: bool = False               # pause like a person before each choice
    max_judgments: int | None = None  # stop after this many acknowledged judgments


class Shared:
    """What every subject reads (the oracle of the study's mesh ids) and the counters they
    update (one event loop: no locking needed)."""

    def __init__(self, oracle: Oracle, patience: float = 7200):
        self.oracle = oracle
        self.acked = 0
        self.deadline = time.monotonic() + patience  # give up only on a server gone for good


class ServerError(AssertionError):
    """The server answered 5xx or something the page could not handle."""


class Answer:
    """An HTTP answer: status, body, and the request it answers."""

    def __init__(self, method: str, path: str, status_code: int, content: bytes):
        self.method, self.path, self.status_code, self.content = method, path, status_code, content

    @property
    def is_success(self) -> bool:
        return 200 <= self.status_code < 300

    @property
    def text(self) -> str:
        return self.content.decode("utf-8", "replace")

    def json(self):
        return json.loads(self.content)

    def __str__(self) -> str:
        return f"{self.method} {self.path}: {self.status_code} {self.text[:300]}"


class _ClosedBeforeAnswer(Exception):
    """The connection closed (or was reset) before any byte of the answer arrived."""


class Http:
    """One keep-alive HTTP/1.1 connection to the server (bodies with Content-Length only, as
    uvicorn sends them); a lost connection raises httpx.TransportError and is reopened by the
    next request."""

    def __init__(self, url: str):
        host, port = url.removeprefix("http://").rsplit(":", 1)
        self.host, self.port = host, int(port)
        self.reader = self.writer = None

    async def request(self, method: str, path: str, body: bytes = b"", headers=None) -> Answer:
        """Send one request; a kept-alive connection the server has closed meanwhile (uvicorn
        closes idle ones after 5 s) is replaced first, and a request that met such a close
        before any byte of an answer is sent once more on a new connection, as browsers do."""
        reused = self.writer is not None
        if reused and self.reader.at_eof():
            self.close()
            reused = False
        for attempt in (1, 2):
            try:
                return await self._send(method, path, body, headers)
            except _ClosedBeforeAnswer as exc:
                if not reused or attempt == 2:
                    raise httpx.TransportError(f"{method} {path}: {exc}") from None

    async def _send(self, method: str, path: str, body: bytes, headers) -> Answer:
        try:
            if self.writer is None:
                self.reader, self.writer = await asyncio.open_connection(self.host, self.port)
            head = [f"{method} {path} HTTP/1.1", f"Host: {self.host}:{self.port}",
                    f"Content-Length: {len(body)}"]
            if body:
                head.append("Content-Type: application/json")
            head += [f"{k}: {v}" for k, v in (headers or {}).items()]
            self.writer.write(("\r\n".join(head) + "\r\n\r\n").encode() + body)
            try:
                raw = await self.reader.readuntil(b"\r\n\r\n")
            except asyncio.IncompleteReadError as exc:
                if exc.partial:
                    raise
                self.close()
                raise _ClosedBeforeAnswer("connection closed before an answer") from None
            lines = raw.decode("latin-1").split("\r\n")
            status = int(lines[0].split(" ", 2)[1])
            fields = {k.strip().lower(): v.strip() for k, _, v in
                      (line.partition(":") for line in lines[1:] if line)}
            if "content-length" not in fields:
                raise ServerError(f"{method} {path}: answer without Content-Length")
            content = await self.reader.readexactly(int(fields["content-length"]))
            if fields.get("connection", "").lower() == "close":
                self.close()
            return Answer(method, path, status, content)
        except (ConnectionResetError, BrokenPipeError) as exc:
            self.close()
            raise _ClosedBeforeAnswer(repr(exc)) from None
        except (OSError, asyncio.IncompleteReadError, asyncio.LimitOverrunError, ValueError) as exc:
            self.close()
            raise httpx.TransportError(f"{method} {path}: {exc!r}") from None

    async def get(self, path: str, headers=None) -> Answer:
        return await self.request("GET", path, headers=headers)

    async def post(self, path: str, json=None, headers=None) -> Answer:  # noqa: A002 - as httpx
        return await self.request("POST", path, b"" if json is None else _dumps(json), headers)

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
        self.reader = self.writer = None


def _dumps(value) -> bytes:
    return json.dumps(value, separators=(",", ":")).encode()


async def _retrying(subject: Subject, shared: Shared, send) -> Answer:
    """``send()`` until it gets an answer (the server may be down for a while); 5xx is fatal."""
    while True:
        if time.monotonic() > shared.deadline:
            raise TimeoutError(f"subject {subject.index}: the server stayed away")
        try:
            r = await send()
        except httpx.TransportError:
            subject.transport_errors += 1
            await asyncio.sleep(PAUSE)
            continue
        if r.status_code >= 500:
            raise ServerError(str(r))
        return r


def _ok(r: Answer) -> dict:
    if not r.is_success:
        raise ServerError(str(r))
    return r.json()


async def run_subject(url: str, subject: Subject, shared: Shared, sessions_wanted: int = 1,
                      flip: float = 0.1) -> None:
    """One browser, as static/study.js drives the API, until ``sessions_wanted`` are complete."""
    rng = random.Random(subject.index)
    client = Http(url)
    try:
        for path in PAGE:
            _ok_page = await _retrying(subject, shared, lambda p=path: client.get(p))
            if not _ok_page.is_success:
                raise ServerError(f"GET {path}: {_ok_page.status_code}")
        _ok(await _retrying(subject, shared, lambda: client.get("/api/config")))
        body = {"age_band": rng.choice(["18-24", "25-34", None]), "gender": None}
        while subject.token is None:
            try:
                r = await client.post("/api/subjects", json=body)
            except httpx.TransportError:  # no answer: no token; the page would start again
                subject.transport_errors += 1
                await asyncio.sleep(PAUSE)
                continue
            created = _ok(r)
            subject.token, subject.id = created["token"], created["subject"]
        auth = {"Authorization": f"Bearer {subject.token}"}
        state = _ok(await _retrying(subject, shared,
                                    lambda: client.post("/api/sessions", headers=auth)))
        fetched: set[int] = set()
        while True:
            s = state["session"]
            if s is None:
                if state["objects_done"] >= sessions_wanted or state["next_object"] is None:
                    return
                state = _ok(await _retrying(subject, shared,
                                            lambda: client.post("/api/sessions", headers=auth)))
                continue
            if s["id"] not in fetched:
                paths = [f"/api/reference/{s['object']}"] + [f"/api/mesh/{m}" for m in s["stimuli"]]
                for path in paths:
                    got = await _retrying(subject, shared, lambda p=path: client.get(p))
                    if got.status_code != 200 or not got.content:
                        raise ServerError(f"GET {path}: {got.status_code}")
                fetched.add(s["id"])
            if subject.max_judgments is not None and len(subject.latencies) >= subject.max_judgments:
                return
            left, right = s["left"], s["right"]
            better = shared.oracle.better(left, right)
            winner = better if rng.random() >= flip else (right if better == left else left)
            think = rng.lognormvariate(math.log(THINK_MEDIAN), THINK_SIGMA)
            if subject.think:
                await asyncio.sleep(think)
            judgment = {"session": s["id"], "round": s["round"], "pair": [left, right],
                        "winner": winner, "response_ms": round(1000 * think),
                        "position": s["judged"]}
            posted = Posted(s["id"], s["round"], (left, right), winner, "unknown", sends=0)
            subject.posted.append(posted)
            while True:  # sent again, as the page does, until it is answered
                if time.monotonic() > shared.deadline:
                    raise TimeoutError(f"subject {subject.index}: the server stayed away")
                sent = time.perf_counter()
                subject.first_sent = subject.first_sent or sent
                posted.sends += 1
                try:
                    r = await client.post("/api/judgments", json=judgment, headers=auth)
                    break
                except httpx.TransportError:
                    subject.transport_errors += 1
                    await asyncio.sleep(PAUSE)
            answered = time.perf_counter()
            if r.is_success:
                posted.outcome = "acked"
                subject.latencies.append(answered - sent)
                subject.last_answer = answered
                shared.acked += 1
                state = r.json()
            elif r.status_code in (400, 404, 409):
                posted.outcome = "refused"
                state = _ok(await _retrying(subject, shared,
                                            lambda: client.get("/api/state", headers=auth)))
            else:
                raise ServerError(str(r))
    finally:
        client.close()


async def _killer(server: StudyServer, shared: Shared, at: int, record: dict) -> None:
    while shared.acked < at:
        await asyncio.sleep(0.002)
    server.kill()
    record["killed_after_acked"] = shared.acked
    record["killed_at"] = time.perf_counter()
    await asyncio.sleep(0.3)  # subjects meet a closed port for a while
    record["restart_seconds"] = await asyncio.to_thread(server.start)


async def _drive(url: str, subjects: list[Subject], shared: Shared, killer=None) -> None:
    tasks = [asyncio.create_task(run_subject(url, s, shared)) for s in subjects]
    if killer is not None:
        tasks.append(asyncio.create_task(killer))
    try:
        await asyncio.gather(*tasks)
    except BaseException:
        for t in tasks:
            t.cancel()
        raise


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` so far (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def run_phase(dataset: Path, work: Path, n_subjects: int, kill_at: float | None = None,
              judgments_per_session: int = 84, think: bool = False,
              max_judgments: int | None = None) -> dict:
    """One phase on a fresh database; returns its figures (and the verification when killed)."""
    work.mkdir(parents=True, exist_ok=True)
    db = work / "judgments.sqlite"
    for stale in (db, db.with_name(db.name + "-wal"), db.with_name(db.name + "-shm")):
        stale.unlink(missing_ok=True)  # a fresh database, also in a reused --work folder
    server = StudyServer(dataset, db, free_port(), work, SERVER_OPTIONS)
    record: dict = {"subjects": n_subjects, "startup_seconds": server.start(),
                    "load_average_start": os.getloadavg()[0]}
    subjects = [Subject(i, think=think, max_judgments=max_judgments) for i in range(n_subjects)]
    shared = Shared(Oracle(db, dataset))
    killer = None
    if kill_at is not None:
        at = max(1, int(kill_at * n_subjects * judgments_per_session))
        killer = _killer(server, shared, at, record)
    began = time.perf_counter()
    server_cpu, client_cpu = cpu_seconds(server.proc.pid), time.process_time()
    try:
        asyncio.run(_drive(server.url, subjects, shared, killer))
        record["wall_seconds"] = time.perf_counter() - began
        record["client_cpu_seconds"] = time.process_time() - client_cpu
        if kill_at is None:  # a killed server's CPU time is gone with it
            record["server_cpu_seconds"] = cpu_seconds(server.proc.pid) - server_cpu
        record["load_average_end"] = os.getloadavg()[0]
        latencies = sorted(x for s in subjects for x in s.latencies)
        first = min(s.first_sent for s in subjects if s.first_sent)
        last = max(s.last_answer for s in subjects if s.last_answer)
        record.update({
            "acked": len(latencies),
            "judgments_per_second": len(latencies) / (last - first),
            "p50_ms": 1000 * statistics.median(latencies),
            "p95_ms": 1000 * _quantile(latencies, 0.95),
            "max_ms": 1000 * latencies[-1],
            "transport_errors": sum(s.transport_errors for s in subjects),
        })
        if kill_at is not None:
            record.update(verify(db, dataset, subjects, export(server), judgments_per_session))
        if think:
            con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
            for column in ("response_ms", "client_response_ms"):
                stored = [r[0] for r in con.execute(f"SELECT {column} FROM judgments"
                                                    f" WHERE {column} IS NOT NULL")]
                record[f"stored_{column}"] = {"median": statistics.median(stored),
                                              "p5": _quantile(stored, 0.05),
                                              "p95": _quantile(stored, 0.95)}
            con.close()
    finally:
        server.stop()
    return record


def _quantile(values, q: float) -> float:
    values = sorted(values)
    return values[min(len(values) - 1, int(q * len(values)))]


def export(server: StudyServer) -> bytes:
    r = httpx.get(server.url + "/api/admin/export", timeout=300,
                  headers={"Authorization": f"Bearer {server.token}"})
    if r.status_code != 200:
        raise ServerError(f"GET /api/admin/export: {r.status_code} {r.text}")
    return r.content


def verify(db: Path, dataset: Path, subjects: list[Subject], archive: bytes,
           judgments_per_session: int = 84) -> dict:
    """Acknowledged judgments kept / lost / duplicated, answers sent again stored once, sessions
    checked, export against database."""
    from shape_grading.study.scores import compute_scores, write_scores
    from shape_grading.study.store import JudgmentStore

    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    integrity = con.execute("PRAGMA integrity_check").fetchone()[0]
    rows = con.execute("SELECT session_id, round, position, mesh_a, mesh_b, winner FROM judgments"
                       " ORDER BY session_id, position").fetchall()
    sessions = {sid: (subject, obj, json.loads(stimuli), status) for sid, subject, obj, stimuli, status
                in con.execute("SELECT id, subject_id, object, stimuli, status FROM sessions")}
    subject_rows = con.execute("SELECT COUNT(*) FROM subjects").fetchone()[0]
    con.close()
    stored: dict[tuple, list[str]] = {}
    by_session: dict[int, list[tuple]] = {}
    for sid, rnd, pos, a, b, w in rows:
        stored.setdefault((sid, rnd, frozenset((a, b))), []).append(w)
        by_session.setdefault(sid, []).append((pos, rnd, a, b, w))

    posted = [p for s in subjects for p in s.posted]
    acked = [p for p in posted if p.outcome == "acked"]
    unknown = [p for p in posted if p.outcome == "unknown"]
    resent = [p for p in acked if p.sends > 1]
    oracle = Oracle(db, dataset)  # the subjects posted public ids, the file holds mesh names
    for p in posted:
        p.pair, p.winner = tuple(map(oracle.name, p.pair)), oracle.name(p.winner)
    keys = lambda p: (p.session, p.round, frozenset(p.pair))  # noqa: E731
    kept = sum(1 for p in acked if stored.get(keys(p)) == [p.winner])
    lost = sum(1 for p in acked if keys(p) not in stored)
    duplicated = sum(1 for p in acked if len(stored.get(keys(p), [])) > 1)
    changed = sum(1 for p in acked if keys(p) in stored and p.winner not in stored[keys(p)])
    # an unanswered judgment was committed if it is stored and no later send of it was answered
    # (after a resync the page sends the same pair again when the first send was lost)
    acked_keys = {keys(p) for p in acked}
    unknown_committed = sum(1 for p in unknown if keys(p) in stored and keys(p) not in acked_keys)
    sent_keys = {keys(p) for p in posted if p.outcome in ("acked", "unknown")}
    phantom = sum(1 for k in stored if k not in sent_keys)

    ours = {s.id for s in subjects}
    store = JudgmentStore(db)
    corrupted = []
    for sid, (subject, obj, stimuli, status) in sessions.items():
        if subject not in ours:
            continue
        js = by_session.get(sid, [])
        problems = []
        if status != "complete":
            problems.append(f"status {status}")
        if [j[0] for j in js] != list(range(judgments_per_session)):
            problems.append(f"positions {[j[0] for j in js][:5]}... ({len(js)} judgments)")
        if len({(j[1], frozenset(j[2:4])) for j in js}) != len(js):
            problems.append("a pair judged twice")
        try:
            if not store.tournament(sid).complete:
                problems.append("tournament not complete")
        except Exception as exc:  # noqa: BLE001 - any failure to replay is corruption
            problems.append(f"replay fails: {exc}")
        if problems:
            corrupted.append((sid, problems))

    # the export: one file per complete session, points as counted from the stored judgments
    with zipfile.ZipFile(io.BytesIO(archive)) as z:
        names = z.namelist()
        exported = {n: json.loads(z.read(n)) for n in names if n.startswith("subjects/")}
        export_csv = z.read("human/human_scores.csv")
        export_stats = z.read("human/user_study_stats.json")
    counted: dict[tuple[str, str], dict] = {}
    for sid, (subject, obj, stimuli, status) in sessions.items():
        wins = {m[len(obj) + 1:]: 0 for m in stimuli}
        for _, _, _, _, w in by_session.get(sid, []):
            wins[w[len(obj) + 1:]] += 1
        counted[(obj, f"subject{subject}")] = wins
    export_mismatch, seen = [], set()
    for name, points in exported.items():
        obj, _, user = Path(name).name.split("_")[:3]
        if (obj, user) in seen or counted.get((obj, user)) != points:
            export_mismatch.append(name)
        seen.add((obj, user))
    complete = sum(1 for v in sessions.values() if v[3] == "complete")
    with tempfile.TemporaryDirectory() as tmp:
        paths = write_scores(compute_scores(store, dataset), tmp)
        scores_equal = (Path(paths[0]).read_bytes() == export_csv
                        and Path(paths[1]).read_bytes() == export_stats)
    store.close()
    return {"integrity": integrity, "acked_kept": kept, "acked_lost": lost,
            "acked_duplicated": duplicated, "acked_changed": changed,
            "in_flight_at_kill": len(unknown), "in_flight_committed": unknown_committed,
            "resent": len(resent),
            "resent_stored_once": sum(1 for p in resent if stored.get(keys(p)) == [p.winner]),
            "phantom_judgments": phantom, "refused": sum(p.outcome == "refused" for p in posted),
            "sessions": len([s for s in sessions.values() if s[0] in ours]),
            "corrupted_sessions": corrupted, "subjects_in_db": subject_rows,
            "exported_files": len(exported), "complete_sessions": complete,
            "export_mismatches": export_mismatch, "scores_equal": scores_equal}


def summary(name: str, r: dict) -> str:
    downtime = " (restart included)" if "acked_kept" in r else ""
    line = (f"{name}: {r['subjects']} subjects, {r['acked']} judgments acknowledged in "
            f"{r['wall_seconds']:.1f} s, {r['judgments_per_second']:.0f} judgments/s{downtime}, "
            f"p50 {r['p50_ms']:.0f} ms, p95 {r['p95_ms']:.0f} ms (max {r['max_ms']:.0f} ms); "
            f"CPU per judgment: client {1000 * r['client_cpu_seconds'] / r['acked']:.2f} ms"
            + (f", server {1000 * r['server_cpu_seconds'] / r['acked']:.2f} ms"
               if "server_cpu_seconds" in r else "")
            + f"; load average {r['load_average_start']:.2f} -> {r['load_average_end']:.2f}")
    if "stored_response_ms" in r:
        t, c = r["stored_response_ms"], r["stored_client_response_ms"]
        line += (f"\n  response times measured by the server (think time + round trip): median "
                 f"{t['median']:.0f} ms, p5 {t['p5']:.0f} ms, p95 {t['p95']:.0f} ms; as the "
                 f"subjects reported them (think times): median {c['median']:.0f} ms, "
                 f"p5 {c['p5']:.0f} ms, p95 {c['p95']:.0f} ms")
    if "acked_kept" in r:
        line += (f"\n  SIGKILL after {r['killed_after_acked']} acknowledged, restarted in "
                 f"{r['restart_seconds']:.1f} s: acknowledged kept {r['acked_kept']} / lost "
                 f"{r['acked_lost']} / duplicated {r['acked_duplicated']}; sent again after a "
                 f"lost acknowledgment {r['resent']} ({r['resent_stored_once']} stored once); "
                 f"never answered {r['in_flight_at_kill']}; corrupted "
                 f"sessions {len(r['corrupted_sessions'])}; export = database: "
                 f"{not r['export_mismatches'] and r['exported_files'] == r['complete_sessions']};"
                 f" scores = recomputed: {r['scores_equal']}; integrity {r['integrity']}")
    return line
