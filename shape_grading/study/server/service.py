"""The study service: subjects, sessions, judgments and catch trials, behind the study's routes.

A subject grades the study's objects one session at a time, in the study's object list rotated
by the subject id (so objects are covered evenly), the first ``objects_per_subject`` of it; a
session is one tournament of the study's design over the object's distorted meshes
(docs/tournament.md). The service keeps each session's tournament over the meshes' public ids
(:mod:`.stimuli`; the judgment file stores the mesh names), shows the first pending pair of the
current round, or a catch pair (:meth:`StudyService.catch_pair`), and checks every answer with
the tournament's own :meth:`~shape_grading.study.tournament.SwissTournament.check`; left/right
placement is a deterministic coin flip per (session, round, pair).

Response times: the service notes when it first sends a pair (the state that shows it) and, when
the answer arrives, stores the time between as ``response_ms`` (what screening reads), beside the
page's own figure (``client_response_ms``). An answer sent again with its ``position`` after its
acknowledgment was lost is recognised (the session's most recent answer) and stored once.

Writes go through one group commit (:mod:`.groupcommit`): an answer is acknowledged only once it
is on disk. Subject state lives in memory, loaded from the judgment file at a subject's first
request: one server process per judgment file. ``lock`` makes "is this the shown pair?" and the
in-memory update atomic; it is never held while waiting for a commit. Refusals are the errors of
:mod:`.errors` (and the tournament's own), never HTTP.
"""
from __future__ import annotations

import datetime as _dt
import functools
import hashlib
import secrets
import threading
import time
from dataclasses import dataclass, field
from typing import Callable, Mapping

from ...dataset.reader import Dataset
from ...errors import ShapeGradingError
from .. import designs
from ..store import JudgmentStore
from ..tournament import MalformedChoice, SwissTournament
from . import export, recruitment
from .consent import consent_html
from .errors import Conflict, Invalid, NotFound, Refused, Unauthorized, Unavailable
from .groupcommit import GroupCommit, WriteFailed
from .limits import RateLimit
from .models import (AGE_BANDS, GENDERS, CompletionOut, ConfigOut, JudgmentIn, ProgressOut,
                     RecruitmentOut, SessionOut, StateOut, SubjectIn)
from .options import ROUNDS, StudyOptions
from .stimuli import Stimuli
from .tokens import Tokens

PROGRESS_RECENT = 1000   # the operator's median response time is over the last 1000 judgments
SWEEP_EVERY = 3600.0     # seconds between two deletions of stale tokens


@dataclass
class SubjectState:
    """What the service keeps in memory about one subject (rebuilt from the file on demand)."""

    completion_code: str | None
    sessions: list[dict]                                        # id, object, render, complete
    tournaments: dict[int, SwissTournament] = field(default_factory=dict)   # active, over ids
    catches: dict[int, dict[int, bool]] = field(default_factory=dict)       # position -> correct
    last: dict[int, tuple] = field(default_factory=dict)  # (position, pair ids, winner id)
    shown: dict[int, tuple[int, bool, float]] = field(default_factory=dict)  # position, catch, t
    listing: dict[int, list[str]] = field(default_factory=dict)  # the candidates, sorted by id
    starting: bool = False                                      # a session is being started


def _now() -> _dt.datetime:
    return _dt.datetime.now(_dt.timezone.utc)


class StudyService:
    """One study on one judgment file. ``clock``: seconds, for response times and rate limits."""

    def __init__(self, dataset_dir, db_path, options: StudyOptions,
                 clock: Callable[[], float] = time.monotonic):
        self.options, self.clock = options, clock
        self.dataset = Dataset(dataset_dir)
        self.objects = list(options.objects or self.dataset.objects)
        if len(set(self.objects)) != len(self.objects):
            raise ShapeGradingError(f"objects listed twice: {', '.join(self.objects)}")
        for obj in self.objects:
            if obj not in self.dataset.objects:
                raise ShapeGradingError(f"{self.dataset.root}: unknown object {obj!r} "
                                        f"(objects: {', '.join(self.dataset.objects)})")
            if len(self.dataset.meshes_of(obj)) < 2:
                raise ShapeGradingError(f"{self.dataset.root}: object {obj!r} has fewer than "
                                        "2 distorted meshes; nothing to compare")
        self.per_subject = min(options.objects_per_subject or len(self.objects), len(self.objects))
        self.store = JudgmentStore(db_path)
        self.stimuli = Stimuli(self.dataset, self.store, self.objects,
                               options.catch_kinds if options.catch_rate > 0 else None)
        self.tokens = Tokens(self.store)
        self.store.delete_stale_tokens(Tokens.unused_since())
        self.writer = GroupCommit(self.store)
        self.consent_html = (consent_html(options.consent, options.consent_format)
                             if options.consent is not None else None)
        n = options.max_new_subjects_per_minute
        self.limits = {} if not n else {
            kind: RateLimit(n, what, clock)
            for kind, what in (("new", "new participants"), ("resume", "returns to the study"))}
        self.lock = threading.Lock()
        self._cache: dict[int, SubjectState] = {}
        self._epoch = self.writer.epoch
        self._subjects = self.store.count_subjects()  # people, for max_subjects
        self._swept = clock()

    def close(self) -> None:
        """Stop the writer thread (the writes queued before are committed first)."""
        self.writer.close()

    # ---- what the page is told at the start ------------------------------------------------
    def config(self) -> ConfigOut:
        """What the page is told at the start: render style, objects, rounds, design, the
        demographic choices, consent and the rest of the study's options."""
        o = self.options
        return ConfigOut(
            render=o.render, objects=self.objects, rounds=ROUNDS, design=o.design,
            age_bands=list(AGE_BANDS), genders=list(GENDERS), objects_per_subject=self.per_subject,
            consent=o.consent, consent_html=self.consent_html,
            recruitment=None if o.recruitment is None else RecruitmentOut(
                platform=o.recruitment, fields=list(recruitment.PLATFORMS[o.recruitment])),
            resume_secret=o.recruitment in recruitment.SECRET_PLATFORMS,
            attention_checks=o.catch_rate > 0, min_screen_width=o.min_screen_width)

    # ---- tokens ------------------------------------------------------------------------------
    async def authenticate(self, token: str) -> int:
        """The subject of a bearer token; Unauthorized when it is unknown or stale."""
        subject, due = self.tokens.subject(token) if 0 < len(token) <= 200 else (None, False)
        if subject is None:
            raise Unauthorized("unknown token: start again from the study page")
        if due:
            await self._write(self.tokens.touch(token))
        return subject

    async def _issue(self, subject_id: int) -> str:
        return await self._write(lambda con: self.tokens.issue(con, subject_id))

    async def _write(self, fn, epoch: int | None = None):
        try:
            return await self.writer.run(fn, epoch)
        except WriteFailed as exc:
            raise Unavailable(str(exc)) from None

    async def _sweep(self) -> None:
        """Delete the stale tokens, at most once every SWEEP_EVERY seconds."""
        if self.clock() - self._swept >= SWEEP_EVERY:
            self._swept = self.clock()
            await self._write(self.tokens.expire)

    # ---- subjects ----------------------------------------------------------------------------
    def _fields(self, query: Mapping[str, str]) -> dict[str, str]:
        return recruitment.participant_fields(self.options.recruitment, query)

    def _limit(self, kind: str, address: str) -> None:
        if kind in self.limits:
            self.limits[kind].check(address)

    def _returning(self, known: dict, fields: Mapping[str, str], secret: str | None) -> int:
        """The subject of a returning participant who brings the same credentials; Refused
        (what to do) when they do not."""
        platform = self.options.recruitment
        if not recruitment.same_participant(platform, known["fields"], fields,
                                            known["secret_sha256"], secret):
            raise Refused(recruitment.MISMATCH[platform])
        return int(known["subject_id"])

    async def add_subject(self, body: SubjectIn, address: str) -> tuple[int, str, bool, str | None]:
        """A new subject, or a returning platform participant's own; (id, token, resumed,
        resume secret of a new generic participant)."""
        o = self.options
        if o.consent is not None and body.consent is not True:
            raise Invalid("the consent text must be accepted before the study starts")
        key = fields = None
        if o.recruitment is not None:
            fields = self._fields(body.participant or {})
            key = self.store.participant_key(o.recruitment,
                                             recruitment.participant_id(o.recruitment, fields))
        self._limit("new", address)
        await self._sweep()
        secret = (body.participant or {}).get(recruitment.SECRET_FIELD)
        if key is not None:
            known = self.store.participant(o.recruitment, key)
            if known is not None:  # came back (or sent the form twice): their own subject
                subject = self._returning(known, fields, secret)
                return subject, await self._issue(subject), True, None
        with self.lock:
            if o.max_subjects is not None and self._subjects >= o.max_subjects:
                raise Refused("this study has all the participants it needs; thank you for your "
                              "interest (on a recruiting platform: return the study there)")
            self._subjects += 1  # taken now, given back if the write fails
        generic = o.recruitment in recruitment.SECRET_PLATFORMS
        new_secret, secret_sha = recruitment.new_secret() if generic else (None, None)
        now = _now().isoformat(timespec="milliseconds")

        def write(con):
            if key is not None:
                row = con.execute("SELECT subject_id FROM participants WHERE platform = ? AND"
                                  " participant_key = ?", (o.recruitment, key)).fetchone()
                if row is not None:  # the same participant's form, twice at once
                    return None
            subject = JudgmentStore.insert_subject(
                con, label=None if key is None else JudgmentStore.participant_label(
                    o.recruitment, key),
                age_band=body.age_band, gender=body.gender,
                consent_at=now if o.consent is not None else None,
                completion_code=o.completion_code or recruitment.new_completion_code())
            if key is not None:
                JudgmentStore.insert_participant(con, subject, o.recruitment, key, fields,
                                                 secret_sha)
            return subject, self.tokens.issue(con, subject)

        try:
            made = await self._write(write)
        except BaseException:
            with self.lock:
                self._subjects -= 1
            raise
        if made is None:
            with self.lock:
                self._subjects -= 1
            subject = self._returning(self.store.participant(o.recruitment, key), fields, secret)
            return subject, await self._issue(subject), True, None
        return made[0], made[1], False, new_secret

    async def resume(self, query: Mapping[str, str], address: str) -> tuple[int, str]:
        """A new token for a returning platform participant: (subject, token)."""
        platform = self.options.recruitment
        if platform is None:
            raise NotFound("this study does not recruit from a platform")
        fields = self._fields(query)
        self._limit("resume", address)
        known = self.store.participant(platform, self.store.participant_key(
            platform, recruitment.participant_id(platform, fields)))
        if known is None:
            raise NotFound("no subject of this participant yet")
        subject = self._returning(known, fields, query.get(recruitment.SECRET_FIELD))
        return subject, await self._issue(subject)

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
                self._load_last(sub, s)
                if not s["complete"]:
                    sub.tournaments[s["id"]] = self._in_ids(self.store.tournament(s["id"]))
                    sub.catches[s["id"]] = {c["position"]: c["correct"]
                                            for c in self.store.catch_trials(s["id"])}
            self._cache[subject_id] = sub
        return sub

    def _in_ids(self, named: SwissTournament) -> SwissTournament:
        """The same tournament over the meshes' public ids (every design pairs by position in
        the stimulus list, never by name, so it shows the same pairs)."""
        ids = self.stimuli.ids(named.stimuli)
        t = type(named)(ids, rounds=named.rounds, seed=named.seed)
        for _, a, b, winner in named.history:
            t.record(tuple(self.stimuli.ids((a, b))), self.stimuli.id(winner))
        return t

    def _load_last(self, sub: SubjectState, session: dict) -> None:
        last = self.store.last_answer(session["id"])
        if last is None:
            return
        if last["catch"]:
            ref = self.stimuli.reference_candidate(session["object"])
            mesh = self.stimuli.id(last["mesh"])
            pair, winner = (ref, mesh), ref if last["correct"] else mesh
        else:
            pair, winner = self.stimuli.ids(last["pair"]), self.stimuli.id(last["winner"])
        sub.last[session["id"]] = (last["position"], frozenset(pair), winner)

    # ---- sessions ----------------------------------------------------------------------------
    def order_for(self, subject_id: int) -> list[str]:
        """The subject's objects: the study's list rotated by the subject id, the first
        ``per_subject`` of it."""
        k = (subject_id - 1) % len(self.objects)
        return (self.objects[k:] + self.objects[:k])[:self.per_subject]

    @staticmethod
    def active_session(mine: list[dict]) -> dict | None:
        """The subject's session not yet complete (the last such), or None."""
        active = [s for s in mine if not s["complete"]]
        return active[-1] if active else None

    def next_object(self, subject_id: int, mine: list[dict]) -> str | None:
        """The first object in the subject's order without a complete session, or None when all are
        done."""
        done = {s["object"] for s in mine if s["complete"]}
        return next((o for o in self.order_for(subject_id) if o not in done), None)

    async def start_next(self, subject_id: int) -> None:
        """Start the next object's session unless one is active; Conflict when all are done."""
        o = self.options
        with self.lock:
            sub, epoch = self._subject(subject_id), self._epoch
            if self.active_session(sub.sessions) is not None:
                return
            if sub.starting:
                raise Conflict("the next object is already being started")
            obj = self.next_object(subject_id, sub.sessions)
            if obj is None:
                raise Conflict("every object of this study is already graded")
            stimuli = [m.name for m in self.dataset.meshes_of(obj)]
            seed = self.session_seed(subject_id, obj)
            sub.starting = True
        try:
            sid = await self._write(lambda con: JudgmentStore.insert_session(
                con, subject_id, obj, stimuli, seed, render=o.render, rounds=ROUNDS,
                design=o.design), epoch)
        finally:
            sub.starting = False
        with self.lock:
            if self._epoch == epoch and self._cache.get(subject_id) is sub:
                sub.sessions.append({"id": sid, "object": obj, "render": o.render,
                                     "complete": False})
                sub.tournaments[sid] = designs.get(o.design).Session(
                    self.stimuli.ids(stimuli), rounds=ROUNDS, seed=seed)
                sub.catches[sid] = {}

    def session_seed(self, subject_id: int, obj: str) -> int:
        """The tournament seed of a new session (it also places the catch pairs)."""
        if self.options.seed is None:
            return secrets.randbelow(2**31)
        digest = hashlib.sha256(f"{self.options.seed}:{subject_id}:{obj}".encode()).digest()
        return int.from_bytes(digest[:4], "big") & 0x7FFFFFFF

    @staticmethod
    def shown(session_id: int, rnd: int, pair: tuple[str, str]) -> tuple[str, str]:
        """(left, right): the pair (mesh names) in a per-(session, round, pair) deterministic
        random order."""
        coin = hashlib.sha256(f"{session_id}:{rnd}:{pair[0]}:{pair[1]}".encode()).digest()[0] & 1
        return (pair[1], pair[0]) if coin else pair

    def _placed(self, session_id: int, rnd: int, pair: tuple[str, str]) -> tuple[str, str]:
        """:meth:`shown` of a pair of public ids (the coin is drawn from the names, so a seeded
        study places its pairs alike in every judgment file)."""
        names = tuple(map(self.stimuli.name, pair))
        return pair if self.shown(session_id, rnd, names) == names else (pair[1], pair[0])

    def catch_pair(self, session_id: int, obj: str, t: SwissTournament,
                   done: dict[int, bool]) -> tuple[str, str] | None:
        """(left, right) of the catch pair due before the session's next judgment, else None.

        Before each judgment position a catch trial is due with probability ``catch_rate``, drawn
        from a hash of the session's seed, id and position (so a reload shows the same one); its
        mesh is one of the object's level-4 meshes of a catch kind.
        """
        position = len(t.history)
        if self.options.catch_rate <= 0 or t.complete or position in done:
            return None
        digest = hashlib.sha256(f"catch:{t.seed}:{session_id}:{position}".encode()).digest()
        if int.from_bytes(digest[:8], "big") >= self.options.catch_rate * 2**64:
            return None
        strong = self.stimuli.catch[obj]
        mesh = strong[digest[8] % len(strong)]
        ref = self.stimuli.reference_candidate(obj)
        return (ref, mesh) if digest[9] & 1 else (mesh, ref)

    # ---- the state the page shows ------------------------------------------------------------
    def state(self, subject_id: int) -> StateOut:
        """What the subject sees now; a pair shown for the first time starts its clock."""
        with self.lock:
            return self._state(subject_id, self._subject(subject_id))

    def _state(self, subject_id: int, sub: SubjectState) -> StateOut:
        mine = sub.sessions
        done = sum(1 for s in mine if s["complete"])
        nxt = self.next_object(subject_id, mine)
        session = completion = None
        active = self.active_session(mine)
        if active is not None:
            sid = active["id"]
            t = sub.tournaments[sid]
            catch = self.catch_pair(sid, active["object"], t, sub.catches[sid])
            left, right = catch or self._placed(sid, t.round, t.next_pair())
            position = len(t.history)
            if sub.shown.get(sid, (None, None))[:2] != (position, catch is not None):
                sub.shown[sid] = (position, catch is not None, self.clock())
            if sid not in sub.listing:
                extra = ([self.stimuli.reference_candidate(active["object"])]
                         if self.options.catch_rate > 0 else [])
                sub.listing[sid] = sorted([*t.stimuli, *extra])
            session = SessionOut(id=sid, object=active["object"], render=active["render"],
                                 round=t.round, rounds=t.rounds, judged=position,
                                 total=t.rounds * (len(t.stimuli) // 2),
                                 stimuli=sub.listing[sid], left=left, right=right)
        elif nxt is None:
            code = sub.completion_code or self.options.completion_code
            url = self.options.completion_url
            completion = CompletionOut(code=code, url=recruitment.completion_link(url, code)
                                       if url and code else None)
        return StateOut(subject=subject_id, render=self.options.render,
                        objects_total=self.per_subject, objects_done=done, next_object=nxt,
                        session=session, completion=completion)

    # ---- answers -----------------------------------------------------------------------------
    async def judge(self, subject_id: int, j: JudgmentIn) -> StateOut:
        """Record one answer to the pair shown (a catch pair's apart from the tournament)."""
        received = self.clock()
        sid, pair = j.session, tuple(j.pair)
        with self.lock:
            sub, epoch = self._subject(subject_id), self._epoch
            if sid not in {s["id"] for s in sub.sessions}:
                raise NotFound(f"session {sid} is not a session of this subject")
            if j.position is not None and sub.last.get(sid) == (j.position, frozenset(pair),
                                                                  j.winner):
                write = None  # sent again after a lost acknowledgment: stored already
            else:
                write = self._answer(sub, sid, pair, j, received)
        # a repeated answer is acknowledged once its first sending is on disk
        await self._write(write or _nothing, epoch)
        return self.state(subject_id)

    def _answer(self, sub: SubjectState, sid: int, pair: tuple[str, str], j: JudgmentIn,
                received: float):
        """Check an answer against the session, update the in-memory state and return its write
        (call with ``lock`` held)."""
        active = self.active_session(sub.sessions)
        if active is None or active["id"] != sid:
            raise Conflict(f"session {sid} is complete; no more judgments")
        t = sub.tournaments[sid]
        position = len(t.history)
        if j.position is not None and j.position != position:
            raise Conflict(f"this answer is for judgment {j.position + 1}, but the session is at "
                           f"judgment {position + 1}")
        if j.round != t.round:
            raise Conflict(f"round {j.round} is not the current round ({t.round})")
        catch = self.catch_pair(sid, active["object"], t, sub.catches[sid])
        shown = sub.shown.get(sid)
        ms = (round(1000 * (received - shown[2]), 1)  # to 0.1 ms
              if shown and shown[:2] == (position, catch is not None) else None)
        if catch is not None and set(pair) == set(catch):
            if j.winner not in pair:
                raise MalformedChoice(f"winner {j.winner!r} is not in the pair {list(pair)}")
            ref = self.stimuli.reference_candidate(active["object"])
            mesh = catch[1] if catch[0] == ref else catch[0]
            correct = j.winner == ref
            sub.catches[sid][position] = correct
            write = functools.partial(
                JudgmentStore.insert_catch, session_id=sid, position=position,
                mesh=self.stimuli.name(mesh), reference_left=catch[0] == ref,
                winner=f"{active['object']}_reference" if correct else self.stimuli.name(mesh),
                correct=correct, response_ms=ms, client_response_ms=j.response_ms)
        else:
            oriented = t.next_pair()
            if catch is not None or set(pair) != set(oriented):
                t.check(pair, j.winner)  # the tournament's own refusal, when it has one
                raise Conflict(f"pair {list(pair)} is not the current pair")
            rnd = t.round
            t.record(oriented, j.winner)  # checked by the tournament's own rules
            if t.complete:
                active["complete"] = True
                del sub.tournaments[sid], sub.catches[sid]
            write = functools.partial(
                JudgmentStore.insert_judgment, session_id=sid, rnd=rnd, position=position,
                pair=tuple(map(self.stimuli.name, oriented)), winner=self.stimuli.name(j.winner),
                response_ms=ms, completes=t.complete, client_response_ms=j.response_ms)
        sub.last[sid] = (position, frozenset(pair), j.winner)
        sub.shown.pop(sid, None)
        return write

    # ---- the operator's view -----------------------------------------------------------------
    def progress(self) -> ProgressOut:
        """Live figures for the admin page (read from the judgment file)."""
        o, now = self.options, _now()
        p = self.store.progress(
            self.objects, self.per_subject,
            idle_since=(now - _dt.timedelta(minutes=o.abandon_after)).isoformat(
                timespec="milliseconds"),
            since=(now - _dt.timedelta(minutes=1)).isoformat(timespec="milliseconds"),
            recent=PROGRESS_RECENT)
        judgments = dict(p["judgments"])
        judgments["last_minute"] = judgments.pop("since")
        return ProgressOut(
            subjects=p["subjects"], objects_per_subject=self.per_subject,
            target_sessions=o.target_sessions, abandon_after_minutes=o.abandon_after,
            objects=[dict(counts, object=obj, target=o.target_sessions)
                     for obj, counts in p["sessions"].items()],
            catch_trials=p["catch_trials"], judgments=judgments, recruitment=o.recruitment,
            catch_rate=o.catch_rate, time=now.isoformat(timespec="seconds"))

    def participants(self) -> list[dict]:
        """Every platform participant with the raw IDs, objects done and whether finished."""
        done: dict[int, int] = {}
        for s in self.store.sessions():
            if s["complete"] and s["object"] in self.objects:
                done[s["subject_id"]] = done.get(s["subject_id"], 0) + 1
        return [dict(p, objects_done=done.get(p["subject_id"], 0),
                     finished=done.get(p["subject_id"], 0) >= self.per_subject)
                for p in self.store.participants()]

    def export(self) -> bytes:
        """The admin export as a ZIP file's bytes (published per-subject files and human scores)."""
        return export.zip_bytes(self.store, self.dataset.root)


def _nothing(con) -> None:
    """A write that writes nothing: waiting for it waits for the writes queued before it."""
