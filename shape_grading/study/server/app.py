"""The study's web application (FastAPI): the routers, the middlewares, and the one table that
turns the study's refusals into HTTP.

A subject is a browser: ``POST /api/subjects`` creates a subject and returns an unguessable
token (:mod:`.tokens`) that the page keeps in ``localStorage`` and sends as ``Authorization:
Bearer <token>``. With a recruiting platform the page sends the platform's URL fields;
``POST /api/resume`` gives a returning participant a token of their own subject when they bring
the credentials of their first visit (:mod:`.recruitment`). What a session shows and accepts is
the study service's (:mod:`.service`).

Errors: every bad request gets a 4xx JSON ``{"error": message}`` (:data:`STATUS`); a body over
16 KiB is refused with 413 as it arrives (:class:`.middleware.BodyLimit`).
"""
from __future__ import annotations

import secrets
import time
from typing import Callable

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import HTTPException
from starlette.middleware.trustedhost import TrustedHostMiddleware

from ...errors import ShapeGradingError
from ...fileio import OutputError
from .. import designs
from ..tournament import MalformedChoice, TournamentError
from .errors import Conflict, Invalid, NotFound, Refused, TooMany, Unauthorized, Unavailable
from .export import NothingToExport
from .middleware import BodyLimit, SecurityHeaders
from .options import StudyOptions
from .routers import admin, meshes, pages, participant
from .routers.pages import STATIC
from .service import StudyService

MAX_BODY_BYTES = 16 * 1024

# The study's refusals as HTTP statuses, most specific first (any other ShapeGradingError: 400).
STATUS: dict[type[Exception], int] = {
    Invalid: 400, MalformedChoice: 400, Unauthorized: 401, Refused: 403, NotFound: 404,
    Conflict: 409, NothingToExport: 409, TournamentError: 409, TooMany: 429, Unavailable: 503,
    OutputError: 507,  # a full disk under the export's temporary folder
    ShapeGradingError: 400,
}


def _error(status: int, message: str, headers=None) -> JSONResponse:
    return JSONResponse({"error": message}, status_code=status, headers=headers)


async def _refused(request: Request, exc: Exception) -> JSONResponse:
    status = next(code for cls, code in STATUS.items() if isinstance(exc, cls))
    retry = {"Retry-After": str(exc.retry_after)} if isinstance(exc, TooMany) else None
    return _error(status, str(exc), retry)


async def _invalid(request: Request, exc: RequestValidationError) -> JSONResponse:
    parts = []
    for e in exc.errors():
        if e.get("type") == "json_invalid":
            parts.append(f"request body is not valid JSON ({e.get('ctx', {}).get('error', '?')})")
            continue
        where = ".".join(str(x) for x in e.get("loc", ()) if x != "body") or "body"
        parts.append(f"{where}: {e.get('msg', 'invalid')}")
    return _error(422, "; ".join(parts) or "invalid request")


async def _http(request: Request, exc: HTTPException) -> JSONResponse:
    return _error(exc.status_code, str(exc.detail))


def create_app(dataset_dir, db_path, objects=None, render="diffuse", admin_token=None,
               allowed_hosts=None, design=designs.DEFAULT,
               clock: Callable[[], float] = time.monotonic, **study_options) -> FastAPI:
    """The study's FastAPI app; ``app.state.admin_token`` guards ``/api/admin/*``.

    ``allowed_hosts``: Host header names accepted (others get 400), which stops DNS-rebinding
    pages from reaching a loopback-bound study and, behind a reverse proxy, requests for other
    names; None accepts any host. ``study_options``: the other fields of
    :class:`.options.StudyOptions`. ``clock``: seconds, for the measured response times and the
    rate limits (a simulation passes its own).
    """
    options = StudyOptions(objects=objects, render=render, design=design, **study_options)
    service = StudyService(dataset_dir, db_path, options, clock=clock)
    app = FastAPI(title="Shape Grading study", docs_url=None, redoc_url=None, openapi_url=None,
                  on_shutdown=[service.close])
    app.state.study = service
    app.state.admin_token = admin_token or secrets.token_urlsafe(32)
    for cls in STATUS:
        app.add_exception_handler(cls, _refused)
    app.add_exception_handler(RequestValidationError, _invalid)
    app.add_exception_handler(HTTPException, _http)
    for module in (participant, meshes, pages, admin):  # the most requested first
        app.include_router(module.router)
    app.mount("/static", StaticFiles(directory=STATIC), name="static")
    if allowed_hosts is not None:
        app.add_middleware(TrustedHostMiddleware, allowed_hosts=list(allowed_hosts))
    app.add_middleware(SecurityHeaders)
    app.add_middleware(BodyLimit, max_bytes=MAX_BODY_BYTES)  # outermost: before any body read
    return app
