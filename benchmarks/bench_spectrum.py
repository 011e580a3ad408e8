"""Benchmark of metrics.spectrum() against dense LAPACK baselines on real-mesh Laplacians.

Meshes: pymeshlab's sample bunny decimated (fast_simplification) to about N vertices. For each
N, on the same cotan Laplacian L, it times (minimum over --repeats runs, methods interleaved):

  ours        metrics.spectrum(mesh): Laplacian assembly + exact (λ, F) engine
  eigvals     scipy.linalg.eigh(L.toarray(), eigvals_only=True) — eigenvalues only
  eigh        scipy.linalg.eigh(L.toarray()) with eigenvectors, then F = ‖UᵀX‖
  eig32       numpy.linalg.eig(L.toarray().astype(float32)) (general, non-symmetric), then F

and prints seconds, the ratios ours/eigvals, ours/eigh, ours/eig32, the accuracy of ours
against eigh, and the peak memory of each method measured in a fresh subprocess (growth of
the peak resident set during the call, which includes LAPACK workspace; also tracemalloc's peak of numpy
allocations), in units of one dense N×N float64 array. The peak RSS is reset with Linux's
/proc/self/clear_refs before the call and read from VmHWM after it.

Usage: python benchmarks/bench_spectrum.py [--sizes 1000 2000 4000] [--repeats 3]
       [--eig32-max 2000] [--no-memory]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import fast_simplification
import numpy as np
import pymeshlab
import scipy.linalg
import trimesh

from metrics import laplacian, spectrum

BUNNY = Path(pymeshlab.__file__).parent / "tests" / "sample_meshes" / "bunny.obj"
METHODS = ("ours", "eigvals", "eigh", "eig32")


def bunny(vertices: int) -> trimesh.Trimesh:
    mesh = trimesh.load(BUNNY, force="mesh")
    v, f = fast_simplification.simplify(mesh.vertices, mesh.faces,
                                        target_reduction=1 - vertices / len(mesh.vertices))
    return trimesh.Trimesh(v, f, process=False)


def run(method: str, mesh: trimesh.Trimesh, matrix):
    """Run one method; returns (eigenvalues, amplitudes or None)."""
    centred = mesh.vertices - mesh.vertices.mean(axis=0)
    if method == "ours":
        result = spectrum(mesh, cache_dir=None)
        return result.eigenvalues, result.amplitudes
    if method == "eigvals":
        return scipy.linalg.eigh(matrix.toarray(), eigvals_only=True), None
    if method == "eigh":
        values, vectors = scipy.linalg.eigh(matrix.toarray())
        return values, np.linalg.norm(vectors.T @ centred, axis=1)
    if method == "eig32":
        values, vectors = np.linalg.eig(matrix.toarray().astype(np.float32))
        order = np.argsort(values.real)
        vectors = vectors[:, order].real.astype(np.float64)
        vectors /= np.linalg.norm(vectors, axis=0)
        return values.real[order], np.linalg.norm(vectors.T @ centred, axis=1)
    raise ValueError(method)


def accuracy(ours, reference, total):
    """(max |Δλ|/max λ, max per-cluster |Δ sqrt(ΣF²)|/‖X‖) with clusters of λ closer than 1e-6·max λ."""
    (lam, amp), (lam_ref, amp_ref) = ours, reference
    lam_ref = np.maximum(lam_ref, 0)
    scale = lam_ref.max()
    labels = np.concatenate([[0], np.cumsum(np.diff(lam_ref) > 1e-6 * scale)])
    per_cluster = lambda a: np.sqrt(np.bincount(labels, weights=a**2))  # noqa: E731
    return (np.abs(lam - lam_ref).max() / scale,
            np.abs(per_cluster(amp) - per_cluster(amp_ref)).max() / total)


def measure_memory(method: str, mesh_file: str) -> dict:
    """Peak memory of one method in a fresh subprocess (see _child)."""
    output = subprocess.run([sys.executable, __file__, "--_child", method, mesh_file],
                            check=True, capture_output=True, text=True).stdout
    return json.loads(output.strip().splitlines()[-1])


def _child(method: str, mesh_file: str) -> None:
    with np.load(mesh_file) as data:
        mesh = trimesh.Trimesh(data["vertices"], data["faces"], process=False)
    matrix = laplacian(mesh)
    run(method, trimesh.creation.icosphere(subdivisions=1), laplacian(trimesh.creation.icosphere(1)))
    Path("/proc/self/clear_refs").write_text("5")     # Linux: reset the peak RSS (VmHWM) to now
    before = _status_bytes("VmRSS")
    tracemalloc.start()
    run(method, mesh, matrix)
    traced = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    print(json.dumps({"rss_growth": _status_bytes("VmHWM") - before, "traced_peak": traced}))


def _status_bytes(field: str) -> int:
    """A memory figure of this process from /proc/self/status, in bytes."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1]) * 1024
    raise KeyError(field)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 2000, 4000])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--eig32-max", type=int, default=2000,
                        help="skip the float32 general eig baseline above this N (it is slow)")
    parser.add_argument("--no-memory", action="store_true", help="skip the subprocess memory runs")
    parser.add_argument("--_child", nargs=2, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args._child:
        _child(*args._child)
        return 0

    print(f"load average at start: {os.getloadavg()}, cores: {os.cpu_count()}", flush=True)
    rows = []
    for size in args.sizes:
        mesh = bunny(size)
        n = len(mesh.vertices)
        matrix = laplacian(mesh)
        total = np.linalg.norm(mesh.vertices - mesh.vertices.mean(axis=0))
        methods = [m for m in METHODS if m != "eig32" or n <= args.eig32_max]
        seconds = {m: float("inf") for m in methods}
        results = {}
        for _ in range(args.repeats):
            for method in methods:
                start = time.perf_counter()
                results[method] = run(method, mesh, matrix)
                seconds[method] = min(seconds[method], time.perf_counter() - start)
        row = {"N": n, **{f"{m}_s": seconds[m] for m in methods}}
        row["err_lambda"], row["err_F"] = accuracy(results["ours"], results["eigh"], total)
        if "eig32" in results:
            row["eig32_err_lambda"], row["eig32_err_F"] = accuracy(results["eig32"], results["eigh"], total)
        row["seconds_per_N3"] = seconds["ours"] / n**3
        if not args.no_memory:
            with tempfile.TemporaryDirectory() as folder:
                mesh_file = os.path.join(folder, "mesh.npz")
                np.savez(mesh_file, vertices=mesh.vertices, faces=mesh.faces)
                dense = n * n * 8
                for method in methods:
                    memory = measure_memory(method, mesh_file)
                    row[f"{method}_rss"] = memory["rss_growth"] / dense
                    row[f"{method}_traced"] = memory["traced_peak"] / dense
        rows.append(row)
        print_row(row, methods, header=len(rows) == 1)
    print(f"load average at end: {os.getloadavg()}")
    return 0


def print_row(row, methods, header):
    if header:
        print(f"{'N':>5} | " + " ".join(f"{m + ' s':>9}" for m in METHODS)
              + " | ours/eigvals ours/eigh ours/eig32 | err λ    err F    | peak memory, in N×N float64 "
              "arrays (rss growth / tracemalloc)")
    times = " ".join(f"{row[m + '_s']:9.3f}" if m + "_s" in row else f"{'-':>9}" for m in METHODS)
    ratio = lambda m: f"{row['ours_s'] / row[m + '_s']:.2f}" if m + "_s" in row else "-"  # noqa: E731
    memory = "  ".join(f"{m} {row[m + '_rss']:.2f}/{row[m + '_traced']:.2f}"
                       for m in methods if m + "_rss" in row)
    print(f"{row['N']:5d} | {times} | {ratio('eigvals'):>12} {ratio('eigh'):>9} {ratio('eig32'):>10} | "
          f"{row['err_lambda']:.1e}  {row['err_F']:.1e} | {memory}", flush=True)
    if "eig32_err_lambda" in row:
        print(f"      eig32 accuracy vs eigh: err λ {row['eig32_err_lambda']:.1e}, err F "
              f"{row['eig32_err_F']:.1e}; ours: {row['seconds_per_N3']:.2e} s/N³", flush=True)


if __name__ == "__main__":
    sys.exit(main())
