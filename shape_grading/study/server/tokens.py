"""Subject tokens: what the page sends as ``Authorization: Bearer <token>``.

A token is ``secrets.token_urlsafe(32)``; the judgment file keeps only its SHA-256 (table
``study_tokens``) with the time it was made and last used. A token unused for
``IDLE_DAYS`` days is refused and deleted, and a subject keeps its ``PER_SUBJECT`` newest tokens
(a returning participant is given a new one each time). The last use is written at most once an
hour per token, so a request costs no write.
"""
from __future__ import annotations

import datetime as _dt
import hashlib
import secrets
import sqlite3
import time

from ..store import JudgmentStore

IDLE_DAYS = 30
PER_SUBJECT = 4
TOUCH_EVERY = 3600.0  # seconds


def _now() -> _dt.datetime:
    return _dt.datetime.now(_dt.timezone.utc)


def digest(token: str) -> str:
    """The hex SHA-256 of ``token`` (what the database stores instead of the token)."""
    return hashlib.sha256(token.encode("utf-8")).hexdigest()


class Tokens:
    """The tokens of one judgment file, with the lookups cached in memory."""

    def __init__(self, store: JudgmentStore):
        self.store = store
        self._known: dict[str, tuple[int, float]] = {}  # digest -> (subject, last used, epoch s)
        self._digests: dict[str, str] = {}  # token -> digest

    @staticmethod
    def unused_since() -> str:
        """The ISO time before which a token's last use makes it stale."""
        return (_now() - _dt.timedelta(days=IDLE_DAYS)).isoformat(timespec="milliseconds")

    def issue(self, con: sqlite3.Connection, subject_id: int) -> str:
        """A new token of ``subject_id``, inside the caller's transaction (the group commit's),
        deleting the stale tokens and the subject's beyond its ``PER_SUBJECT`` newest."""
        token = secrets.token_urlsafe(32)
        JudgmentStore.insert_token(con, digest(token), subject_id)
        self.forget(JudgmentStore.expire_tokens(con, self.unused_since(), subject_id, PER_SUBJECT))
        return token

    def expire(self, con: sqlite3.Connection) -> None:
        """Delete the stale tokens (inside the caller's transaction)."""
        self.forget(JudgmentStore.expire_tokens(con, self.unused_since()))

    def forget(self, digests) -> None:
        """Drop the cached lookups of the token ``digests`` (tokens that were expired or removed)."""
        for d in digests:
            self._known.pop(d, None)

    def subject(self, token: str) -> tuple[int | None, bool]:
        """(subject of ``token`` or None when it is unknown or stale, whether its last use is
        due to be written: then :meth:`touch` it)."""
        key = self._digests.get(token)
        if key is None:
            key = digest(token)
            if len(self._digests) > 100_000:
                self._digests.clear()
            self._digests[token] = key
        known = self._known.get(key)
        if known is None:
            row = self.store.token(key)
            if row is None:
                return None, False
            known = self._known[key] = (row[0], _dt.datetime.fromisoformat(row[1]).timestamp())
        idle = time.time() - known[1]
        if idle > IDLE_DAYS * 86400:
            return None, False
        return known[0], idle > TOUCH_EVERY

    def touch(self, token: str):
        """The write (for the group commit) recording that ``token`` was used now."""
        key = digest(token)

        def write(con: sqlite3.Connection) -> None:
            JudgmentStore.touch_token(con, key)
            if key in self._known:
                self._known[key] = (self._known[key][0], time.time())
        return write
