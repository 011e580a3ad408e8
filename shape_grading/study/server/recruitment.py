"""Participants arriving from a recruiting platform: the URL fields each platform sends, their
checks, what a returning participant must bring, and completion codes.

A platform appends its participant fields to the study URL (Prolific:
``?PROLIFIC_PID=…&STUDY_ID=…&SESSION_ID=…``; MTurk's external question:
``?workerId=…&assignmentId=…&hitId=…``; a university panel or anything else: ``?pid=…``). The
first field is the participant ID that finds a returning participant. Every field must be present,
at most ``MAX_ID_LENGTH`` characters, and made of letters, digits, ``-`` and ``_`` only (so an
unfilled template such as ``{{%PROLIFIC_PID%}}`` is refused rather than stored).

A participant who comes back is given their own subject only with what nobody else has: on
Prolific the same PID, STUDY_ID and SESSION_ID as at their first visit (one submission); on MTurk
the same workerId and assignmentId; on the generic platform the ``pid`` and the secret the study
gave their browser at start (``SECRET_PLATFORMS``).
"""
from __future__ import annotations

import hashlib
import hmac
import re
import secrets
from typing import Mapping
from urllib.parse import quote, urlsplit

from ...errors import ShapeGradingError

PLATFORMS = {
    "prolific": ("PROLIFIC_PID", "STUDY_ID", "SESSION_ID"),
    "mturk": ("workerId", "assignmentId", "hitId"),
    "generic": ("pid",),
}
PLATFORM_NAMES = {"prolific": "Prolific", "mturk": "Amazon Mechanical Turk",
                  "generic": "the study's recruitment page"}
# the fields a returning participant must bring as they were at the first visit
CREDENTIALS = {"prolific": ("PROLIFIC_PID", "STUDY_ID", "SESSION_ID"),
               "mturk": ("workerId", "assignmentId"), "generic": ("pid",)}
SECRET_PLATFORMS = ("generic",)  # the participant also brings the secret given at start
SECRET_FIELD = "secret"
# what to do when a returning participant's fields do not match
MISMATCH = {
    "prolific": "this Prolific ID has already taken part in this study in another Prolific "
                "session; go back to Prolific and open the study from the submission you "
                "started, or message the researcher on Prolific",
    "mturk": "this worker ID has already worked on this HIT under another assignment; continue in "
             "the assignment you accepted first, or contact the requester",
    "generic": "this participant ID has already started the study in another browser; continue "
               "in the browser you started in, or ask the researcher for help",
}
MAX_ID_LENGTH = 64
_ID = re.compile(r"[A-Za-z0-9_-]+")
MTURK_PREVIEW = "ASSIGNMENT_ID_NOT_AVAILABLE"  # assignmentId while a worker only previews a HIT
CODE_ALPHABET = "ABCDEFGHJKLMNPQRSTUVWXYZ23456789"  # no 0/O, 1/I
CODE_LENGTH = 8


class ParticipantError(ShapeGradingError):
    """The study URL lacks the platform's fields or carries malformed ones."""


class PreviewOnly(ParticipantError):
    """An MTurk worker previewing the HIT (no assignment yet)."""


def participant_fields(platform: str, query: Mapping[str, str]) -> dict[str, str]:
    """The platform's fields from a URL query (or a JSON object), checked; ParticipantError else."""
    fields = {}
    for name in PLATFORMS[platform]:
        value = query.get(name)
        if value is None or value == "":
            raise ParticipantError(f"the study link lacks {name} (your {PLATFORM_NAMES[platform]} "
                                   "ID); open the study again from the platform")
        if not isinstance(value, str) or len(value) > MAX_ID_LENGTH:
            raise ParticipantError(f"{name} is longer than {MAX_ID_LENGTH} characters; open the "
                                   "study again from the platform")
        if platform == "mturk" and name == "assignmentId" and value == MTURK_PREVIEW:
            raise PreviewOnly("this is a preview of the task: accept the HIT to start the study")
        if not _ID.fullmatch(value):
            raise ParticipantError(f"{name} is malformed (only letters, digits, '-' and '_' are "
                                   "allowed); open the study again from the platform")
        fields[name] = value
    return fields


def participant_id(platform: str, fields: Mapping[str, str]) -> str:
    """The platform's participant ID among the URL ``fields`` (Prolific's PROLIFIC_PID, MTurk's
    workerId, the generic pid)."""
    return fields[PLATFORMS[platform][0]]


def new_secret() -> tuple[str, str]:
    """A resume secret for a participant of the generic platform, and its SHA-256 (stored)."""
    secret = secrets.token_urlsafe(24)
    return secret, hashlib.sha256(secret.encode()).hexdigest()


def same_participant(platform: str, stored: Mapping[str, str], given: Mapping[str, str],
                     stored_secret_sha256: str | None, given_secret: str | None) -> bool:
    """Whether a returning participant brings what they had at the first visit."""
    same = all(hmac.compare_digest(str(stored.get(k, "")).encode(), given[k].encode())
               for k in CREDENTIALS[platform])
    if platform in SECRET_PLATFORMS:
        digest = hashlib.sha256((given_secret or "").encode()).hexdigest()
        same = same and stored_secret_sha256 is not None and \
            hmac.compare_digest(digest, stored_secret_sha256) and bool(given_secret)
    return same


def new_completion_code() -> str:
    """A random completion code of ``CODE_LENGTH`` characters of ``CODE_ALPHABET``."""
    return "".join(secrets.choice(CODE_ALPHABET) for _ in range(CODE_LENGTH))


def check_completion_code(code: str) -> str:
    """``code`` if it is 1 to ``MAX_ID_LENGTH`` letters, digits, '-' or '_', else a
    ShapeGradingError naming --completion-code."""
    if not (_ID.fullmatch(code) and len(code) <= MAX_ID_LENGTH):
        raise ShapeGradingError(f"--completion-code must be 1 to {MAX_ID_LENGTH} letters, digits, "
                                f"'-' or '_', got {code!r}")
    return code


def check_completion_url(url: str) -> str:
    """An http(s) URL, optionally with ``{code}`` where the completion code goes."""
    parts = urlsplit(url.replace("{code}", "CODE"))
    if parts.scheme not in ("http", "https") or not parts.netloc:
        raise ShapeGradingError(f"--completion-url must be an http(s) URL, got {url!r}")
    return url


def completion_link(url: str, code: str) -> str:
    """The completion URL with ``{code}`` replaced by the URL-quoted ``code``."""
    return url.replace("{code}", quote(code, safe=""))
