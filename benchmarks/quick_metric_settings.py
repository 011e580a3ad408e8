"""CPU seconds per pair of the metrics the quick profile configures, at the metrics' defaults and
at the quick profile's ``measure`` settings (data_manifest.yaml), side by side in one process.

Pairs: each quick-profile reference (~800 faces) against a copy with Gaussian vertex noise
(0.2 % of its scale, seed 0); the render and sample caches are cleared before each call so that
every call renders and samples both meshes (measure renders a reference once per run and the
distance metrics of a pair share one set of samples, so its per-cell costs are lower).

Usage: python benchmarks/quick_metric_settings.py [--repeat 3]
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np
import trimesh

import metrics
from metrics import distance, rendered
from shape_grading.dataset.build import prepare_reference
from shape_grading.dataset.manifest import resolve


def cpu_seconds(call, repeat: int) -> float:
    """Least CPU seconds of ``repeat`` calls (the least is the least disturbed by other load)."""
    best = float("inf")
    for _ in range(repeat):
        for cache in (rendered._RENDER_CACHE, distance._SAMPLE_CACHE, distance._COMPARISON_CACHE):
            cache.clear()
        began = time.process_time()
        call()
        best = min(best, time.process_time() - began)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    recipe = resolve(profile="quick")
    quick = dict(recipe.measure)
    samples = quick.pop("samples", None)
    rng = np.random.default_rng(0)
    pairs = []
    for spec in recipe.objects:
        ref = prepare_reference(spec)[0]
        noisy = ref.vertices + rng.normal(0, 0.002 * ref.scale, ref.vertices.shape)
        pairs.append((spec.name, trimesh.Trimesh(noisy, ref.faces, process=False), ref))
    print(f"load average {', '.join(f'{x:.2f}' for x in os.getloadavg())}; quick settings "
          f"{recipe.measure}")
    names = sorted(set(quick) | ({"chamfer"} if samples else set()))
    total = {"default": 0.0, "quick": 0.0}
    for name in names:
        metric = metrics.get(name)
        options = {**quick.get(name, {}),
                   **({"samples": samples} if samples and "samples" in metric.options else {})}
        for obj, test, ref in pairs:
            default = cpu_seconds(lambda: metric(test, ref), args.repeat)
            cheap = cpu_seconds(lambda: metric(test, ref, **options), args.repeat)
            total["default"] += default
            total["quick"] += cheap
            print(f"{name:>12} {obj:>9}: default {default:6.3f} s, quick {cheap:6.3f} s CPU "
                  f"({cheap / default:.2f}×)  {options}")
    print(f"{'all':>22}: default {total['default']:6.3f} s, quick {total['quick']:6.3f} s CPU "
          f"({total['quick'] / total['default']:.2f}×); load average "
          f"{', '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
