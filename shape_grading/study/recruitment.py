"""Participants arriving from a recruiting platform: the URL fields each platform sends, their
checks, and completion codes.

A platform appends its participant fields to the study URL (Prolific:
``?PROLIFIC_PID=…&STUDY_ID=…&SESSION_ID=…``; MTurk's external question:
``?workerId=…&assignmentId=…&hitId=…``; a university panel or anything else: ``?pid=…``). The
first field is the participant ID that finds a returning participant. Every field must be present,
at most ``MAX_ID_LENGTH`` characters, and made of letters, digits, ``-`` and ``_`` only (so an
unfilled template such as ``{{%PROLIFIC_PID%}}`` is refused rather than stored).
"""
from __future__ import annotations

import re
import secrets
from typing import Mapping
from urllib.parse import quote, urlsplit

from ..errors import ShapeGradingError

PLATFORMS = {
    "prolific": ("PROLIFIC_PID", "STUDY_ID", "SESSION_ID"),
    "mturk": ("workerId", "assignmentId", "hitId"),
    "generic": ("pid",),
}
PLATFORM_NAMES = {"prolific": "Prolific", "mturk": "Amazon Mechanical Turk",
                  "generic": "the study's recruitment page"}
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
    return fields[PLATFORMS[platform][0]]


def new_completion_code() -> str:
    return "".join(secrets.choice(CODE_ALPHABET) for _ in range(CODE_LENGTH))


def check_completion_code(code: str) -> str:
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
    return url.replace("{code}", quote(code, safe=""))
