"""The study page and the admin page (the static files they load are mounted by the app)."""
from __future__ import annotations

import html
from importlib import resources
from pathlib import Path

from fastapi import APIRouter, Request
from fastapi.responses import FileResponse, HTMLResponse

from .. import recruitment
from ..dependencies import Service

# package data of shape_grading.study, found through the package (an installed wheel or a checkout)
STATIC = Path(str(resources.files("shape_grading.study").joinpath("static")))

router = APIRouter(include_in_schema=False)


def _sentence(exc: Exception) -> str:
    text = str(exc)
    return text[:1].upper() + text[1:] + "."


def notice_page(title: str, text: str, status: int) -> HTMLResponse:
    """A small page saying why the study cannot start (escaped text, the study's style)."""
    body = (f"<!doctype html><html lang='en'><head><meta charset='utf-8'><title>"
            f"{html.escape(title)}</title><link rel='stylesheet' href='/static/study.css'></head>"
            f"<body data-phase='notice'><main class='notice panel'><h1>{html.escape(title)}</h1>"
            f"<p id='notice'>{html.escape(text)}</p></main></body></html>")
    return HTMLResponse(body, status_code=status, headers={"Cache-Control": "no-store"})


@router.get("/")
def index(request: Request, service: Service):
    platform = service.options.recruitment
    if platform is not None:
        try:
            recruitment.participant_fields(platform, request.query_params)
        except recruitment.PreviewOnly as exc:
            return notice_page("Preview", _sentence(exc), 200)
        except recruitment.ParticipantError as exc:
            return notice_page("This study link is not complete", _sentence(exc), 400)
    return FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-cache"})


@router.get("/admin")
def admin_page():
    return FileResponse(STATIC / "admin.html", headers={"Cache-Control": "no-cache"})
