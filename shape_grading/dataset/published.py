"""The published Shape Grading file formats: per-subject results and ``user_study_stats.json``.

Per-subject file (one session = one subject grading one object)::

    {object}_{render}_{user}_{date}_{time}[_{gender}]_f{n}_s{total}_{T|F}[{error}].json

- ``render``: ``Diff``, ``Mid`` or ``Spec`` (stored as ``diffuse``, ``mid``, ``specular``);
- ``date`` ``YYYYMMDD`` and ``time`` ``HHMMSS``: when the session was made (local time, kept as is);
- ``gender``: optional (the published study used ``man``, ``woman``, ``others``);
- ``f{n}``: number of graded meshes, ``s{total}``: sum of their points (28 and 84 for a full
  6-round session) — both are checked against the content;
- ``T``/``F``: whether the session passed the authors' screening (valid or not), optionally
  followed by its screening error (mean squared difference to the average scores), e.g.
  ``T0.8123``. Sessions flagged ``F`` are kept in the store but not aggregated.

Content: ``{"{kind}_{level}": points}`` as written by ``json.dumps(d)`` (default separators,
no trailing newline). Import keeps the key order and every name field, so export reproduces
an imported file byte for byte, under the same name.

The files hold final points only, so an imported session has no pairwise judgments: the store
keeps its points in ``imported_points`` (see :mod:`shape_grading.study.store`); the import into
and export from a judgment store are in :mod:`shape_grading.study.subjects`.

``user_study_stats.json``: ``{object: {"miu": {"{kind}_{level}": score}}}`` (docs/formats.md).
"""
from __future__ import annotations

import datetime as _dt
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import pandas as pd

from ..errors import ShapeGradingError
from ..fileio import write_json

RENDER_CODES = {"Diff": "diffuse", "Mid": "mid", "Spec": "specular"}
CODE_OF_RENDER = {v: k for k, v in RENDER_CODES.items()}

_NAME = re.compile(
    r"(?P<object>[^_]+)_(?P<render>[^_]+)_(?P<user>[^_]+)_(?P<date>\d{8})_(?P<time>\d{6})"
    r"(?:_(?P<gender>[^_]+))?_f(?P<n>\d+)_s(?P<total>\d+)_(?P<flag>[TF])(?P<error>[^_]*)\.json")
_FIELD = re.compile(r"(?P<kind>[A-Za-z][A-Za-z0-9]*)_(?P<level>\d+)")
_LABEL_UNSAFE = re.compile(r"[^A-Za-z0-9.\-]")


class PublishedFormatError(ShapeGradingError):
    """A published file whose name or content does not follow the format."""


@dataclass(frozen=True)
class SubjectFile:
    """One parsed per-subject file. ``points`` keys are ``{kind}_{level}``, in file order."""
    object: str
    render: str            # diffuse | mid | specular
    user: str
    created: str           # ISO local time, e.g. 2022-07-27T08:09:43
    gender: str | None
    accepted: bool
    error: str | None      # the raw error token after T/F, None when absent
    points: dict[str, int]
    name: str

    @property
    def mesh_points(self) -> dict[str, int]:
        """Points per mesh, keyed by the mesh's dataset name."""
        return {f"{self.object}_{k}": p for k, p in self.points.items()}


def parse_subject_name(name: str) -> dict:
    """The fields of a per-subject file name; malformed → PublishedFormatError."""
    m = _NAME.fullmatch(name)
    if m is None:
        raise PublishedFormatError(
            f"{name}: not a per-subject file name "
            "{object}_{render}_{user}_{date}_{time}[_{gender}]_f{n}_s{total}_{T|F}.json")
    f = m.groupdict()
    if f["render"] not in RENDER_CODES:
        raise PublishedFormatError(
            f"{name}: render {f['render']!r} is not one of {', '.join(RENDER_CODES)}")
    try:
        created = _dt.datetime.strptime(f["date"] + f["time"], "%Y%m%d%H%M%S")
    except ValueError:
        raise PublishedFormatError(f"{name}: bad date/time {f['date']}_{f['time']}") from None
    if f["error"]:
        try:
            float(f["error"])
        except ValueError:
            raise PublishedFormatError(f"{name}: screening error {f['error']!r} is not a number") from None
    return {"object": f["object"], "render": RENDER_CODES[f["render"]], "user": f["user"],
            "created": created.isoformat(), "gender": f["gender"], "n": int(f["n"]),
            "total": int(f["total"]), "accepted": f["flag"] == "T", "error": f["error"] or None}


def read_subject_file(path: str | Path, rounds: int = 6) -> SubjectFile:
    """Parse and check one per-subject file (name, JSON content, counts against the name)."""
    path = Path(path)
    f = parse_subject_name(path.name)
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise PublishedFormatError(f"{path}: unreadable JSON ({exc})") from None
    if not isinstance(data, dict) or not data:
        raise PublishedFormatError(f"{path}: expected a non-empty object {{\"kind_level\": points}}")
    for key, p in data.items():
        if not _FIELD.fullmatch(key):
            raise PublishedFormatError(f"{path}: key {key!r} is not '{{kind}}_{{level}}'")
        if isinstance(p, bool) or not isinstance(p, int) or not 0 <= p <= rounds:
            raise PublishedFormatError(f"{path}: {key}: points must be an integer in 0..{rounds}, got {p!r}")
    if len(data) != f["n"]:
        raise PublishedFormatError(f"{path}: the name says f{f['n']} but the file grades {len(data)} meshes")
    if sum(data.values()) != f["total"]:
        raise PublishedFormatError(
            f"{path}: the name says s{f['total']} but the points sum to {sum(data.values())}")
    return SubjectFile(f["object"], f["render"], f["user"], f["created"], f["gender"],
                       f["accepted"], f["error"], dict(data), path.name)


def subject_file_name(obj: str, render: str, user: str, created: str, gender: str | None,
                      points: Mapping[str, int], accepted: bool, error: str | None) -> str:
    """The published name of a session's file (inverse of :func:`parse_subject_name`)."""
    when = _dt.datetime.fromisoformat(created)
    if when.tzinfo is not None:
        when = when.astimezone(_dt.timezone.utc)
    user = _LABEL_UNSAFE.sub("-", user) or "anonymous"
    parts = [obj, CODE_OF_RENDER[render], user, when.strftime("%Y%m%d"), when.strftime("%H%M%S")]
    if gender:
        parts.append(_LABEL_UNSAFE.sub("-", gender))
    parts += [f"f{len(points)}", f"s{sum(points.values())}", ("T" if accepted else "F") + (error or "")]
    return "_".join(parts) + ".json"


def read_user_study_stats(path: str | Path) -> pd.DataFrame:
    """``user_study_stats.json`` → table with columns object, kind, level, miu."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise PublishedFormatError(f"{path}: unreadable JSON ({exc})") from None
    if not isinstance(data, dict):
        raise PublishedFormatError(f"{path}: expected {{object: {{\"miu\": {{...}}}}}}")
    rows = []
    for obj, entry in data.items():
        if not isinstance(entry, dict) or not isinstance(entry.get("miu"), dict):
            raise PublishedFormatError(f"{path}: {obj}: expected {{\"miu\": {{\"kind_level\": score}}}}")
        for key, score in entry["miu"].items():
            m = _FIELD.fullmatch(key)
            if m is None:
                raise PublishedFormatError(f"{path}: {obj}: key {key!r} is not '{{kind}}_{{level}}'")
            if isinstance(score, bool) or not isinstance(score, (int, float)) or not math.isfinite(score):
                raise PublishedFormatError(f"{path}: {obj}.miu.{key}: expected a finite number, got {score!r}")
            rows.append((obj, m["kind"], int(m["level"]), float(score)))
    return pd.DataFrame(rows, columns=["object", "kind", "level", "miu"])


def user_study_stats(table: pd.DataFrame) -> dict:
    """Table with object, kind, level, miu → the published ``{object: {"miu": {...}}}`` form."""
    out: dict = {}
    for r in table.itertuples(index=False):
        out.setdefault(r.object, {"miu": {}})["miu"][f"{r.kind}_{r.level}"] = float(r.miu)
    return out


def write_user_study_stats(path: str | Path, table: pd.DataFrame) -> None:
    """Write ``user_study_stats.json`` (sorted keys, atomic; see :func:`fileio.write_json`)."""
    write_json(path, user_study_stats(table))
