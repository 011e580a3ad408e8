"""Two pure ASGI middlewares of the study app: the request body limit and the security headers.

Pure ASGI (not Starlette's ``BaseHTTPMiddleware``): they cost little per request.
"""
from __future__ import annotations

from fastapi.responses import JSONResponse

# the page loads nothing from elsewhere and is not to be framed
SECURITY_HEADERS = {"Content-Security-Policy": "default-src 'self'; frame-ancestors 'none'",
                    "X-Content-Type-Options": "nosniff", "Referrer-Policy": "no-referrer"}


class BodyLimit:
    """A request body over ``max_bytes`` gets 413 before more is read.

    A Content-Length over the limit is refused at once; otherwise the body is read as it arrives
    (chunked or not) and the request refused as soon as the bytes received pass the limit, so a
    100 MB chunked body costs at most one chunk beyond the limit. An accepted body (at most
    ``max_bytes``, kept in memory) is replayed to the app. The 413 closes the connection, so the
    server does not drain the rest.
    """

    def __init__(self, app, max_bytes: int):
        self.app, self.max_bytes = app, max_bytes

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        length = dict(scope["headers"]).get(b"content-length")
        if length is not None and (not length.isdigit() or int(length) > self.max_bytes):
            return await self._refuse(scope, receive, send)
        body, more = bytearray(), True
        while more:
            message = await receive()
            if message["type"] != "http.request":  # the client went away
                return None
            body += message.get("body", b"")
            if len(body) > self.max_bytes:
                return await self._refuse(scope, receive, send)
            more = message.get("more_body", False)
        replayed = False

        async def replay():
            nonlocal replayed
            if replayed:
                return await receive()
            replayed = True
            return {"type": "http.request", "body": bytes(body), "more_body": False}

        return await self.app(scope, replay, send)

    async def _refuse(self, scope, receive, send):
        response = JSONResponse({"error": f"request body larger than {self.max_bytes} bytes"},
                                status_code=413)
        response.headers.update({"Connection": "close", **SECURITY_HEADERS})
        await response(scope, receive, send)


class SecurityHeaders:
    """SECURITY_HEADERS on every response."""

    _headers = [(k.lower().encode(), v.encode()) for k, v in SECURITY_HEADERS.items()]
    _names = {k for k, _ in _headers}

    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)

        async def with_headers(message):
            if message["type"] == "http.response.start":
                message["headers"] = [h for h in message.get("headers", [])
                                      if h[0] not in self._names] + self._headers
            await send(message)

        return await self.app(scope, receive, with_headers)
