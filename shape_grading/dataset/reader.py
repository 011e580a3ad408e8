"""Reading a built dataset folder (docs/formats.md): ``dataset.json``, ``reference/``, ``distorted/``.

``dataset.json`` is written by :mod:`shape_grading.dataset.build` (and by ``import-official`` and
``import-scores``, whose meshes may have kind ``"unknown"`` and levels numbered per object)::

    {"format": "shape-grading-dataset/1", "seed": int, "profile": str, "manifest": {...},
     "software": {...},
     "objects": {name: {"path": "reference/{name}.ply", "sha256": str,
                        "vertices": int, "faces": int, "quality": {...},
                        "remesh": {"target", "vertices", "edge_length", "tries"} or null, ...}},
     "meshes": [{"name": "{object}_{kind}_{level}", "object": str, "kind": str, "level": int,
                 "params": {...}, "path": "distorted/{name}.ply", "vertices": int,
                 "faces": int, "sha256": str, "noop": bool, "quality": {...}}, ...],
     "warnings": [str, ...]}

``quality`` is the record of :func:`shape_grading.dataset.quality.mesh_quality`; ``warnings`` holds the
accepted failed quality gates and the lowerResolution no-ops. An imported dataset may also hold
*reference stimuli* (``"reference": true``, level 0, the reference's own file): the reference
rated as a stimulus, measured against itself like any mesh.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import trimesh

from ..errors import ShapeGradingError
from ..meshio import load_mesh

FORMAT = "shape-grading-dataset/1"


def mesh_name(obj: str, kind: str, level: int) -> str:
    """The published name of a distorted mesh: ``{object}_{kind}_{level}``."""
    return f"{obj}_{kind}_{level}"


@dataclass(frozen=True)
class MeshRecord:
    """One distorted mesh of a dataset: its object, kind, level and file."""
    object: str
    kind: str
    level: int
    path: Path
    reference: bool = False   # a reference stimulus: the reference itself, at level 0

    @property
    def name(self) -> str:
        """The mesh's name, ``{object}_{kind}_{level}``."""
        return mesh_name(self.object, self.kind, self.level)


class Dataset:
    """A dataset folder. ``objects`` sorted by name (dataset.json is key-sorted); ``meshes`` in build order."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        index = self.root / "dataset.json"
        if not index.is_file():
            raise ShapeGradingError(f"{index}: no dataset here (run 'shape-grading build' first)")
        try:
            self.info = json.loads(index.read_text())
        except json.JSONDecodeError as exc:
            raise ShapeGradingError(f"{index}: not valid JSON ({exc})") from None
        if self.info.get("format") != FORMAT:
            raise ShapeGradingError(f"{index}: unknown format {self.info.get('format')!r}")
        self.objects: list[str] = list(self.info["objects"])
        self.meshes: list[MeshRecord] = [
            MeshRecord(m["object"], m["kind"], int(m["level"]), self.root / m["path"],
                       bool(m.get("reference")))
            for m in self.info["meshes"]
        ]

    def reference_path(self, obj: str) -> Path:
        """The reference mesh file of object ``obj``; an unknown object is a ShapeGradingError."""
        try:
            return self.root / self.info["objects"][obj]["path"]
        except KeyError:
            raise ShapeGradingError(f"{self.root}: unknown object {obj!r}") from None

    def meshes_of(self, obj: str) -> list[MeshRecord]:
        """The distorted meshes of object ``obj`` (not its reference stimuli), in build order."""
        return [m for m in self.meshes if m.object == obj and not m.reference]

    def reference(self, obj: str) -> trimesh.Trimesh:
        """The reference mesh of object ``obj``, loaded."""
        return load_mesh(self.reference_path(obj))

