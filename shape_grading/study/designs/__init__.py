"""Pair designs: which pairs a session shows next (docs/tournament.md, "Designs").

One module per design; each exposes

- ``Session``: the state of one session, with the interface of
  :class:`~shape_grading.study.tournament.SwissTournament` (``pairs``, ``pending``, ``check``,
  ``record``, ``complete``, ``points``, ``history``, ``to_dict`` / ``from_dict``), so the judgment
  store and the server treat every design alike;
- ``play(quality, noise, seeds, rounds, rng)``: many simulated sessions at once, returning their
  win-count matrices (sessions x n x n, ``[s, i, j]`` = times i was picked over j).

Every design spends the same budget per session: ``rounds * (n // 2)`` judgments (84 for 28
meshes and 6 rounds, one Swiss session). A new design is one new module listed in ``DESIGNS``.
"""
from __future__ import annotations

import importlib

from ...errors import ShapeGradingError

DESIGNS = ("swiss", "asap", "random")
DEFAULT = "swiss"


def get(name: str):
    """The module of design ``name``."""
    if name not in DESIGNS:
        raise ShapeGradingError(f"unknown design {name!r}; choose one of {', '.join(DESIGNS)}")
    return importlib.import_module(f"{__name__}.{name}")


def budget(n: int, rounds: int) -> int:
    """Judgments per session: those of a Swiss session of ``rounds`` rounds."""
    return rounds * (n // 2)
