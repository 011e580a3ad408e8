"""Stimuli that share one geometry (docs/human-rated-datasets.md (Identical geometries)).

Colour- and texture-only distortions (colour quantization, JPEG textures) leave the geometry as
it was, and several texture variants of one simplified mesh share its geometry: a metric that
reads only the geometry gives all of them one value. Two meshes have the same geometry when the
project's loader gives the same vertex and face arrays (bit-identical positions merged, in the
file's order); :func:`geometry_sha256` is the digest of those arrays.
"""
from __future__ import annotations

import hashlib

import numpy as np
import trimesh


def geometry_sha256(mesh: trimesh.Trimesh) -> str:
    """sha256 of the vertex (float64) and face (int64) arrays, little-endian, in order."""
    digest = hashlib.sha256()
    vertices = np.ascontiguousarray(mesh.vertices, dtype="<f8")
    faces = np.ascontiguousarray(mesh.faces, dtype="<i8")
    for name, array in ((b"V", vertices), (b"F", faces)):
        digest.update(name + np.int64(array.shape[0]).tobytes())
        digest.update(array.tobytes())
    return digest.hexdigest()


def geometry_record(objects: dict, meshes: list[dict]) -> dict:
    """The import's ``geometry`` record from dataset.json's ``objects`` and ``meshes`` entries
    (each with ``geometry_sha256``).

    ``stimuli``: meshes; ``distinct``: distinct geometries among them; ``identical_to_reference``:
    meshes with their reference's geometry; ``groups``: every geometry that stands for more than
    one stimulus or is its reference's, as ``{"object", "geometry_sha256", "reference",
    "meshes"}`` in order of first appearance. Reference stimuli (``"reference": true``, the
    reference itself rated) are not counted: they are the reference.
    """
    meshes = [m for m in meshes if not m.get("reference")]
    by_key: dict[tuple[str, str], list[str]] = {}
    for m in meshes:
        by_key.setdefault((m["object"], m["geometry_sha256"]), []).append(m["name"])
    groups = []
    for (obj, sha), names in by_key.items():
        is_reference = objects.get(obj, {}).get("geometry_sha256") == sha
        if len(names) > 1 or is_reference:
            groups.append({"object": obj, "geometry_sha256": sha, "reference": is_reference,
                           "meshes": names})
    return {"stimuli": len(meshes), "distinct": len(by_key),
            "identical_to_reference": sum(len(g["meshes"]) for g in groups if g["reference"]),
            "groups": groups}
