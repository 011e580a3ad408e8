"""One row of a score table, parsed (docs/human-rated-datasets.md (How a table is read)).

:class:`RowParser` turns a row's cells into a :class:`ParsedRow` — the score, the values that
name the reference and the rated mesh, the object, kind, level, condition and parameters of the
stimulus — or into :class:`Problem` lines naming the row. It reads no file: finding the meshes
is :mod:`~shape_grading.dataset.mesh_lookup`'s job, checking the rows against each other the
importer's.

- A mesh value is a path; a backslash in it is a folder separator on every system (tables
  written on Windows: ``stimuli\\BFA01\\BFA01-ref.obj``).
- A level is any value that sorts: a number (``3``, ``0.10``, ``-2``, ``1e-3``) or a text
  holding exactly one (``a05.0000`` → 5, ``p12.50`` → 12.5, ``L01`` → 1); the importer ranks
  the values within each kind (:func:`level_number` here, the ranks in the plan).
- A row whose rated mesh is its reference (the same value) is a *reference row*: the reference
  rated as a stimulus (a hidden reference, or the anchor of a scale listed once per kind). Its
  level is not read; an ID that does not parse is allowed when the object comes from a column.
"""
from __future__ import annotations

import math
import re
import string
from dataclasses import dataclass, field
from pathlib import PurePosixPath

from .stimulus_ids import DESIGN_FIELDS, IdPattern, IdPatternError

UNKNOWN_KIND = "unknown"
REFERENCE_KIND = "reference"     # the kind of a reference row that names none
NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._+-]*$")
ALL = "all"                      # reserved: the condition name of every condition pooled
_NUMBER = re.compile(r"[0-9]+(?:\.[0-9]*)?|\.[0-9]+")


class MappingError(ValueError):
    """The options themselves contradict each other or a template is malformed."""


@dataclass(frozen=True)
class Mapping:
    """Which column (or template of columns) gives what; see ``import-scores --help``."""

    reference: str = "reference"
    distorted: str = "distorted"
    score: str = "score"
    object: str | None = None        # default: the ID's object, else the reference's file stem
    kind: str | None = None          # default: the ID's kind, else "unknown"
    level: str | None = None         # default: the ID's level, else 1, 2, … in table order
    condition: str | None = None     # a column of viewing conditions: scores kept per condition
    descending: tuple[str, ...] = ()  # kinds whose distortion grows as the level's value falls
    group_by: tuple[str, ...] = ()   # rows of one mesh that differ in these are averaged
    higher_is_better: bool = True
    scale: tuple[float, float] | None = None
    sheet: str | None = None         # XLSX sheet (default: the first)
    id_column: str | None = None     # column of the stimulus ID
    id_template: str | None = None   # e.g. "{object}_{kind}_{level}"
    id_regex: str | None = None      # or a regular expression with named groups

    def record(self) -> dict:
        """The columns and options as ``dataset.json`` records them."""
        return {"reference": self.reference, "distorted": self.distorted, "score": self.score,
                "object": self.object, "kind": self.kind, "level": self.level,
                "condition": self.condition, "descending_levels": list(self.descending),
                "group_by": list(self.group_by), "higher_is_better": self.higher_is_better,
                "scale": list(self.scale) if self.scale else None, "sheet": self.sheet,
                "id_column": self.id_column, "id_template": self.id_template,
                "id_regex": self.id_regex}


@dataclass(frozen=True)
class Row:
    """One row of a score table: its cells by column name, and where it is."""
    table: str       # file name of the table, for messages
    line: int        # line in that table (header = 1)
    values: dict

    @property
    def where(self) -> str:
        """``TABLE: row N``, for messages."""
        return f"{self.table}: row {self.line}"


@dataclass(frozen=True)
class Problem:
    """One problem line: where (``TABLE: row N``), its type (for the summary) and the text."""

    where: str
    type: str
    text: str

    def __str__(self) -> str:
        return f"{self.where}: {self.text}"


@dataclass
class ParsedRow:
    """A row whose cells are fine; its meshes are not looked up yet."""

    row: Row
    score: float
    reference: str                   # the table's value naming the reference mesh
    distorted: str                   # … and the rated mesh
    stimulus: str                    # the ID (--id-column) or else the rated mesh's value
    object: str
    kind: str
    level_value: float | None        # the number of the level (ranked later); None: not given
    level_text: str | None           # the level as the table spells it
    params: dict[str, str] = field(default_factory=dict)
    group: tuple[str, ...] = ()
    condition: str | None = None

    @property
    def names_reference(self) -> bool:
        """The row rates its reference (the same value names both)."""
        return self.distorted == self.reference


def template_fields(template: str) -> list[str]:
    """The column names in braces of a column template such as ``'{Model}_{Level}'``."""
    try:
        return [f for _, f, _, _ in string.Formatter().parse(template) if f is not None]
    except ValueError as exc:
        raise MappingError(f"bad template {template!r} ({exc})") from None


def cell(spec: str, values: dict) -> str:
    """A column's value, or a column template filled from the row, stripped."""
    if "{" in spec:
        return spec.format_map(values).strip()
    return str(values[spec]).strip()


def mesh_value(spec: str, values: dict) -> str:
    """A mesh's path from its column or template, backslashes read as folder separators."""
    return cell(spec, values).replace("\\", "/")


def level_number(text: str) -> tuple[float | None, str | None]:
    """(the number a level stands for, None) or (None, why not): a number (``'3'``,
    ``'0.10'``, ``'-2'``) or a text with exactly one unsigned number in it (``'a05.0000'`` →
    5.0, ``'p12.50'`` → 12.5, ``'L01'`` → 1.0)."""
    try:
        value = float(text)
    except ValueError:
        found = _NUMBER.findall(text)
        if len(found) != 1:
            return None, ("has no number" if not found else
                          f"has {len(found)} numbers ({', '.join(found)})")
        value = float(found[0])
    if not math.isfinite(value):
        return None, "is not a finite number"
    return value, None


class RowParser:
    """Parses the rows of a table under one :class:`Mapping`.

    Raises
    ------
    MappingError
        An ID template or expression that is malformed, one given without ``id_column``, or a
        field that both a column option and the ID give.
    """

    def __init__(self, mapping: Mapping):
        self.mapping = mapping
        self.ids: IdPattern | None = None
        if mapping.id_template is not None or mapping.id_regex is not None:
            if mapping.id_column is None:
                raise MappingError("--id-template and --id-regex need --id-column (the column "
                                   "holding the stimulus IDs)")
            try:
                self.ids = IdPattern(mapping.id_template, mapping.id_regex)
            except IdPatternError as exc:
                raise MappingError(str(exc)) from None
            for name in DESIGN_FIELDS:
                if name in self.ids.fields and getattr(mapping, name):
                    raise MappingError(f"the {name} is given twice: by --{name}-column and by "
                                       f"the ID's field {{{name}}}")

    def source(self, name: str) -> str | None:
        """Where the object, kind or level comes from, in words (None: not in the table)."""
        column = getattr(self.mapping, name)
        if column:
            return f"column {column!r}"
        if self.ids is not None and name in self.ids.fields:
            return f"the ID column {self.mapping.id_column!r} ({self.ids.kind} {self.ids.text!r})"
        return None

    def columns(self) -> list[str]:
        """Every column the mapping reads."""
        m = self.mapping
        cols = []
        for spec in (m.reference, m.distorted):
            cols += template_fields(spec) if "{" in spec else [spec]
        cols += [m.score, *m.group_by]
        cols += [c for c in (m.object, m.kind, m.level, m.condition, m.id_column) if c]
        return list(dict.fromkeys(cols))

    def parse(self, row: Row) -> tuple[ParsedRow | None, list[Problem]]:
        """The parsed row, or None and every problem of the row."""
        m, values, at = self.mapping, row.values, row.where
        problems = []
        score = self._score(row, problems)
        reference, distorted = mesh_value(m.reference, values), mesh_value(m.distorted, values)
        names_reference = reference == distorted
        stimulus = str(values[m.id_column]).strip() if m.id_column else distorted
        fields: dict[str, str] = {}
        if self.ids is not None:
            parsed, reason = self.ids.parse(stimulus)
            if parsed is not None:
                fields = parsed
            elif not names_reference or (not m.object and "object" in self.ids.fields):
                problems.append(Problem(at, "ID does not parse",
                                        f"ID {stimulus!r} {reason}"))
                return None, problems
        obj = (str(values[m.object]).strip() if m.object else fields.get("object")
               or PurePosixPath(reference).stem)
        if not NAME.match(obj):
            problems.append(Problem(at, "bad object name", (
                f"object name {obj!r} must be letters, digits, '.', '_', '+' or '-' (choose "
                "another with --object-column or the ID's {object})")))
        kind = str(values[m.kind]).strip() if m.kind else fields.get(
            "kind", REFERENCE_KIND if names_reference and self.source("kind") else UNKNOWN_KIND)
        if not NAME.match(kind):
            problems.append(Problem(at, "bad kind name", (
                f"kind {kind!r} must be letters, digits, '.', '_', '+' or '-'")))
        level_text = str(values[m.level]).strip() if m.level else fields.get("level")
        level_value = None
        if level_text is None and self.source("level") and not names_reference:
            problems.append(Problem(at, "level without a number",
                                    f"no level in ID {stimulus!r}"))
        elif level_text is not None and not names_reference:
            level_value, reason = level_number(level_text)
            if level_value is None:
                origin = f"column {m.level!r}" if m.level else f"ID {stimulus!r}"
                problems.append(Problem(at, "level without a number", (
                    f"level {level_text!r} of {origin} {reason}: a level is a number or a "
                    "text with one number in it (give the ID's {level} a pattern to pick it)")))
        condition = None
        if m.condition:
            condition = str(values[m.condition]).strip()
            if not condition or condition == ALL:
                problems.append(Problem(at, "bad condition", (
                    f"condition {condition!r} of column {m.condition!r}: "
                    + ("empty" if not condition else f"{ALL!r} names every condition pooled"))))
        if problems:
            return None, problems
        params = {k: v for k, v in fields.items() if k not in DESIGN_FIELDS}
        group = tuple(str(values[c]).strip() for c in m.group_by)
        return ParsedRow(row, score, reference, distorted, stimulus, obj, kind, level_value,
                         level_text, params, group, condition), []

    def _score(self, row: Row, problems: list[Problem]) -> float:
        m = self.mapping
        text = str(row.values[m.score]).strip()
        try:
            score = float(text)
        except ValueError:
            score = math.nan
        if not math.isfinite(score):
            problems.append(Problem(row.where, "score not a number",
                                    f"score {m.score!r} is not a number ({text!r})"))
        elif m.scale and not m.scale[0] <= score <= m.scale[1]:
            problems.append(Problem(row.where, "score outside the scale",
                                    f"score {score:g} is outside the scale "
                                    f"{m.scale[0]:g}..{m.scale[1]:g}"))
        return score
