"""Viewing conditions in the report (docs/human-rated-datasets.md (Viewing conditions)).

Scores imported with ``--condition-column`` hold one row per stimulus and condition (viewing
distance, render mode, display). The report covers them in one of three ways, which it says in
one line on its first screen, in ``report.json`` and at the foot of every table:

- ``each`` (default): the report pooled over the conditions — every (stimulus, condition) a
  row, a stimulus's metric value serving each of its conditions — and beside it one full
  report per condition in ``conditions/{name}/``; the pooled tables of the first report hold
  every condition's block and the one over all conditions, as a published table lists them;
- ``pooled``: that first report only;
- ``average``: each stimulus's scores averaged over its conditions first (as ``import-scores
  --group-by`` averages rows), one report.

``--condition NAME`` makes the report of that one condition alone.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

import pandas as pd

from ..errors import ShapeGradingError
from ..outputs import CONDITION, average_conditions

MODES = ("each", "pooled", "average")
FOLDER = "conditions"


@dataclass(frozen=True)
class Scope:
    """Which scores one report covers: ``mode`` (:data:`MODES`, or ``one`` for a single
    condition), ``condition`` (the one condition, else None) and ``names`` (every condition of
    the scores, empty without conditions)."""

    mode: str
    names: tuple[str, ...] = ()
    condition: str | None = None

    def select(self, human: pd.DataFrame) -> pd.DataFrame:
        """The score rows this report correlates."""
        if not self.names:
            return human
        if self.condition is not None:
            return human[human[CONDITION] == self.condition].reset_index(drop=True)
        if self.mode == "average":
            return average_conditions(human)
        return human

    def line(self) -> str | None:
        """The sentence that says which scores the report covers; None without conditions."""
        if not self.names:
            return None
        n = len(self.names)
        listed = ", ".join(self.names)
        if self.condition is not None:
            return (f"Condition {self.condition} only: the scores of that one of the {n} viewing "
                    f"conditions ({listed}).")
        if self.mode == "average":
            return (f"Scores averaged over the {n} viewing conditions ({listed}): one score per "
                    "stimulus.")
        return (f"Pooled over the {n} viewing conditions ({listed}): every stimulus counts once "
                "per condition, with its one metric value; the pooled tables also give each "
                "condition on its own.")

    def record(self) -> dict | None:
        """``report.json``'s ``conditions``; None without conditions."""
        if not self.names:
            return None
        return {"mode": self.mode, "names": list(self.names), "condition": self.condition,
                "line": self.line()}


def folder(name: str, names: tuple[str, ...]) -> str:
    """The sub-report folder of condition ``name``: ``conditions/{name}`` with characters other
    than letters, digits and ``. _ + -`` replaced by ``_`` (and a number added where two names
    would meet)."""
    safe = [re.sub(r"[^A-Za-z0-9._+-]", "_", n) or "_" for n in names]
    own = safe[names.index(name)]
    if safe.count(own) > 1:
        own = f"{own}-{names.index(name) + 1}"
    return f"{FOLDER}/{own}"


def scopes(human: pd.DataFrame, mode: str, condition: str | None, path
           ) -> tuple[Scope, list[Scope]]:
    """(the report's scope, the scopes of its per-condition reports) for scores ``human``;
    a ShapeGradingError for an unknown mode or condition, or a condition asked of scores that
    have none."""
    if mode not in MODES:
        raise ShapeGradingError(f"--conditions {mode!r}: one of {', '.join(MODES)}")
    names = (tuple(dict.fromkeys(human[CONDITION].astype(str))) if CONDITION in human
             else ())
    if condition is not None:
        if condition not in names:
            have = (f"its conditions: {', '.join(names)}" if names else
                    "it has none (import with --condition-column)")
            raise ShapeGradingError(f"{path}: no condition {condition!r} in the scores ({have})")
        return Scope("one", names, condition), []
    if not names:
        return Scope(mode), []
    top = Scope(mode, names)
    return top, ([Scope("one", names, c) for c in names] if mode == "each" else [])
