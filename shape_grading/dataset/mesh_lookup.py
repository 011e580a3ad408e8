"""Finding the mesh files a score table names under the ``--meshes`` folder
(docs/human-rated-datasets.md (How a table is read)).

A value of the table is first taken as a path relative to the folder (or an absolute one).
Only when that file does not exist is one of these looked for, and the one found is named as
such (:attr:`Lookup.how`), never substituted silently:

- ``extension``: the same path with another mesh extension (``.obj`` written, ``.ply`` on disk),
  or with one added to a value without any;
- ``case``: the same path with other upper/lower case letters (a table written on a
  case-insensitive file system);
- ``name``: for a bare name without a folder (``Aix``, ``{Model}``), the one mesh file anywhere
  under the folder whose name without extension is the value.

A value with a folder part that does not exist in any of the first three ways is not found: its
file name is not searched elsewhere, where it could be another stimulus of the same object (the
distorted meshes of SJTU-TMQA are ``…/ds/airplane/L01/airplane.obj``, the reference
``…/reference_dataset/airplane/airplane.obj``). Whether a match other than the exact path picks a
mesh that another row rates is the importer's check (:attr:`Lookup.candidates`).
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

MESH_SUFFIXES = (".obj", ".ply", ".off", ".stl", ".glb", ".gltf")
EXACT, EXTENSION, CASE, NAME = "exact", "extension", "case", "name"
HOW_TEXT = {EXTENSION: "another extension", CASE: "other letter case",
            NAME: "by file name under --meshes"}


@dataclass(frozen=True)
class Lookup:
    """Where one value of the table was found.

    ``path`` is the file (None when not found, then ``reason`` says why); ``how`` is ``exact``,
    ``extension``, ``case`` or ``name``; ``candidates`` every file the lookup could have picked
    (one when found, several when ambiguous).
    """

    value: str
    path: Path | None
    how: str | None
    candidates: tuple[Path, ...] = ()
    reason: str | None = None

    @property
    def exact(self) -> bool:
        """Whether the mesh was found at exactly the path the table gives."""
        return self.how == EXACT


def _is_mesh(path: Path) -> bool:
    return path.suffix.lower() in MESH_SUFFIXES


class MeshLookup:
    """The mesh files under ``root``, found as :class:`Lookup` records."""

    def __init__(self, root: Path):
        self.root = Path(root)
        self._by_stem: dict[str, list[Path]] | None = None
        self._listing: dict[Path, list[str]] = {}

    def _entries(self, folder: Path) -> list[str]:
        if folder not in self._listing:
            try:
                self._listing[folder] = sorted(os.listdir(folder))
            except OSError:
                self._listing[folder] = []
        return self._listing[folder]

    def _stems(self) -> dict[str, list[Path]]:
        if self._by_stem is None:
            self._by_stem = {}
            for path in sorted(self.root.rglob("*")):
                if _is_mesh(path) and path.is_file():
                    self._by_stem.setdefault(path.stem, []).append(path)
        return self._by_stem

    def _other_extensions(self, path: Path) -> list[Path]:
        stem = path.stem if _is_mesh(path) else path.name
        return [path.parent / name for name in self._entries(path.parent)
                if name != path.name and _is_mesh(Path(name)) and Path(name).stem == stem
                and (path.parent / name).is_file()]

    def _other_case(self, value: PurePosixPath) -> list[Path]:
        """Files whose path relative to the root differs from ``value`` only in letter case
        (the last part may also differ in extension)."""
        folders = [self.root]
        parts = value.parts
        for i, part in enumerate(parts):
            last = i == len(parts) - 1
            found = []
            for folder in folders:
                for name in self._entries(folder):
                    same = name.lower() == part.lower()
                    if last and not same and _is_mesh(Path(name)):
                        stem = Path(part).stem if _is_mesh(Path(part)) else part
                        same = Path(name).stem.lower() == stem.lower()
                    if same:
                        found.append(folder / name)
            folders = found
        return [p for p in folders if p.is_file()]

    def find(self, value: str) -> Lookup:
        """The :class:`Lookup` of one value of the table."""
        value = value.strip()
        if not value:
            return Lookup(value, None, None, reason="empty mesh name")
        direct = self.root / value
        if direct.is_file():
            return Lookup(value, direct, EXACT, (direct,))
        relative = PurePosixPath(value)
        ways = [(EXTENSION, lambda: self._other_extensions(direct))]
        if not relative.is_absolute():
            ways.append((CASE, lambda: self._other_case(relative)))
        if len(relative.parts) == 1:
            stem = relative.stem if _is_mesh(Path(value)) else value
            ways.append((NAME, lambda: self._stems().get(stem, [])))
        for how, search in ways:
            found = tuple(search())
            if len(found) == 1:
                return Lookup(value, found[0], how, found)
            if found:
                listed = ", ".join(self.relative(p) for p in found[:4])
                more = f" and {len(found) - 4} more" if len(found) > 4 else ""
                return Lookup(value, None, how, found, reason=(
                    f"mesh {value!r} not found under {self.root}; {len(found)} files match it "
                    f"({HOW_TEXT[how]}): {listed}{more}; write the path relative to --meshes"))
        return Lookup(value, None, None, reason=f"mesh {value!r} not found under {self.root}")

    def relative(self, path: Path) -> str:
        """``path`` relative to the meshes' root (POSIX separators), or as given outside it."""
        try:
            return path.relative_to(self.root).as_posix()
        except ValueError:
            return str(path)

    def root_hint(self, values: list[str]) -> str | None:
        """When none of ``values`` (paths not found) exists under the root but most exist under a
        folder one or two levels up, or one level down: the ``--meshes`` that would find them."""
        sample = [v for v in dict.fromkeys(values) if v and not Path(v).is_absolute()][:20]
        if not sample:
            return None
        candidates = [self.root.parent, self.root.parent.parent]
        candidates += [self.root / name for name in self._entries(self.root)
                       if (self.root / name).is_dir()]
        for folder in candidates:
            if folder == self.root:
                continue
            hits = sum((folder / v).is_file() for v in sample)
            if hits * 2 > len(sample):
                return (f"the table's paths are not under --meshes {self.root}, but {hits} of "
                        f"the first {len(sample)} missing ones are under {folder}: pass "
                        f"--meshes {folder}")
        return None
