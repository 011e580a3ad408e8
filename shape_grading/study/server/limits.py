"""Per-address rate limits: at most ``per_minute`` requests of one kind in any 60 s."""
from __future__ import annotations

import collections
import math
import threading
from typing import Callable

from .errors import TooMany

WINDOW = 60.0  # seconds


class RateLimit:
    """A sliding window per address over ``clock()`` (seconds); ``what`` names the request in
    the refusal ("new participants", "returns to the study")."""

    def __init__(self, per_minute: int, what: str, clock: Callable[[], float]):
        self.per_minute, self.what, self.clock = per_minute, what, clock
        self._seen: dict[str, collections.deque] = {}
        self._lock = threading.Lock()
        self._calls = 0

    def check(self, address: str) -> None:
        """Count one request from ``address``; TooMany when it is over the limit."""
        now = self.clock()
        with self._lock:
            self._calls += 1
            if self._calls % 1024 == 0:  # forget the addresses that went quiet
                self._seen = {a: q for a, q in self._seen.items() if q and q[-1] > now - WINDOW}
            times = self._seen.setdefault(address, collections.deque())
            while times and times[0] <= now - WINDOW:
                times.popleft()
            if len(times) >= self.per_minute:
                wait = max(1, math.ceil(times[0] + WINDOW - now))
                raise TooMany(f"too many {self.what} from your network in the last minute; the "
                              f"page tries again in {wait} s", retry_after=wait)
            times.append(now)
