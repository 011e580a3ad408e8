"""Stand-in meshes for the Geo-metric study (Wolski et al., SIGGRAPH Asia 2022), written at the
paths its ``Dataset.csv`` names, so that ``import-scores`` → ``import-values`` → ``report``
runs on the published tables without the study's meshes (Git LFS objects of about 18 MB each,
which its authors distribute; none is copied here).

Each base mesh's reference (``stimuli\\BFA01\\BFA01-ref.obj``) is a tiny bumpy sphere (42
vertices, its shape seeded by the base mesh's name), and each rated mesh that reference
distorted as its name says, as far as it says: ``Noise_f{f}_a{a}`` Gaussian noise growing with
the amplitude ``a``, ``Simp_p{p}`` quadric simplification keeping fewer faces as ``p`` falls,
``Smooth_i{i}`` ``i`` Laplacian smoothing steps. 2,500 files of about 2.5 kB: the tables'
metric values are the authors', so the meshes only have to exist and load.

Deterministic: the same table gives byte-identical files. Run as a script::

    python tests/geo_standins.py ../shared/geo-metric/Dataset.csv --out DIR

writes the meshes under DIR (the folder to pass as ``import-scores --meshes``).
"""
from __future__ import annotations

import argparse
import re
from pathlib import Path

import pandas as pd
import trimesh

from mos_standins import ROOT, _smooth, noise, reference_mesh, simplify, write_obj

SHARED = ROOT.parent / "shared" / "geo-metric"
DATASET = "Dataset.csv"


def distorted(reference: trimesh.Trimesh, stem: str) -> trimesh.Trimesh:
    """``reference`` distorted as the stimulus name ``stem`` (``BFA01-Simp_p12.50``) says."""
    if match := re.search(r"-Noise_f[\d.]+_a([\d.]+)$", stem):
        return noise(reference, 0.0008 * float(match[1]) ** 0.5, stem)
    if match := re.search(r"-Simp_p([\d.]+)$", stem):
        return simplify(reference, 0.3 + float(match[1]) / 50)
    if match := re.search(r"-Smooth_i(\d+)$", stem):
        return _smooth(reference, int(match[1]))
    raise ValueError(f"{stem}: not a Geo-metric stimulus name")


def write_standins(table: Path, root: Path) -> dict[str, int]:
    """Write the reference and rated meshes ``table`` (``Dataset.csv``) names under ``root``;
    counts of files written."""
    rows = pd.read_csv(table, dtype=str, keep_default_na=False)
    references: dict[str, trimesh.Trimesh] = {}
    rated = set()
    for ref, path in zip(rows["ref_filepath"], rows["dst_filepath"]):
        ref, path = ref.replace("\\", "/"), path.replace("\\", "/")
        if ref not in references:
            references[ref] = reference_mesh(Path(ref).parent.name, subdivisions=1)
            write_obj(references[ref], root / ref)
        if path != ref and path not in rated:
            rated.add(path)
            write_obj(distorted(references[ref], Path(path).stem), root / path)
    return {"references": len(references), "rated": len(rated)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("table", type=Path, help="the study's Dataset.csv")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    counts = write_standins(args.table, args.out)
    print(f"{args.out}: {counts['references']} references, {counts['rated']} rated meshes")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
