"""Driving the study API in process (fastapi.testclient): the bearer header, a clock the test
moves on by each answer's think time, and the oracle of a client's study."""
from __future__ import annotations

import weakref

from helpers.study_data import Oracle

_ORACLES: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def bearer(token):
    return {"Authorization": f"Bearer {token}"}


class SimClock:
    """A clock (seconds) that stands still until :meth:`advance` moves it: passed to
    ``create_app(clock=...)``, it makes the server-measured response times those a simulated
    participant took."""

    def __init__(self, start: float = 1000.0):
        self.now = start

    def __call__(self) -> float:
        return self.now

    def advance(self, seconds: float) -> None:
        self.now += seconds


def think(client, ms: float) -> None:
    """Let ``ms`` milliseconds pass on the study's clock when it is a SimClock (else they pass
    by themselves, or not at all)."""
    clock = client.app.state.study.clock
    if isinstance(clock, SimClock):
        clock.advance(ms / 1000)


def oracle(client) -> Oracle:
    """The mesh behind each public id of the client's study (read once per study)."""
    study = client.app.state.study
    if study not in _ORACLES:
        _ORACLES[study] = Oracle(study.store.path, study.dataset.root)
    return _ORACLES[study]
