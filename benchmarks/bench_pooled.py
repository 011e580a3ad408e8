"""Benchmark of the bootstrap of Kendall's tau-b, as pooled correlations need it.

``kendall_rows`` compares all pairs of a chunk of rows at once (O(n²) per row, in numpy) up to
``DENSE_KENDALL_MAX`` columns and calls scipy's O(n log n) ``kendalltau`` once per row above;
the bootstrap computes tau-b from each stimulus's count in the resample (its weight) with three
matrix products (``correlation.resampled_kendall``) up to ``COUNTS_KENDALL_MAX`` stimuli. This
prints, for several n, the seconds of 1,000 resamples each way, side by side in this process,
and their ratios, so the thresholds can be checked on the machine at hand; then the SROCC of resamples with ranks by sorting each
resample (``spearman_rows``) against ranks from counts (``correlation.resampled_ranks``); then one
pooled table the size of the largest pooled group of a published study (12,000 stimuli of 100
objects, one metric, 1,000 resamples), with each bootstrap unit (objects, stimuli within
objects).

Usage: python benchmarks/bench_pooled.py [--resamples 1000]
"""
from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from shape_grading.benchmark import correlation  # noqa: E402
from shape_grading.benchmark import pooled as pooled_module  # noqa: E402
from shape_grading.benchmark.pooled import ALL, Group, pooled  # noqa: E402


def _seconds(f) -> float:
    start = time.perf_counter()
    f()
    return time.perf_counter() - start


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--resamples", type=int, default=1000)
    args = parser.parse_args(argv)
    rng = np.random.default_rng(0)
    print(f"DENSE_KENDALL_MAX = {correlation.DENSE_KENDALL_MAX}, COUNTS_KENDALL_MAX = "
          f"{correlation.COUNTS_KENDALL_MAX}; seconds of {args.resamples} resamples")
    print(f"{'n':>6} {'all pairs':>10} {'scipy rows':>11} {'counts':>8} {'pairs/scipy':>12} "
          f"{'scipy/counts':>13}")
    for n in (50, 100, 128, 200, 400, 800, 1000, 1500, 3000):
        x = np.round(rng.normal(size=n), 1)          # ties, as in a MOS table
        y = np.round(x + rng.normal(size=n), 1)
        idx = rng.integers(0, n, (args.resamples, n))
        dense = _seconds(lambda: _dense(x[idx], y[idx])) if n <= 800 else float("nan")
        rows = _seconds(lambda: correlation._kendall_sorted_rows(x[idx], y[idx]))
        w = correlation.counts(idx, n)
        counts = _seconds(lambda: correlation.resampled_kendall(x, y, w))
        print(f"{n:>6} {dense:>10.3f} {rows:>11.3f} {counts:>8.3f} {dense / rows:>12.2f} "
              f"{rows / counts:>13.2f}")
    n = 12000
    x = rng.normal(size=n)
    y = x + rng.normal(size=n)
    idx = rng.integers(0, n, (200, n))
    sorting = _seconds(lambda: correlation.spearman_rows(x[idx], y[idx]))
    w = correlation.counts(idx, n)
    counting = _seconds(lambda: correlation.weighted_pearson(
        correlation.resampled_ranks(x, w), correlation.resampled_ranks(y, w), w))
    print(f"SROCC of 200 resamples of {n}: ranks by sorting {sorting:.2f} s, by counting "
          f"{counting:.2f} s, ratio {sorting / counting:.2f}")
    n_objects, per_object = 100, 120
    stimuli = pd.DataFrame({
        "metric": "m", "object": np.repeat([f"o{i}" for i in range(n_objects)], per_object),
        "kind": "k", "level": 1, "condition": "",
        "goodness": rng.normal(size=n_objects * per_object)})
    stimuli["human"] = stimuli["goodness"] + rng.normal(size=len(stimuli))
    for unit in pooled_module.UNITS:
        seconds = _seconds(lambda: pooled(stimuli, [Group(ALL, lambda t: np.ones(len(t), bool))],
                                          n_boot=args.resamples, unit=unit))
        print(f"pooled table, {len(stimuli)} stimuli of {n_objects} objects, one metric, "
              f"{args.resamples} resamples of the {unit}: {seconds:.1f} s")
    return 0


def _dense(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """kendall_rows' all-pairs path whatever n (the threshold lifted for the comparison)."""
    saved = correlation.DENSE_KENDALL_MAX
    correlation.DENSE_KENDALL_MAX = x.shape[1]
    try:
        return correlation.kendall_rows(x, y)
    finally:
        correlation.DENSE_KENDALL_MAX = saved


if __name__ == "__main__":
    raise SystemExit(main())
