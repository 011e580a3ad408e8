"""The operator's API, behind the admin token: progress, sessions, participants, the export."""
from __future__ import annotations

from fastapi import APIRouter
from fastapi.responses import Response

from ..dependencies import Admin, Service
from ..models import ParticipantsOut, ProgressOut, SessionsOut

router = APIRouter(prefix="/api/admin", dependencies=[Admin])


@router.get("/progress")
def progress(service: Service) -> ProgressOut:
    return service.progress()


@router.get("/sessions")
def sessions(service: Service) -> SessionsOut:
    return SessionsOut(sessions=service.store.sessions())


@router.get("/participants")
def participants(service: Service) -> ParticipantsOut:
    """Raw platform IDs with each subject's progress and code: for approving payments."""
    return ParticipantsOut(participants=service.participants())


@router.get("/export")
def export(service: Service) -> Response:
    return Response(service.export(), media_type="application/zip", headers={
        "Content-Disposition": 'attachment; filename="shape-grading-study.zip"'})
