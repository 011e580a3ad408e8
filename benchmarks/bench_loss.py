"""Benchmark of metrics.torch.SAUCDLoss (forward + backward) against a Chamfer loss.

Meshes: pymeshlab's sample bunny decimated to about N vertices (bench_spectrum.bunny). For each N
and device (CPU, and CUDA when present) it times, on a batch of B noisy copies of the mesh
(minimum over --repeats runs after one warm-up):

  setup     SAUCDLoss(faces, reference): the one-off dense eigendecomposition of D − A (CPU)
  saucd     loss(vertices) forward + backward, vertices (B, N, 3)
  chamfer   --samples surface samples of each prediction (metrics.torch.surface_samples) against
            --samples reference samples, metrics.torch.chamfer_distance, forward + backward

and prints a Markdown table with the ratio saucd / chamfer. No assertions: numbers only.

Usage: python benchmarks/bench_loss.py [--sizes 1000 3000 6000] [--batch 8] [--samples 10000]
       [--dtype float32|float64] [--repeats 3] [--threads T]
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np
import torch

from bench_spectrum import bunny
from metrics.torch import SAUCDLoss, chamfer_distance, surface_samples


def seconds(step, repeats: int) -> float:
    """Minimum wall time of ``step()`` over ``repeats`` runs, after one warm-up run."""
    step()
    best = float("inf")
    for _ in range(repeats):
        began = time.perf_counter()
        step()
        if torch.cuda.is_available():
            torch.cuda.synchronize()
        best = min(best, time.perf_counter() - began)
    return best


def measure(n: int, device: str, args) -> dict:
    mesh = bunny(n)
    dtype = getattr(torch, args.dtype)
    began = time.perf_counter()
    loss = SAUCDLoss(mesh.faces, mesh.vertices)
    setup = time.perf_counter() - began
    loss = loss.to(device, dtype)
    rng = np.random.default_rng(0)
    scale = float(np.ptp(mesh.vertices, axis=0).max())
    noisy = mesh.vertices + rng.normal(0, 0.005 * scale, (args.batch, *mesh.vertices.shape))
    vertices = torch.tensor(noisy, dtype=dtype, device=device, requires_grad=True)
    generator = torch.Generator().manual_seed(0)
    target = surface_samples(torch.tensor(mesh.vertices, dtype=dtype, device=device), mesh.faces,
                             args.samples, generator)

    def saucd_step():
        vertices.grad = None
        loss(vertices).backward()

    def chamfer_step():
        vertices.grad = None
        samples = surface_samples(vertices, mesh.faces, args.samples, generator)
        chamfer_distance(samples, target[None]).mean().backward()

    return {"n": len(mesh.vertices), "device": device, "setup": setup,
            "saucd": seconds(saucd_step, args.repeats), "chamfer": seconds(chamfer_step, args.repeats)}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 3000, 6000])
    parser.add_argument("--batch", type=int, default=8)
    parser.add_argument("--samples", type=int, default=10_000)
    parser.add_argument("--dtype", choices=["float32", "float64"], default="float32")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    args = parser.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    devices = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
    print(f"batch {args.batch}, {args.dtype}, Chamfer on {args.samples} samples per mesh, "
          f"torch {torch.__version__}, {torch.get_num_threads()} threads, load {os.getloadavg()[0]:.2f}")
    print("| N | device | setup (s, once) | SAUCD fwd+bwd (ms) | Chamfer fwd+bwd (ms) | SAUCD / Chamfer |")
    print("|---|---|---|---|---|---|")
    for n in args.sizes:
        for device in devices:
            r = measure(n, device, args)
            print(f"| {r['n']} | {device} | {r['setup']:.1f} | {1e3 * r['saucd']:.1f} | "
                  f"{1e3 * r['chamfer']:.1f} | {r['saucd'] / r['chamfer']:.3g} |", flush=True)


if __name__ == "__main__":
    main()
