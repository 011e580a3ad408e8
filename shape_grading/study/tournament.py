"""Swiss tournament of pairwise choices (docs/tournament.md, seed §5).

A session grades the meshes of one object. Every mesh starts at 0 points.

- Round 1: the meshes in a random order drawn from ``numpy.random.default_rng(seed)``,
  paired 1st–2nd, 3rd–4th, …
- Rounds 2..``rounds``: a stable sort of the previous round's order by current points, low to high
  (ties keep the previous order), paired adjacently again.
- The mesh the subject picks (the one closer to the reference) gains 1 point. With an odd number
  of meshes the last one in the order sits the round out (a bye, no point).

After 6 rounds of 28 meshes every mesh holds 0..6 points and the points sum to 84.

A pair may be given in either orientation: ``(a, b)`` and ``(b, a)`` name the same pair, and
:meth:`SwissTournament.pairs` always lists it in the round's order. Pairs of one round may be
judged in any order; the next round is drawn once every pair of the current one is judged.
"""
from __future__ import annotations

from copy import copy as _shallow
from typing import Iterable, Sequence

import numpy as np

from ..errors import ShapeGradingError

STATE_FORMAT = "swiss-tournament/1"


class TournamentError(ShapeGradingError, ValueError):
    """A choice that the tournament cannot accept; the tournament is left unchanged."""


class MalformedChoice(TournamentError):
    """A choice that is not one at all: not two stimuli of the session, or a winner outside the
    pair (the others are refused by the session's state: complete, not a pair of the round,
    already judged)."""


class SwissTournament:
    """The state of one session: current round, points, order, and every choice so far.

    ``round`` is 1-based and equals ``rounds + 1`` once the tournament is complete.
    ``history`` lists the choices in the order they were recorded as
    ``(round, mesh_a, mesh_b, winner)`` with ``(mesh_a, mesh_b)`` in the round's orientation.
    """

    def __init__(self, stimuli: Iterable[str], rounds: int = 6, seed: int = 0):
        self.stimuli: tuple[str, ...] = tuple(stimuli)
        if len(self.stimuli) < 2:
            raise TournamentError(f"a tournament needs at least 2 stimuli, got {len(self.stimuli)}")
        for s in self.stimuli:
            if not isinstance(s, str) or not s:
                raise TournamentError(f"stimulus names must be non-empty strings, got {s!r}")
        dupes = sorted({s for s in self.stimuli if self.stimuli.count(s) > 1})
        if dupes:
            raise TournamentError(f"duplicate stimuli: {', '.join(dupes)}")
        if isinstance(rounds, bool) or not isinstance(rounds, (int, np.integer)) or rounds < 1:
            raise TournamentError(f"rounds must be a positive integer, got {rounds!r}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise TournamentError(f"seed must be a non-negative integer, got {seed!r}")
        self.rounds = int(rounds)
        self.seed = int(seed)
        self.round = 1
        self.points: dict[str, int] = {s: 0 for s in self.stimuli}
        permutation = np.random.default_rng(self.seed).permutation(len(self.stimuli))
        self.order: tuple[str, ...] = tuple(self.stimuli[i] for i in permutation)
        self.history: list[tuple[int, str, str, str]] = []
        self._judged: dict[frozenset, str] = {}  # current-round pair -> winner
        self._indexed: tuple[int | None, dict] = (None, {})  # (round, pair key -> oriented pair)

    # ---- queries -------------------------------------------------------------------------
    @property
    def complete(self) -> bool:
        """True once every round has been played."""
        return self.round > self.rounds

    def pairs(self) -> list[tuple[str, str]]:
        """All pairs of the current round, in order (empty once complete)."""
        if self.complete:
            return []
        o = self.order
        return [(o[i], o[i + 1]) for i in range(0, len(o) - 1, 2)]

    def _pair_index(self) -> dict[frozenset, tuple[str, str]]:
        """The current round's pairs by their unordered key, made once per round (replaying a
        stored session checks every one of its choices)."""
        if self._indexed[0] != self.round:
            self._indexed = (self.round, {frozenset(p): p for p in self.pairs()})
        return self._indexed[1]

    def pending(self) -> list[tuple[str, str]]:
        """Current-round pairs not judged yet, in order."""
        return [p for p in self.pairs() if frozenset(p) not in self._judged]

    def next_pair(self) -> tuple[str, str] | None:
        """The first of :meth:`pending` (None once complete), without listing the others."""
        return next((p for p in self.pairs() if frozenset(p) not in self._judged), None)

    def bye(self) -> str | None:
        """The mesh sitting out the current round (odd number of stimuli), else None."""
        if self.complete or len(self.order) % 2 == 0:
            return None
        return self.order[-1]

    # ---- recording -----------------------------------------------------------------------
    def check(self, pair: Sequence[str], winner: str) -> tuple[str, str]:
        """Validate one choice without recording it; return the pair in the round's orientation."""
        try:
            a, b = pair
        except (TypeError, ValueError):
            raise MalformedChoice(f"a pair must be two mesh names, got {pair!r}") from None
        for name in (a, b, winner):
            if name not in self.points:
                raise MalformedChoice(f"unknown mesh {name!r}: not a stimulus of this session")
        if self.complete:
            raise TournamentError(
                f"the tournament is complete ({self.rounds} rounds); no more choices are accepted")
        key = frozenset((a, b))
        oriented = self._pair_index().get(key)
        if oriented is None:
            raise TournamentError(
                f"pair ({a}, {b}) is not a pair of round {self.round}")
        if key in self._judged:
            raise TournamentError(
                f"pair ({a}, {b}) of round {self.round} is already judged "
                f"(winner {self._judged[key]})")
        if winner not in key:
            raise MalformedChoice(f"winner {winner!r} is not in the pair ({a}, {b})")
        return oriented

    def record(self, pair: Sequence[str], winner: str) -> None:
        """Record that ``winner`` was picked in ``pair``; invalid → TournamentError, no change."""
        a, b = self.check(pair, winner)
        self._judged[frozenset((a, b))] = winner
        self.points[winner] += 1
        self.history.append((self.round, a, b, winner))
        if not self.complete and len(self._judged) == len(self._pair_index()):
            self._next_round()

    def _next_round(self) -> None:
        # sorted() is stable: meshes with equal points keep the previous round's order
        self.order = tuple(sorted(self.order, key=self.points.__getitem__))
        self.round += 1
        self._judged = {}

    def copy(self) -> "SwissTournament":
        """An independent copy (same class): choices recorded into one leave the other as it was.
        What a choice changes in place (points, history, the round's choices) is copied; every
        other attribute is only ever replaced, never changed in place, so it is shared."""
        twin = _shallow(self)
        twin.points, twin.history = dict(self.points), list(self.history)
        twin._judged = dict(self._judged)
        return twin

    # ---- persistence ---------------------------------------------------------------------
    def to_dict(self) -> dict:
        """JSON-ready state. ``history`` is authoritative; the rest is for readers."""
        return {
            "format": STATE_FORMAT,
            "stimuli": list(self.stimuli),
            "rounds": self.rounds,
            "seed": self.seed,
            "history": [list(h) for h in self.history],
            "round": self.round,
            "order": list(self.order),
            "points": dict(self.points),
        }

    @classmethod
    def from_dict(cls, d: dict) -> "SwissTournament":
        """Rebuild by replaying ``history``; the stored round/order/points must agree."""
        if not isinstance(d, dict) or d.get("format") != STATE_FORMAT:
            raise TournamentError(f"not a {STATE_FORMAT} state: format {d.get('format') if isinstance(d, dict) else d!r}")
        try:
            t = cls(d["stimuli"], rounds=d["rounds"], seed=d["seed"])
            history = d["history"]
        except KeyError as exc:
            raise TournamentError(f"tournament state lacks {exc.args[0]!r}") from None
        for i, entry in enumerate(history):
            try:
                rnd, a, b, winner = entry
            except (TypeError, ValueError):
                raise TournamentError(f"history entry {i} is not [round, a, b, winner]: {entry!r}") from None
            if rnd != t.round:
                raise TournamentError(f"history entry {i} is for round {rnd}, expected {t.round}")
            t.record((a, b), winner)
        for field, value in (("round", t.round), ("order", list(t.order)), ("points", t.points)):
            if field in d and d[field] != value:
                raise TournamentError(f"tournament state: stored {field} disagrees with its history")
        return t
