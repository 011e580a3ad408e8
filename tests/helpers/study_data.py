"""Small study datasets, and what a simulated participant may know that the page does not: the
distortion level behind each public mesh id."""
from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import trimesh

from shape_grading.dataset.reader import FORMAT, Dataset
from shape_grading.fileio import sha256_file, write_json
from shape_grading.meshio import save_ply

KINDS = ("impulse", "lowerResolution", "outlyingReconNoise", "poissonReconNoise", "smoothness",
         "unproportionalScaling", "whiteNoise")


def make_dataset(root, objects=("bunny", "cup"), reference=None, names=None, seed=0):
    """A small dataset folder (docs/formats.md): each object's reference and its distorted meshes.

    ``reference(obj)`` builds the reference mesh (default: an 80-face icosphere stretched per
    object); distorted meshes are the reference with Gaussian vertex noise growing with level.
    ``names`` lists (kind, level) pairs (default: all 28).
    """
    rng = np.random.default_rng(seed)
    names = names or [(k, lv) for k in KINDS for lv in (1, 2, 3, 4)]
    info = {"format": FORMAT, "seed": seed, "profile": "test", "manifest": {}, "software": {},
            "objects": {}, "meshes": []}
    for i, obj in enumerate(objects):
        ref = reference(obj) if reference else trimesh.creation.icosphere(subdivisions=1)
        if not reference:
            ref.vertices = ref.vertices * [1.0 + 0.3 * i, 1.0, 0.8] + [2.0, -1.0, 0.5]
        path = root / "reference" / f"{obj}.ply"
        save_ply(ref, path)
        info["objects"][obj] = {"path": f"reference/{obj}.ply", "sha256": sha256_file(path),
                                "vertices": len(ref.vertices), "faces": len(ref.faces)}
        for kind, level in names:
            name = f"{obj}_{kind}_{level}"
            noisy = trimesh.Trimesh(ref.vertices + rng.normal(0, 0.01 * level, ref.vertices.shape),
                                    ref.faces, process=False)
            path = root / "distorted" / f"{name}.ply"
            save_ply(noisy, path)
            info["meshes"].append({"name": name, "object": obj, "kind": kind, "level": level,
                                   "params": {}, "path": f"distorted/{name}.ply",
                                   "vertices": len(noisy.vertices), "faces": len(noisy.faces),
                                   "sha256": sha256_file(path), "noop": False})
    write_json(root / "dataset.json", info)
    return root


def level_of(name: str) -> int:
    """The distortion level in a mesh name (``{object}_{kind}_{level}``)."""
    return int(name.rsplit("_", 1)[1])


class Oracle:
    """The mesh behind each public id of a study, read from its judgment file (table
    ``stimulus_ids``) and dataset: what the simulated participants judge by. The reference shown
    as a catch pair's candidate is level 0."""

    def __init__(self, db: Path, dataset: Path):
        meshes = {m.name: m for m in Dataset(dataset).meshes}
        con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
        rows = con.execute("SELECT public_id, role, name FROM stimulus_ids").fetchall()
        con.close()
        self.mesh = {pid: meshes[name] for pid, role, name in rows if role == "distorted"}
        self.references = {pid for pid, role, _ in rows if role == "reference"}

    def level(self, public_id: str) -> int:
        return 0 if public_id in self.references else self.mesh[public_id].level

    def name(self, public_id: str) -> str:
        return "reference" if public_id in self.references else self.mesh[public_id].name

    def better(self, left: str, right: str) -> str:
        """The less distorted of the two (the left one on a tie)."""
        return left if self.level(left) <= self.level(right) else right
