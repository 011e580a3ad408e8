"""metrics.msdm2 against MEPP2's own MSDM2, in both readings (interpolation="mepp2", the default,
and "barycentric"), and what the choice does to the benchmark.

Needs a build of MEPP2's MSDM2 test program that prints ``Calculated MSDM2 : VALUE`` and, given a
third argument, writes the map (one value per degraded vertex): ``DRIVER ORIGINAL DEGRADED MAP``
(tests/fixtures/mepp2/README.md says how the fixtures' driver was built). Nothing of MEPP2 is
part of this project; the script only runs that program.

Pairs: cow and bimba (tests/fixtures/mepp2), armadillo (simplified vs original; the fixture's
copy), and every mesh of ``--objects`` in a built dataset (``shape-grading build``) against its
reference. Each mesh is read with meshinput.as_mesh and written to OFF with exact float64
coordinates, so MEPP2 sees what metrics.msdm2 sees. Both directions of every pair are run.

Prints a Markdown table per reading: one-way and symmetric global values against MEPP2's
(median / max relative error; directions where MEPP2's value is round-off, below 1e-9, left out)
and the Spearman correlation of the maps on the vertices where MEPP2's map is above 1e-9
(median / min; only where MEPP2 read the same number of vertices). With ``--scores`` (a
human_scores.csv of that dataset, e.g. from ``shape-grading run`` or ``simulate`` + ``scores``)
it also prints the average SROCC (with its bootstrap interval) and the monotonicity row of both
readings over the whole dataset.

Usage: python benchmarks/msdm2_vs_mepp2.py --driver PATH --dataset DIR [--objects bunny]
       [--scores human_scores.csv] [--work DIR]
"""
from __future__ import annotations

import argparse
import json
import lzma
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import spearmanr

from meshinput import as_mesh
from metrics import msdm2 as M

ROOT = Path(__file__).resolve().parent.parent
FIXTURES = ROOT / "tests" / "fixtures"
ROUND_OFF = 1e-9


def write_off(mesh, path: Path) -> None:
    lines = ["OFF", f"{len(mesh.vertices)} {len(mesh.faces)} 0"]
    lines += [" ".join(repr(float(x)) for x in v) for v in mesh.vertices]
    lines += [f"3 {a} {b} {c}" for a, b, c in mesh.faces]
    path.write_text("\n".join(lines) + "\n")


def mepp2(driver: str, original: Path, degraded: Path, map_path: Path) -> tuple[float, np.ndarray]:
    out = subprocess.run([driver, str(original), str(degraded), str(map_path)],
                         capture_output=True, text=True, check=True).stdout
    value = next(float(line.split(":", 1)[1]) for line in out.splitlines()
                 if line.startswith("Calculated MSDM2"))
    return value, np.loadtxt(map_path, ndmin=1)


def pairs(dataset: Path | None, objects: list[str], work: Path):
    armadillo = work / "armadillo.obj"
    if not armadillo.is_file():
        armadillo.write_bytes(lzma.decompress((FIXTURES / "mepp2" / "armadillo.obj.xz").read_bytes()))
    yield "cow", FIXTURES / "mepp2" / "cow_simp.off", FIXTURES / "mepp2" / "cow.off"
    yield "bimba", FIXTURES / "mepp2" / "bimba_deformed.obj", FIXTURES / "mepp2" / "bimba_original.off"
    yield "armadillo", FIXTURES / "mepp2" / "armadillo_simplified.obj", armadillo
    if dataset is not None:
        for mesh in json.loads((dataset / "dataset.json").read_text())["meshes"]:
            if mesh["object"] in objects:
                yield (mesh["name"], dataset / mesh["path"],
                       dataset / "reference" / f"{mesh['object']}.ply")


def compare(driver: str, name: str, test_path: Path, ref_path: Path, work: Path) -> dict:
    test, ref = as_mesh(test_path), as_mesh(ref_path)
    t_off, r_off = work / f"{name}.test.off", work / f"{name}.ref.off"
    write_off(test, t_off)
    write_off(ref, r_off)
    row = {"pair": name}
    for d, (a, b, a_off, b_off) in {"fwd": (test, ref, t_off, r_off),
                                    "bwd": (ref, test, r_off, t_off)}.items():
        theirs, their_map = mepp2(driver, b_off, a_off, work / f"{name}.{d}.map")
        row[f"MEPP2_{d}"] = theirs
        for reading in M.INTERPOLATIONS:
            local = M.vertex_distortion(a, b, interpolation=reading)
            row[f"{reading}_{d}"] = float(np.mean(local ** 3) ** (1 / 3))
            keep = their_map > ROUND_OFF
            if len(their_map) == len(local) and keep.sum() > 2:
                row[f"{reading}_{d}_rho"] = float(spearmanr(local[keep], their_map[keep])[0])
    return row


def agreement(rows: list[dict]) -> str:
    lines = ["| reading | one-way value vs MEPP2: median / max rel. error | symmetric: median / max "
             "| map Spearman: median / min | one-way values over 1 % |", "|---|---|---|---|---|"]
    for reading in M.INTERPOLATIONS:
        one, sym, rho = [], [], []
        for r in rows:
            for d in ("fwd", "bwd"):
                if r[f"MEPP2_{d}"] > ROUND_OFF:
                    one.append(abs(r[f"{reading}_{d}"] / r[f"MEPP2_{d}"] - 1))
                if f"{reading}_{d}_rho" in r:
                    rho.append(r[f"{reading}_{d}_rho"])
            theirs = (r["MEPP2_fwd"] + r["MEPP2_bwd"]) / 2
            sym.append(abs((r[f"{reading}_fwd"] + r[f"{reading}_bwd"]) / 2 / theirs - 1))
        over = sum(e > 0.01 for e in one)
        lines.append(f"| {reading} | {100 * np.median(one):.2f} % / {100 * max(one):.2f} % | "
                     f"{100 * np.median(sym):.2f} % / {100 * max(sym):.2f} % | "
                     f"{np.median(rho):.4f} / {min(rho):.4f} | {over} of {len(one)} |")
    return "\n".join(lines)


def benchmark_rows(dataset: Path, scores: Path) -> str:
    from shape_grading.benchmark.correlation import Benchmark
    from shape_grading.benchmark.monotonicity import monotonicity, monotonicity_summary

    cells = []
    for mesh in json.loads((dataset / "dataset.json").read_text())["meshes"]:
        test = dataset / mesh["path"]
        ref = dataset / "reference" / f"{mesh['object']}.ply"
        for reading in M.INTERPOLATIONS:
            cells.append({"object": mesh["object"], "kind": mesh["kind"], "level": mesh["level"],
                          "metric": f"msdm2 ({reading})", "error": "",
                          "value": M.msdm2(test, ref, interpolation=reading)})
    table = pd.DataFrame(cells)
    lower = {m: True for m in table["metric"].unique()}
    tidy = Benchmark(table, pd.read_csv(scores), lower, n_boot=1000, seed=0).table()
    avg = tidy[(tidy["object"] == "average") & (tidy["criterion"] == "srocc")]
    mono = monotonicity_summary(monotonicity(table, lower))
    return ("average SROCC:\n" + avg.to_string(index=False) + "\n\nmonotonicity:\n"
            + mono.round(4).to_string())


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--driver", required=True, help="MEPP2 MSDM2 program (see above)")
    parser.add_argument("--dataset", type=Path, help="a built dataset folder")
    parser.add_argument("--objects", default="bunny", help="comma-separated objects to compare")
    parser.add_argument("--scores", type=Path, help="human_scores.csv for the benchmark rows")
    parser.add_argument("--work", type=Path, help="folder for the OFF files and maps")
    args = parser.parse_args(argv)
    work = args.work or Path(tempfile.mkdtemp(prefix="msdm2_vs_mepp2_"))
    work.mkdir(parents=True, exist_ok=True)
    rows = []
    for name, test, ref in pairs(args.dataset, args.objects.split(","), work):
        rows.append(compare(args.driver, name, test, ref, work))
        r = rows[-1]
        print(f"{name}: MEPP2 {r['MEPP2_fwd']:.6g} / {r['MEPP2_bwd']:.6g}; "
              + "; ".join(f"{m} {r[f'{m}_fwd']:.6g} / {r[f'{m}_bwd']:.6g}"
                          for m in M.INTERPOLATIONS), flush=True)
    print(f"\n{len(rows)} pairs, both directions\n\n{agreement(rows)}")
    if args.scores is not None and args.dataset is not None:
        print("\n" + benchmark_rows(args.dataset, args.scores))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
