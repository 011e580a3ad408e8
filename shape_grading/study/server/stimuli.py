"""The study's meshes as the page sees them: opaque identifiers and encoded mesh buffers.

The page fetches every candidate as ``/api/mesh/{public id}``: a random identifier made once per
judgment file (table ``stimulus_ids``), so neither a URL nor the session state names a mesh's
kind or level, and the reference shown as a candidate of a catch pair has an identifier like any
other. Its buffer holds the reference's triangles with vertices and faces in an order of their
own (drawn from its identifier), so it is not the reference view's buffer byte for byte; a
program that compares the shapes it draws can still find it (the catch pairs are for careless
people; the server's own response times are for programs, see :mod:`.service`).
"""
from __future__ import annotations

import functools
import hashlib

import numpy as np
import trimesh

from ...errors import ShapeGradingError
from ...meshio import load_mesh
from ..store import JudgmentStore
from . import meshbuf

DISTORTED, REFERENCE = "distorted", "reference"


class Stimuli:
    """Public ids of the meshes of ``objects`` (and of each object's reference as a candidate
    when ``catch_kinds`` is given), their buffers and ETags."""

    def __init__(self, dataset, store: JudgmentStore, objects, catch_kinds=None):
        self.dataset = dataset
        self.meshes = {m.name: m for obj in objects for m in dataset.meshes_of(obj)}
        wanted = [(DISTORTED, name) for name in self.meshes]
        if catch_kinds:
            wanted += [(REFERENCE, obj) for obj in objects]
        ids = store.stimulus_ids(wanted)
        self.public = ids                                   # (role, name) -> public id
        self.named = {pid: key for key, pid in ids.items()}  # public id -> (role, name)
        self.catch = {}                                     # object -> level-4 ids of catch kinds
        for obj in objects if catch_kinds else ():
            strong = [ids[DISTORTED, m.name] for m in dataset.meshes_of(obj)
                      if m.kind in catch_kinds and m.level == 4]
            if not strong:
                raise ShapeGradingError(f"{dataset.root}: object {obj!r} has no level-4 mesh of "
                                        f"the catch kinds ({', '.join(catch_kinds)})")
            self.catch[obj] = strong
        self._sha = hashlib.sha256((dataset.root / "dataset.json").read_bytes()).hexdigest()
        self.framing = functools.lru_cache(maxsize=None)(self._framing)
        self.buffer = functools.lru_cache(maxsize=64)(self._buffer)

    def id(self, mesh: str) -> str:
        """The public id of distorted mesh ``mesh``."""
        return self.public[DISTORTED, mesh]

    def reference_candidate(self, obj: str) -> str:
        """The public id of ``obj``'s reference shown as a catch pair's candidate."""
        return self.public[REFERENCE, obj]

    def name(self, public_id: str) -> str | None:
        """The distorted mesh of ``public_id`` (None for a reference candidate or unknown)."""
        role, name = self.named.get(public_id, (None, None))
        return name if role == DISTORTED else None

    def ids(self, meshes) -> list[str]:
        """The public ids of the distorted ``meshes``, in their order."""
        return [self.public[DISTORTED, m] for m in meshes]

    # ---- buffers ------------------------------------------------------------------------------
    def _framing(self, obj: str):
        return meshbuf.framing(self.dataset.reference(obj))

    def _buffer(self, public_id: str | None, obj: str | None = None) -> bytes:
        """The encoded candidate ``public_id``, or (``public_id`` None) ``obj``'s reference view."""
        if public_id is None:
            return meshbuf.encode(self.dataset.reference(obj), *self.framing(obj))
        role, name = self.named[public_id]
        if role == REFERENCE:
            return meshbuf.encode(_reordered(self.dataset.reference(name), public_id),
                                  *self.framing(name))
        record = self.meshes[name]
        return meshbuf.encode(load_mesh(record.path), *self.framing(record.object))

    def known(self, public_id: str) -> bool:
        """Whether ``public_id`` is one of this study's mesh ids."""
        return public_id in self.named

    def etag(self, what: str) -> str:
        """The HTTP ETag of the buffer ``what``: a hash of the buffer format's version,
        dataset.json and ``what``."""
        key = f"{meshbuf.VERSION}:{self._sha}:{what}".encode()
        return '"' + hashlib.sha256(key).hexdigest()[:32] + '"'


def _reordered(mesh: trimesh.Trimesh, public_id: str) -> trimesh.Trimesh:
    """The same triangles with the vertices and the faces in an order drawn from ``public_id``."""
    rng = np.random.default_rng(int.from_bytes(hashlib.sha256(public_id.encode()).digest()[:8],
                                               "big"))
    order = rng.permutation(len(mesh.vertices))
    where = np.empty_like(order)
    where[order] = np.arange(len(order))
    faces = where[np.asarray(mesh.faces)][rng.permutation(len(mesh.faces))]
    return trimesh.Trimesh(np.asarray(mesh.vertices)[order], faces, process=False)
