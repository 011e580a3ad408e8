"""What ``import-scores`` will import: the tables read, every row parsed, every mesh looked up
and every row checked against the others, before any file is written
(docs/human-rated-datasets.md (How a table is read)).

Problems are collected, never fixed silently, and raised together as one
:class:`ImportScoresError`: the first ``MAX_LINES`` lines, then the count of the rest and a
summary by problem type (and, when the table's paths are under another folder than
``--meshes``, the folder that would find them). With ``skip_missing`` the rows whose reference or
rated mesh does not exist are left out instead and counted per object.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from .mesh_lookup import EXACT, HOW_TEXT, Lookup, MeshLookup
from .reader import mesh_name
from .score_rows import Mapping, MappingError, ParsedRow, Problem, Row, RowParser
from ..errors import ShapeGradingError
from ..fileio import sha256_file

MIN_MESHES = 3
MAX_LINES = 25
ROLES = ("reference", "distorted")


class ImportScoresError(ShapeGradingError, ValueError):
    """The table or its meshes cannot be imported; one line per problem, each naming its row."""


@dataclass
class Mesh:
    """One rated mesh of the import, with the rows that scored it; or the reference rated as a
    stimulus (``is_reference``: level 0 of its kind, once per kind the table lists it with)."""

    source: Path
    lookup: Lookup                 # how the table's value found ``source``
    stimulus: str
    object: str
    reference: Path
    kind: str
    level: int | None              # rank within the kind, 1 = mildest; 0 for the reference
    params: dict
    level_value: float | None = None   # the number the table's level stands for
    level_text: str | None = None      # the level as the table spells it
    is_reference: bool = False
    rows: list[Row] = field(default_factory=list)
    scores: dict[str | None, list[float]] = field(default_factory=dict)  # condition → scores

    @property
    def where(self) -> str:
        """The table rows of this mesh, for messages (``TABLE: rows 6, 7``)."""
        return where(self.rows)

    @property
    def all_scores(self) -> list[float]:
        """Every score of this mesh, over all conditions."""
        return [s for scores in self.scores.values() for s in scores]


@dataclass
class Plan:
    """The checked import: objects' references, meshes, table records and what was skipped."""

    references: dict[str, Path]
    reference_lookups: dict[str, Lookup]
    meshes: list[Mesh]
    tables: list[dict]
    parser: RowParser
    skipped: dict


def where(rows: list[Row]) -> str:
    """``TABLE: row 4`` or ``TABLE: rows 4, 9`` (per table, '; '-joined)."""
    by_table: dict[str, list[str]] = {}
    for r in rows:
        by_table.setdefault(r.table, []).append(str(r.line))
    return "; ".join(f"{t}: row{'s' if len(ls) > 1 else ''} {', '.join(ls)}"
                     for t, ls in by_table.items())


def read_table(path: Path, sheet: str | None = None) -> pd.DataFrame:
    """The table as text cells (so names keep their spelling), column names stripped."""
    if not path.is_file():
        raise ImportScoresError(f"{path}: file not found")
    suffix = path.suffix.lower()
    try:
        if suffix in (".xlsx", ".xlsm"):
            try:
                table = pd.read_excel(path, sheet_name=sheet or 0, dtype=str,
                                      keep_default_na=False)
            except ImportError:
                raise ImportScoresError(f"{path}: reading XLSX needs openpyxl "
                                        "(pip install '.[xlsx]'), or save the "
                                        "sheet as CSV") from None
        elif suffix == ".xls":
            raise ImportScoresError(f"{path}: old Excel (.xls) is not read; save the sheet as "
                                    "CSV or XLSX first")
        else:
            table = pd.read_csv(path, dtype=str, keep_default_na=False,
                                sep="\t" if suffix == ".tsv" else ",", encoding="utf-8-sig")
    except ImportScoresError:
        raise
    except (ValueError, pd.errors.ParserError, UnicodeDecodeError, KeyError) as exc:
        raise ImportScoresError(f"{path}: cannot read the table ({exc})") from None
    stripped = [str(c).strip() for c in table.columns]
    if len(set(stripped)) != len(stripped):
        raise ImportScoresError(f"{path}: two columns have the same name: {stripped}")
    table.columns = stripped
    return table


def _read_rows(tables, parser: RowParser, sheet) -> tuple[list[Row], list[dict]]:
    rows, records = [], []
    for path in map(Path, tables):
        table = read_table(path, sheet)
        missing = [c for c in parser.columns() if c not in table.columns]
        if missing:
            raise ImportScoresError(f"{path}: no column {', '.join(map(repr, missing))} (columns: "
                                    f"{', '.join(map(repr, table.columns))}); choose with "
                                    "--reference-column, --distorted-column, --score-column …")
        if table.empty:
            raise ImportScoresError(f"{path}: no rows")
        records.append({"path": str(path.resolve()), "name": path.name,
                        "sha256": sha256_file(path), "rows": int(len(table)),
                        "sheet": sheet if path.suffix.lower() in (".xlsx", ".xlsm") else None})
        rows += [Row(path.name, i + 2, values)
                 for i, values in enumerate(table.to_dict("records"))]
    return rows, records


def _near_match_problems(parsed: list[ParsedRow], found: dict[str, Lookup],
                         index: MeshLookup) -> list[Problem]:
    """A lookup other than the exact path that picks a mesh that another row rates: refused,
    one problem per row (a lookup that matches several files is refused as ambiguous)."""
    rated: dict[Path, tuple[str, Row]] = {}
    for p in parsed:
        hit = found[p.distorted]
        if hit.path is not None and p.distorted != p.reference:   # not a hidden reference
            rated.setdefault(hit.path, (p.distorted, p.row))
    problems = []
    for p in parsed:
        for role in ROLES:
            value = getattr(p, role)
            hit = found[value]
            if hit.exact or hit.path is None:      # exact, absent or ambiguous (refused)
                continue
            clash = next(((path, rated[path]) for path in hit.candidates if path in rated
                          and (role == "reference" or rated[path][0] != value)), None)
            if clash is not None:
                path, (_, row) = clash
                problems.append(Problem(p.row.where, "match is another row's rated mesh", (
                    f"{role} mesh {value!r} is not at that path under {index.root}; the file "
                    f"found {HOW_TEXT[hit.how]}, {index.relative(path)}, is the rated mesh of "
                    f"{row.where}: refused")))
    return problems


def _missing(p: ParsedRow, found: dict[str, Lookup]) -> list[tuple[str, Lookup]]:
    """The roles of a row whose mesh does not exist at all (not ambiguous: absent)."""
    return [(role, found[getattr(p, role)]) for role in ROLES
            if found[getattr(p, role)].path is None and not found[getattr(p, role)].candidates]


def _assemble(parsed: list[ParsedRow], found: dict[str, Lookup], mapping: Mapping,
              index: MeshLookup) -> tuple[dict[str, Path], dict[str, Row], list[Mesh],
                                          list[Problem]]:
    """The rows grouped into meshes (a row rating its reference into that object's reference
    stimulus of the row's kind); an object with two references, a mesh scored twice in one
    condition or given two identities is a problem."""
    problems: list[Problem] = []
    meshes: dict[tuple, Mesh] = {}
    references: dict[str, Path] = {}
    reference_rows: dict[str, Row] = {}
    seen: dict[tuple, Row] = {}
    for p in parsed:
        at = p.row.where
        ref, src = found[p.reference].path, found[p.distorted].path
        if p.object in references and references[p.object] != ref:
            first = reference_rows[p.object]
            problems.append(Problem(at, "object with two references", (
                f"object {p.object!r} has reference {index.relative(ref)} here but "
                f"{index.relative(references[p.object])} in {first.table} row {first.line}")))
            continue
        references.setdefault(p.object, ref)
        reference_rows.setdefault(p.object, p.row)
        is_reference = p.names_reference or src.resolve() == ref.resolve()
        identity = ("reference", src, p.kind) if is_reference else ("rated", src)
        if (identity, p.condition, p.group) in seen:
            first = seen[identity, p.condition, p.group]
            what = (f"the reference {index.relative(src)} of kind {p.kind!r}" if is_reference
                    else f"mesh {index.relative(src)}")
            how = (f" with the same {', '.join(mapping.group_by)}" if mapping.group_by else
                   " (to average several rows of one mesh, name the columns that tell them "
                   "apart with --group-by; for viewing conditions, --condition-column)")
            condition = f" in condition {p.condition!r}" if p.condition is not None else ""
            problems.append(Problem(at, "mesh scored twice", (
                f"{what} is scored again{condition}{how}; first in {first.table} row "
                f"{first.line}")))
            continue
        seen[identity, p.condition, p.group] = p.row
        mesh = meshes.get(identity)
        if mesh is None:
            mesh = meshes[identity] = Mesh(
                src, found[p.distorted], p.stimulus, p.object, ref, p.kind,
                0 if is_reference else None, p.params,
                None if is_reference else p.level_value, p.level_text, is_reference)
        elif (mesh.object, mesh.kind, mesh.level_value) != (p.object, p.kind, p.level_value):
            problems.append(Problem(at, "mesh with two identities", (
                f"mesh {index.relative(src)} is {p.object}/{p.kind}/{p.level_text} here but "
                f"{mesh.object}/{mesh.kind}/{mesh.level_text} in {mesh.rows[0].table} row "
                f"{mesh.rows[0].line}")))
            continue
        mesh.rows.append(p.row)
        mesh.scores.setdefault(p.condition, []).append(p.score)
    return references, reference_rows, list(meshes.values()), problems


def _rank_levels(meshes: list[Mesh], descending: tuple[str, ...]) -> None:
    """Each rated mesh's level: the rank (1 = mildest) of its level's value among the values
    of its kind over every object, largest first for the ``descending`` kinds; without values
    (no level in the table), 1, 2, … per object and kind in order of first appearance."""
    values: dict[str, set[float]] = {}
    for mesh in meshes:
        if not mesh.is_reference and mesh.level_value is not None:
            values.setdefault(mesh.kind, set()).add(mesh.level_value)
    ranks = {kind: {v: i + 1 for i, v in enumerate(sorted(vs, reverse=kind in descending))}
             for kind, vs in values.items()}
    counters: Counter = Counter()
    for mesh in meshes:
        if mesh.is_reference:
            continue
        if mesh.level_value is not None:
            mesh.level = ranks[mesh.kind][mesh.level_value]
        else:
            counters[mesh.object, mesh.kind] += 1
            mesh.level = counters[mesh.object, mesh.kind]


def _descending_problems(meshes: list[Mesh], mapping: Mapping, parser: RowParser
                         ) -> list[Problem]:
    """``--descending-levels`` without a level in the table, or naming a kind it lacks."""
    if not mapping.descending:
        return []
    if parser.source("level") is None:
        return [Problem("--descending-levels", "option", "the table gives no level to order")]
    kinds = list(dict.fromkeys(m.kind for m in meshes if not m.is_reference))
    unknown = [k for k in mapping.descending if k not in kinds]
    if unknown:
        return [Problem("--descending-levels", "option", (
            f"{', '.join(unknown)}: no such kind (the table's kinds: {', '.join(kinds)})"))]
    return []


def _name_clashes(meshes: list[Mesh], index: MeshLookup) -> list[Problem]:
    names: dict[str, Mesh] = {}
    problems = []
    for mesh in meshes:
        name = mesh_name(mesh.object, mesh.kind, mesh.level)
        if name in names:
            other = names[name]
            same_level = (mesh.object, mesh.kind) == (other.object, other.kind)
            problems.append(Problem(mesh.where, "two meshes with one name", (
                f"object {mesh.object!r}, kind {mesh.kind!r}, level {mesh.level_text or mesh.level}"
                f" is also {index.relative(other.source)} ({other.where})"
                + (" at the same level" if same_level else f": both are named {name}"))))
        else:
            names[name] = mesh
    return problems


def _scale_hint(rows: list[Row], mapping: Mapping, problems: list[Problem]) -> str | None:
    """When every score is outside ``--scale``: the range the table's scores span."""
    outside = sum(p.type == "score outside the scale" for p in problems)
    scores = pd.to_numeric(pd.Series([r.values[mapping.score] for r in rows]), errors="coerce")
    if not mapping.scale or not outside or outside < scores.notna().sum():
        return None
    return (f"every score is outside --scale {mapping.scale[0]:g},{mapping.scale[1]:g}: the "
            f"table's run from {scores.min():g} to {scores.max():g}; is it on another scale "
            "(and direction)?")


def problem_report(problems: list[Problem], hints=(), skippable: bool = False) -> str:
    """The message of a refused import: a count, the first ``MAX_LINES`` problems, how many
    more, a summary by type, and the hints (None entries are skipped)."""
    lines = [f"{len(problems)} problem{'s' if len(problems) > 1 else ''} in the table, nothing "
             "written:"] + [str(p) for p in problems[:MAX_LINES]]
    if len(problems) > MAX_LINES:
        lines.append(f"… and {len(problems) - MAX_LINES} more problems")
    counts = Counter(p.type for p in problems)
    lines.append("by type: " + "; ".join(f"{n} {kind}" for kind, n in counts.most_common()))
    lines += [f"hint: {hint}" for hint in hints if hint]
    if skippable:
        lines.append("hint: --skip-missing imports the rows whose meshes exist and says how "
                     "many were skipped per object")
    return "\n".join(lines)


def _parse_rows(rows: list[Row], parser: RowParser) -> tuple[list[ParsedRow], list[Problem]]:
    parsed, problems = [], []
    for row in rows:
        result, row_problems = parser.parse(row)
        problems += row_problems
        if result is not None:
            parsed.append(result)
    return parsed, problems


def _usable(parsed: list[ParsedRow], found: dict[str, Lookup], skip_missing: bool
            ) -> tuple[list[ParsedRow], Counter, list[str], list[Problem]]:
    """(rows whose meshes were found, rows skipped per object, the values not found, problems):
    an ambiguous mesh is a problem; a missing one too, unless ``skip_missing`` skips the row."""
    usable, skipped, missing_values, problems = [], Counter(), [], []
    for p in parsed:
        missing = _missing(p, found)
        ambiguous = [(role, hit) for role in ROLES
                     if (hit := found[getattr(p, role)]).path is None and hit.candidates]
        problems += [Problem(p.row.where, "ambiguous mesh", f"{role} {hit.reason}")
                     for role, hit in ambiguous]
        if missing and skip_missing:
            skipped[p.object] += 1
        elif missing:
            problems += [Problem(p.row.where, f"{role} mesh not found", f"{role} {hit.reason}")
                         for role, hit in missing]
            missing_values += [hit.value for _, hit in missing]
        elif not ambiguous:
            usable.append(p)
    return usable, skipped, missing_values, problems


def _too_few(meshes: list[Mesh], objects: list[str], reference_rows: dict[str, Row],
             skipped: Counter) -> tuple[list[str], list[Problem]]:
    """(objects left out, problems): an object with fewer than ``MIN_MESHES`` rated meshes is
    left out when skipped rows made it so, else a problem."""
    left_out, problems = [], []
    for obj in objects:
        own = [m for m in meshes if m.object == obj and not m.is_reference]
        if len(own) >= MIN_MESHES:
            continue
        if skipped[obj]:
            left_out.append(obj)
            continue
        rows_of = [r for m in own for r in m.rows] or [reference_rows[obj]]
        problems.append(Problem(where(rows_of), "too few meshes", (
            f"object {obj!r} has {len(own)} distorted mesh{'es' if len(own) != 1 else ''}; a "
            f"correlation needs at least {MIN_MESHES}")))
    return left_out, problems


def plan_import(tables, meshes_dir, mapping: Mapping, skip_missing: bool = False) -> Plan:
    """Read and check the tables; the :class:`Plan`. Reads no mesh file.

    Raises
    ------
    ImportScoresError
        With one line per problem (see :func:`problem_report`).
    """
    meshes_dir = Path(meshes_dir)
    if not meshes_dir.is_dir():
        raise ImportScoresError(f"{meshes_dir}: meshes folder not found")
    if mapping.scale and not mapping.scale[0] < mapping.scale[1]:
        raise ImportScoresError(f"--scale {mapping.scale[0]:g},{mapping.scale[1]:g}: low must be "
                                "below high")
    try:
        parser = RowParser(mapping)
    except MappingError as exc:
        raise ImportScoresError(str(exc)) from None
    rows, records = _read_rows(tables, parser, mapping.sheet)
    parsed, problems = _parse_rows(rows, parser)
    index = MeshLookup(meshes_dir)
    found = {v: index.find(v) for p in parsed for v in (p.reference, p.distorted)}
    problems += _near_match_problems(parsed, found, index)
    usable, skipped, missing_values, missing_problems = _usable(parsed, found, skip_missing)
    problems += missing_problems
    references, reference_rows, meshes, clashes = _assemble(usable, found, mapping, index)
    problems += clashes
    problems += _descending_problems(meshes, mapping, parser)
    _rank_levels(meshes, mapping.descending)
    problems += _name_clashes(meshes, index)
    objects = list(references) + [o for o in skipped if o not in references]
    left_out, few = _too_few(meshes, objects, reference_rows, skipped)
    problems += few
    if problems:
        hints = [index.root_hint(missing_values), _scale_hint(rows, mapping, problems)]
        raise ImportScoresError(problem_report(problems, hints, skippable=bool(missing_values)))
    if len(left_out) == len(objects):
        raise ImportScoresError(f"{meshes_dir}: none of the table's objects has {MIN_MESHES} "
                                "rated meshes that exist; nothing to import")
    rows_per_object = Counter(p.object for p in parsed)
    kept = {o: ref for o, ref in sorted(references.items()) if o not in left_out}
    return Plan(
        references=kept,
        reference_lookups={o: found[next(p.reference for p in usable if p.object == o)]
                           for o in kept},
        meshes=[m for m in meshes if m.object not in left_out], tables=records, parser=parser,
        skipped={"rows": int(sum(skipped.values())), "left_out": sorted(left_out),
                 "objects": {o: {"skipped": int(skipped[o]), "rows": int(rows_per_object[o])}
                             for o in sorted(skipped)}})


def lookup_record(hit: Lookup) -> dict | None:
    """How a mesh was found, for dataset.json: None at the exact path, else the table's value
    and the way (``extension``, ``case``, ``name``)."""
    return None if hit.how == EXACT else {"how": hit.how, "table_value": hit.value}
