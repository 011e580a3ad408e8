"""The participant's API: what the study page (static/study.js) calls, the answers first (the
routes are matched in order)."""
from __future__ import annotations

from fastapi import APIRouter
from fastapi.responses import Response

from ..dependencies import Address, Participant, Service
from ..models import ConfigOut, JudgmentIn, PlatformFields, StateOut, SubjectIn, SubjectOut

router = APIRouter(prefix="/api")


def _json(model: StateOut) -> Response:
    """The model's JSON as it is (the service built it checked): the two routes every answer
    and every reload take skip FastAPI's second validation of their response."""
    return Response(model.model_dump_json(), media_type="application/json")


@router.post("/judgments", response_model=StateOut)
async def judgment(body: JudgmentIn, me: Participant) -> Response:
    return _json(await me.study.judge(me.subject, body))


@router.get("/state", response_model=StateOut)
async def state(me: Participant) -> Response:
    return _json(me.study.state(me.subject))


@router.get("/config")
def config(service: Service) -> ConfigOut:
    return service.config()


@router.post("/subjects")
async def new_subject(body: SubjectIn, service: Service, address: Address) -> SubjectOut:
    """A new subject (after consent, with the platform's URL fields when the study recruits);
    a returning participant with the same credentials gets their own subject back."""
    subject, token, resumed, secret = await service.add_subject(body, address)
    return SubjectOut(token=token, resumed=resumed, resume_secret=secret,
                      **dict(service.state(subject)))


@router.post("/resume")
async def resume(body: PlatformFields, service: Service, address: Address) -> SubjectOut:
    """A returning platform participant: a new token of their own subject."""
    subject, token = await service.resume(body, address)
    return SubjectOut(token=token, resumed=True, **dict(service.state(subject)))


@router.post("/sessions")
async def next_session(me: Participant) -> StateOut:
    await me.study.start_next(me.subject)
    return me.study.state(me.subject)
