"""Mesh buffers (:mod:`..meshbuf`): a candidate by its public id, an object's reference view."""
from __future__ import annotations

from typing import Annotated, Optional

from fastapi import APIRouter, Header
from fastapi.responses import Response

from ..dependencies import Service
from ..errors import NotFound

router = APIRouter()


def _buffer(service: Service, what: str, make, if_none_match: Optional[str]) -> Response:
    etag = service.stimuli.etag(what)
    headers = {"ETag": etag, "Cache-Control": "no-cache"}
    if if_none_match and etag in [t.strip() for t in if_none_match.split(",")]:
        return Response(status_code=304, headers=headers)
    return Response(make(), media_type="application/octet-stream", headers=headers)


@router.get("/api/mesh/{public_id}")
def mesh(public_id: str, service: Service,
         if_none_match: Annotated[Optional[str], Header()] = None) -> Response:
    if not service.stimuli.known(public_id):
        raise NotFound(f"no mesh {public_id!r} in this study")
    return _buffer(service, f"mesh:{public_id}", lambda: service.stimuli.buffer(public_id),
                   if_none_match)


@router.get("/api/reference/{obj}")
def reference(obj: str, service: Service,
              if_none_match: Annotated[Optional[str], Header()] = None) -> Response:
    if obj not in service.objects:
        raise NotFound(f"no reference {obj!r} in this study")
    return _buffer(service, f"reference:{obj}", lambda: service.stimuli.buffer(None, obj),
                   if_none_match)
