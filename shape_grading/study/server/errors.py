"""What the study refuses, and why: the errors the study service raises.

Each message is written for the person who sees it (the page shows it as it is). The service
knows nothing of HTTP; :mod:`.app` maps each class to its status in one table.
"""
from __future__ import annotations

from ...errors import ShapeGradingError


class StudyError(ShapeGradingError):
    """A request the study cannot carry out."""


class Invalid(StudyError):
    """The request is not one the study can take (consent not accepted, unknown stimulus)."""


class Unauthorized(StudyError):
    """No valid subject or admin token."""


class Refused(StudyError):
    """The request is understood but not allowed: a returning participant's credentials do not
    match the stored ones, or the study has all the subjects it takes."""


class NotFound(StudyError):
    """The session, mesh or participant named is not there."""


class Conflict(StudyError):
    """The study's state does not allow it now (not the pair shown, a session complete)."""


class TooMany(StudyError):
    """Too many requests of this kind from one address; try again after ``retry_after`` s."""

    def __init__(self, message: str, retry_after: int):
        super().__init__(message)
        self.retry_after = retry_after


class Unavailable(StudyError):
    """The judgment database refused a write; nothing of it was stored, try again."""
