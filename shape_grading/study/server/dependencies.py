"""What the routes ask for: the study service, the authenticated participant, the operator's
token, the client's address.

The bearer token is read from the request's ``Authorization`` header here rather than declared
as a header parameter of every route: one dependency per participant route, the cheapest FastAPI
offers on the path every answer takes.
"""
from __future__ import annotations

import hmac
from typing import Annotated, NamedTuple

from fastapi import Depends, Request

from .errors import Unauthorized
from .service import StudyService


async def _service(request: Request) -> StudyService:
    return request.app.state.study


Service = Annotated[StudyService, Depends(_service)]


def _bearer(request: Request) -> str | None:
    scheme, _, token = request.headers.get("authorization", "").partition(" ")
    return token.strip() if scheme == "Bearer" else None


class Caller(NamedTuple):
    """The study and the subject whose token came with the request."""

    study: StudyService
    subject: int


async def _participant(request: Request) -> Caller:
    token = _bearer(request)
    if token is None:
        raise Unauthorized("missing 'Authorization: Bearer <token>' header")
    study = request.app.state.study
    return Caller(study, await study.authenticate(token))


Participant = Annotated[Caller, Depends(_participant)]


async def _admin(request: Request) -> None:
    token = _bearer(request)
    if token is None or not hmac.compare_digest(token.encode(),
                                                request.app.state.admin_token.encode()):
        raise Unauthorized("admin token required (Authorization: Bearer <token>)")


Admin = Depends(_admin)


async def _address(request: Request) -> str:
    """The client's address (behind ``--proxy``, the one the proxy forwarded)."""
    return request.client.host if request.client else "unknown"


Address = Annotated[str, Depends(_address)]
