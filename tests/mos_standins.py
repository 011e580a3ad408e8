"""Stand-in meshes for the published mesh-quality score tables, written at the paths each table
names, so that ``import-scores`` → ``measure`` → ``report`` runs on the real tables without the
datasets' meshes (which their authors distribute; none is copied here).

Each object's reference is a small bumpy sphere (162 vertices, its shape seeded by the object's
name). Each rated mesh is that reference distorted the way the table says, as far as it says:

- Nehmé et al. (``Yana_TAP_2021_*.csv``, IDs ``Object_Kind_Level``): ``QuantGeom`` quantizes the
  positions (coarser with the level), ``SimpMesh`` and ``SimpVal`` simplify (fewer faces with
  the level), ``QuantLAB`` (colour quantization) leaves the geometry as it is, ``Ref_0`` *is*
  the reference file;
- SJTU-TMQA (``CLASS``, ``ATTACK`` = ``L01``…): ``gn`` noise, ``qp`` and ``qpqt`` position
  quantization, ``simp`` and ``simpNoTex`` simplification, each worse with the level; ``ds`` and
  ``JPEG`` (texture only) the reference's geometry; ``qpqtJPEG``'s nine levels are three
  quantizations × three JPEG qualities (levels 1–3, 4–6, 7–9 share a geometry), as its scores
  suggest;
- TSMD (``…_dec0.30_qp10_qt9_cqlevel_43.obj``): simplified to the ``dec`` fraction of the faces,
  positions quantized to ``qp`` bits; ``qt`` and ``cqlevel`` (texture) change nothing;
- TexturedMeshQuality (``…_simpL3_qp10_qt8.obj`` in a ``JPEG_…`` folder): simplified by
  ``simpL`` (1 mild … 10 strong), quantized to ``qp`` bits; every texture variant of one
  (simpL, qp) has the same geometry (95 rows, 42 geometries in the published head).

For the recipes whose tables are not public here, :data:`REPLICAS` writes a table in the
layout the recipe describes (made-up scores) and its stand-ins.

Deterministic: the same table gives byte-identical files. Run as a script::

    python tests/mos_standins.py TABLE.csv --out DIR

writes the meshes of TABLE under DIR (the folder to pass as ``import-scores --meshes``).
"""
from __future__ import annotations

import argparse
import re
import zlib
from pathlib import Path

import fast_simplification
import numpy as np
import pandas as pd
import trimesh

ROOT = Path(__file__).resolve().parent.parent
SHARED_TABLES = ROOT.parent / "shared" / "mos-tables"
TABLES = ("Yana_TAP_2021_ACR-HR.csv", "Yana_TAP_2021_DSIS.csv", "Yana_TAP_2021_SAMVIQ.csv",
          "SJTU-TMQA.csv", "TSMD.csv", "TexturedMeshQuality.head.csv")
REFERENCE, SIGNAL = "REF_OBJ_LOCATION", "SIGNAL_OBJ_LOCATION"


def reference_mesh(name: str, subdivisions: int = 2) -> trimesh.Trimesh:
    """A bumpy, slightly stretched icosphere (162 vertices; 42 with ``subdivisions=1``), its
    shape seeded by ``name``."""
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    v = sphere.vertices
    a, phase = rng.uniform(2, 4, 3), rng.uniform(0, 2 * np.pi, 3)
    radius = 1 + 0.12 * np.sin(a[0] * v[:, 0] + phase[0]) * np.cos(a[1] * v[:, 1] + phase[1]) \
        + 0.05 * np.sin(a[2] * v[:, 2] + phase[2])
    scale = rng.uniform(0.8, 1.25, 3)
    return trimesh.Trimesh(v * radius[:, None] * scale, sphere.faces, process=False)


def quantize(mesh: trimesh.Trimesh, bits: float) -> trimesh.Trimesh:
    """Positions rounded to a grid of 2**bits cells along the bounding box's largest side."""
    lo = mesh.vertices.min(axis=0)
    step = np.ptp(mesh.vertices, axis=0).max() / 2.0 ** bits
    return trimesh.Trimesh(lo + np.round((mesh.vertices - lo) / step) * step, mesh.faces,
                           process=False)


def simplify(mesh: trimesh.Trimesh, keep: float) -> trimesh.Trimesh:
    """Quadric simplification to the fraction ``keep`` of the faces (1: unchanged)."""
    if keep >= 1:
        return mesh
    v, f = fast_simplification.simplify(mesh.vertices, mesh.faces, 1 - keep)
    return trimesh.Trimesh(v, f, process=False)


def noise(mesh: trimesh.Trimesh, sigma: float, seed: str) -> trimesh.Trimesh:
    """Gaussian displacement of σ × the bounding-box diagonal, seeded by ``seed``."""
    rng = np.random.default_rng(zlib.crc32(seed.encode()))
    diagonal = np.linalg.norm(np.ptp(mesh.vertices, axis=0))
    return trimesh.Trimesh(mesh.vertices + rng.normal(0, sigma * diagonal, mesh.vertices.shape),
                           mesh.faces, process=False)


# one function per dataset: a table row → the recipe of its rated mesh, a tuple of steps
def _yana(row) -> tuple:
    _, kind, level = re.fullmatch(r"(.+)_([^_]+)_(\d+)", row["ID"]).groups()
    level = int(level)
    return {"QuantGeom": (("quantize", 9 - level),),
            "SimpMesh": (("simplify", 0.6 ** level),),
            "SimpVal": (("simplify", 0.7 ** level),),
            "QuantLAB": (), "Ref": ()}[kind]


def _sjtu(row) -> tuple:
    kind, level = row["CLASS"], int(row["ATTACK"].lstrip("L"))
    return {"gn": (("noise", 0.002 * 1.7 ** level),),
            "qp": (("quantize", 11 - level),),
            "qpqt": (("quantize", 10.5 - level),),
            "qpqtJPEG": (("quantize", 10.25 - (level - 1) // 3),),
            "simp": (("simplify", 0.65 ** level),),
            "simpNoTex": (("simplify", 0.55 ** level),),
            "ds": (), "JPEG": ()}[kind]


def _tsmd(row) -> tuple:
    dec, qp = re.search(r"_dec([\d.]+)_qp(\d+)_", row["ID"]).groups()
    return (("simplify", float(dec)), ("quantize", int(qp)))


def _textured(row) -> tuple:
    simp, qp = re.search(r"_simpL(\d+)_qp(\d+)_qt\d+\.obj$", row[SIGNAL]).groups()
    return (("simplify", 1 - 0.09 * int(simp)), ("quantize", int(qp)))


RECIPES = {"Yana_TAP_2021": _yana, "SJTU-TMQA": _sjtu, "TSMD": _tsmd,
           "TexturedMeshQuality": _textured}


def recipe_of(table: Path):
    for prefix, recipe in RECIPES.items():
        if table.name.startswith(prefix):
            return recipe
    raise ValueError(f"{table.name}: no stand-in recipe (known: {', '.join(RECIPES)})")


def _apply(mesh: trimesh.Trimesh, steps: tuple, seed: str) -> trimesh.Trimesh:
    for step, value in steps:
        mesh = noise(mesh, value, seed) if step == "noise" else \
            quantize(mesh, value) if step == "quantize" else simplify(mesh, value)
    return mesh


def write_obj(mesh: trimesh.Trimesh, path: Path) -> None:
    """A plain OBJ (vertices with 9 significant digits, 1-based faces)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in mesh.vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in mesh.faces]
    path.write_text("\n".join(lines) + "\n")


def write_standins(table: Path, root: Path) -> dict[str, int]:
    """Write the reference and rated meshes ``table`` names under ``root``; counts of files."""
    recipe = recipe_of(table)
    rows = pd.read_csv(table, dtype=str, keep_default_na=False)
    references: dict[str, trimesh.Trimesh] = {}
    done: dict[tuple, trimesh.Trimesh] = {}
    for row in rows.to_dict("records"):
        ref_path = row[REFERENCE]
        if ref_path not in references:
            references[ref_path] = reference_mesh(ref_path.split("/")[-1])
            write_obj(references[ref_path], root / ref_path)
        if row[SIGNAL] == ref_path:
            continue                      # the reference rated as a stimulus: its own file
        steps = recipe(row)
        key = (ref_path, steps, row[SIGNAL] if any(s == "noise" for s, _ in steps) else None)
        if key not in done:
            done[key] = _apply(references[ref_path], steps, row[SIGNAL])
        write_obj(done[key], root / row[SIGNAL])
    return {"references": len(references), "rated": len(rows)}


# ------------------------------------------------- replicas of tables that are not public here

NEHME_VR_HEADER = ["Stimuli", "Source_model", "Distortion_type", "Distortion_type_aka",
                   "Distortion_strength", "Viewpoint", "Animation", "MOS", "CI",
                   "recovered MOS by MLE", "CI of the recovered scores (by MLE) "]
NEHME_SOURCES = ("Aix", "Ari", "Chameleon", "Fish", "Samurai")
NEHME_KINDS = {"QuantGeom": "QGeo", "QuantLAB": "QCol", "SimpMesh": "SGeo", "SimpVal": "SCol"}


def _replica_score(rng, severity: float, low: float, high: float, worse_is_lower=True) -> float:
    """A made-up score that moves with ``severity`` (0 mild … 1 strong), with noise."""
    value = float(np.clip(1 - severity + rng.normal(0, 0.12), 0, 1))
    value = value if worse_is_lower else 1 - value
    return round(low + (high - low) * value, 4)


def write_nehme_vr(table: Path, meshes: Path) -> None:
    """``All_Stimuli_MOS_and_MLE.csv`` of Nehmé et al. (TVCG 2021) in its published header and
    stimulus naming (5 sources × 4 kinds × 4 strengths × 3 viewpoints × 2 animations = 480
    rows; the scores are made up), meshes as ``{S}/{S}_{kind}_{strength}.obj`` and
    ``{S}/{S}_Ref_0.obj`` under ``meshes`` (the layout the MAPPE table of these stimuli gives)."""
    rng = np.random.default_rng(5)
    rows = []
    for source in NEHME_SOURCES:
        ref = reference_mesh(f"{source}_Ref_0.obj")
        write_obj(ref, meshes / source / f"{source}_Ref_0.obj")
        for kind, aka in NEHME_KINDS.items():
            for strength in (1, 2, 3, 4):
                steps = _yana({"ID": f"{source}_{kind}_{strength}"})
                write_obj(_apply(ref, steps, ""), meshes / source / f"{source}_{kind}_{strength}.obj")
                for vp in (1, 2, 3):
                    for anim in ("R", "Z"):
                        mos = _replica_score(rng, strength / 4, 1, 5)
                        rows.append([f"{source}_{kind}_{strength}_{vp}_{anim}", source, kind,
                                     aka, strength, vp, anim, mos, 0.3, mos, 0.28])
    pd.DataFrame(rows, columns=NEHME_VR_HEADER).to_csv(table, index=False)


def _smooth(mesh: trimesh.Trimesh, iterations: int) -> trimesh.Trimesh:
    smoothed = mesh.copy()
    trimesh.smoothing.filter_laplacian(smoothed, lamb=0.5, iterations=iterations)
    return trimesh.Trimesh(smoothed.vertices, mesh.faces, process=False)


def _write_transcribed(table: Path, meshes: Path, objects, kinds, kind_column: str,
                       level_column: str, levels) -> None:
    """A transcribed CSV (reference, distorted, kind, level, MOS; an impairment score, lower is
    better, made up) with noisy or smoothed stand-ins as files at the top of ``meshes``."""
    rng = np.random.default_rng(len(objects) * 31 + len(kinds))
    rows = []
    for obj in objects:
        ref = reference_mesh(f"{obj}.obj")
        write_obj(ref, meshes / f"{obj}.obj")
        for kind in kinds:
            for level in levels:
                name = f"{obj}_{kind}_{level}.obj"
                mesh = (_smooth(ref, 3 * level) if kind.startswith("smoothing") else
                        noise(ref, 0.002 * 2 ** level, name))
                write_obj(mesh, meshes / name)
                rows.append({"reference": f"{obj}.obj", "distorted": name, kind_column: kind,
                             level_column: level,
                             "MOS": _replica_score(rng, level / max(levels), 0, 10,
                                                   worse_is_lower=False)})
    pd.DataFrame(rows).to_csv(table, index=False)


def write_liris_epfl(table: Path, meshes: Path) -> None:
    """The transcription of the LIRIS/EPFL General-Purpose sheet the recipe describes."""
    _write_transcribed(table, meshes, ("Armadillo", "Dyno", "RockerArm", "Venus"),
                       ("noise-whole", "noise-smooth", "noise-rough", "noise-intermediate",
                        "smoothing-whole"), "kind", "level", (1, 2, 3))


def write_liris_masking(table: Path, meshes: Path) -> None:
    """The transcription of the LIRIS Masking sheet the recipe describes."""
    _write_transcribed(table, meshes, ("Armadillo", "Bimba", "Dyno", "Lion"),
                       ("smooth", "rough"), "region", "strength", (1, 2, 3))


REPLICAS = {"All_Stimuli_MOS_and_MLE.csv": write_nehme_vr,
            "liris_epfl_mos.csv": write_liris_epfl,
            "liris_masking_mos.csv": write_liris_masking}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("table", type=Path)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    counts = write_standins(args.table, args.out)
    print(f"{args.out}: {counts['references']} references, {counts['rated']} rated meshes")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
