"""The study server running for real: ``shape-grading study serve`` as a child process (that a
test may SIGKILL and start again on the same port and database), or an app on uvicorn in a
thread of the test process."""
from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx

HOST = "127.0.0.1"
TOKEN_LINE = re.compile(r"admin token \(Authorization: Bearer \.\.\.\): (\S+)")


def free_port(host: str = HOST) -> int:
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def command() -> list[str]:
    """``shape-grading`` of this interpreter's environment (else ``python -m shape_grading``)."""
    script = Path(sys.executable).with_name("shape-grading")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "shape_grading"]


class StudyServer:
    """``shape-grading study serve`` as a child process on ``port`` (options: more arguments of
    the command); ``start`` waits until it answers, ``kill`` is SIGKILL."""

    def __init__(self, dataset: Path, db: Path, port: int, logs: Path, options=()):
        self.dataset, self.db, self.port, self.logs = dataset, db, port, logs
        self.options = list(options)
        self.proc: subprocess.Popen | None = None
        self.token: str | None = None
        self.starts = 0
        self.url = f"http://{HOST}:{port}"

    def start(self, timeout: float = 180) -> float:
        """Start the server; return the seconds until it answered ``GET /api/config``."""
        began = time.perf_counter()
        self.starts += 1
        log = self.logs / f"server-{self.port}-{self.starts}.log"
        env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
               "PYTHONUNBUFFERED": "1"}
        with open(log, "w") as out:
            self.proc = subprocess.Popen(
                [*command(), "study", "serve", "--dataset", str(self.dataset), "--db",
                 str(self.db), "--host", HOST, "--port", str(self.port), *self.options],
                stdout=out, stderr=subprocess.STDOUT, env=env)
        deadline = time.monotonic() + timeout
        while True:
            if self.proc.poll() is not None:
                raise RuntimeError(f"study server exited ({self.proc.returncode}):\n"
                                   f"{log.read_text()}")
            if time.monotonic() > deadline:
                self.stop()
                raise RuntimeError(f"study server did not answer in {timeout} s:\n{log.read_text()}")
            text = log.read_text()
            if "Shape Grading study: http" in text:
                try:
                    if httpx.get(self.url + "/api/config", timeout=5).status_code == 200:
                        found = TOKEN_LINE.search(text)
                        self.token = found.group(1) if found else None
                        return time.perf_counter() - began
                except httpx.TransportError:
                    pass
            time.sleep(0.05)

    def kill(self) -> None:
        """SIGKILL: no shutdown, no cleanup, requests in flight are cut."""
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait()

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                self.kill()

    def __enter__(self) -> "StudyServer":
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


class ThreadedServer:
    """uvicorn serving ``app`` on a free port of ``host`` (default 127.0.0.1) in a background
    thread; entering gives the base URL."""

    def __init__(self, app, host: str = HOST):
        import uvicorn

        self.port = free_port(host)
        self.host = f"[{host}]" if ":" in host else host
        self.server = uvicorn.Server(uvicorn.Config(app, host=host, port=self.port,
                                                    log_level="warning"))
        self.thread = threading.Thread(target=self.server.run, daemon=True)

    def __enter__(self) -> str:
        self.thread.start()
        deadline = time.monotonic() + 20
        while not self.server.started:
            assert time.monotonic() < deadline, "uvicorn did not start"
            time.sleep(0.05)
        return f"http://{self.host}:{self.port}/"

    def __exit__(self, *exc) -> None:
        self.server.should_exit = True
        self.thread.join(10)
