"""The study served by a real uvicorn: the body limit holds for chunked bodies, and a study
bound to the IPv6 loopback answers like one bound to 127.0.0.1."""
from __future__ import annotations

import http.client
import socket

import pytest

from helpers.study_data import make_dataset
from helpers.study_server import ThreadedServer as Server
from shape_grading.study.server.app import MAX_BODY_BYTES, create_app

CHUNK = 4096
STREAM_BYTES = 100 * 1024 * 1024  # what the client is prepared to send


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("server_dataset"), objects=("bunny",))


class Counted:
    """ASGI wrapper counting the request-body bytes the server hands to the app."""

    def __init__(self, app):
        self.app, self.received = app, 0

    async def __call__(self, scope, receive, send):
        async def counting():
            message = await receive()
            self.received += len(message.get("body", b""))
            return message
        await self.app(scope, counting, send)


def _chunk(data: bytes) -> bytes:
    return b"%x\r\n" % len(data) + data + b"\r\n"


def test_a_chunked_body_over_the_limit_gets_413_before_it_is_read(dataset, tmp_path):
    app = Counted(create_app(dataset, tmp_path / "j.sqlite"))
    with Server(app) as url:
        port = int(url.rsplit(":", 1)[1].strip("/"))
        with socket.create_connection(("127.0.0.1", port), timeout=30) as sock:
            sock.sendall(b"POST /api/subjects HTTP/1.1\r\nHost: 127.0.0.1\r\n"
                         b"Content-Type: application/json\r\nTransfer-Encoding: chunked\r\n\r\n")
            sent = 0
            while sent <= MAX_BODY_BYTES:  # just past the limit, then wait for the answer
                sock.sendall(_chunk(b" " * CHUNK))
                sent += CHUNK
            response = http.client.HTTPResponse(sock)
            response.begin()
            assert response.status == 413
            assert "larger than" in response.read().decode()
            assert response.getheader("Connection") == "close"
            # the rest of a 100 MB body finds the connection closed, never read
            with pytest.raises(OSError):
                while sent < STREAM_BYTES:
                    sock.sendall(_chunk(b" " * CHUNK))
                    sent += CHUNK
    assert sent < STREAM_BYTES
    assert app.received <= MAX_BODY_BYTES + CHUNK


def _ipv6_loopback() -> bool:
    if not socket.has_ipv6:
        return False
    try:
        with socket.socket(socket.AF_INET6) as s:
            s.bind(("::1", 0))
    except OSError:
        return False
    return True


@pytest.mark.skipif(not _ipv6_loopback(), reason="this machine has no IPv6 loopback (::1)")
def test_a_study_bound_to_ipv6_loopback_answers_to_its_url(dataset, tmp_path, monkeypatch,
                                                          capsys):
    import uvicorn

    from shape_grading.study.serve import serve

    served = {}
    monkeypatch.setattr(uvicorn, "run", lambda app, **kwargs: served.update(app=app))
    serve(dataset, tmp_path / "j.sqlite", host="::1", port=8123)
    assert "http://[::1]:8123/" in capsys.readouterr().out
    with Server(served["app"], host="::1") as url:
        port = int(url.rsplit(":", 1)[1].strip("/"))
        for host, status in ((f"[::1]:{port}", 200), (f"localhost:{port}", 200),
                             (f"evil.example:{port}", 400)):
            con = http.client.HTTPConnection("::1", port, timeout=30)
            con.request("GET", "/api/config", headers={"Host": host})
            assert con.getresponse().status == status, host
            con.close()
