"""Pair designs at equal judgments per object: Swiss vs ASAP vs random, on simulated observers.

One object of the default dataset's layout: 28 meshes (7 kinds x 4 levels), observers as
``simulate``'s (each mesh of a pair gets N(0, noise^2) added to its latent quality per
comparison; the quality is z-scored, so noise is in units of its spread). The latent quality
(``--truth``, each run in turn):

- ``levels``: -level (``simulate``'s default observers): 4 distinct values, 7 meshes tied at each;
- ``continuous``: every repetition a fresh N(0, 1) draw per mesh, no ties: continuous latent
  scores, as the ASAP paper's simulations have;
- ``msdm2``, ``chamfer``: a metric's goodness (-value) on the default dataset
  (``benchmarks/fixtures/default_metrics.csv``, measured by ``shape-grading measure``), the
  repetitions cycling through its 4 objects (``simulate --oracle METRIC``'s observers): no ties,
  but unevenly spaced (chamfer's values are heavy-tailed: a few meshes far below, most close).

A study is S sessions of 84 judgments (6 Swiss rounds x 14 pairs; every design spends the same
budget per session), S = 1, 2, 4, 8, so 84 ... 672 judgments per object. Designs:

- ``swiss``: the paper's Swiss system; ``random``: a fresh random pairing every round;
- ``asap``: ASAP batches drawn from the session's own answers (what ``--design asap`` does in
  ``simulate`` and ``study serve``, where sessions are independent);
- ``asap-pooled``: ASAP batches drawn from every answer of the object so far (the ASAP paper's
  setting, sessions played one after another).

Scores, the same estimators for every design, from the study's summed comparisons:

- ``map``: the Thurstone posterior mode with a N(0, 1) prior in probit units (ASAP's own model,
  ``designs.asap.posterior``), times 1.4826 to JOD; the figures and the first tables;
- ``jod``: pwcmp's posterior mode (``jod_scale``, its defaults). With one or two sessions most
  pairs are compared once and every such pair is unanimous; the posterior then often has no mode
  and the scores are where the optimiser stopped (the second tables);
- Swiss also with its mean points (``miu``, SROCC only).

Against the latent truth in JOD units (``q * 1.4826 / (noise * sqrt 2)``, since
P(i over j) = Phi((q_i - q_j) / (noise sqrt 2))), both centred: RMSE, and SROCC (at most 0.969
for ``levels``: the truth ties the 7 meshes of a level). Each point is the mean over --reps
repetitions with a 95 % interval (mean +- 1.96 standard errors); every design plays the same
repetitions (latent truth and random stream), so its difference from Swiss is also given paired.

Usage: python benchmarks/bench_designs.py [--reps 30] [--noise 0.25 0.5 1.0]
       [--truth levels continuous msdm2 chamfer] [--out DIR]
Prints tables per truth and noise and writes ``OUT/bench_designs.png`` (levels),
``OUT/bench_designs_{truth}.png`` for the others, and ``OUT/bench_designs_vs_swiss.png`` (every
design's SROCC minus Swiss's, paired; default out/bench).
"""
from __future__ import annotations

import argparse
import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import spearmanr

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from shape_grading.study import designs  # noqa: E402
from shape_grading.study.designs import asap  # noqa: E402
from shape_grading.outputs import metric_directions  # noqa: E402
from shape_grading.study.jod import SIGMA, jod_scale  # noqa: E402

SESSIONS = (1, 2, 4, 8)
DESIGNS = ("swiss", "asap", "asap-pooled", "random")
TRUTHS = ("levels", "continuous", "msdm2", "chamfer")
N_MESHES = 28
TRUTH_TITLES = {"levels": "-level (7 meshes tied per level)", "continuous": "N(0, 1) per mesh",
                "msdm2": "msdm2 of the default dataset", "chamfer": "chamfer of the default dataset"}
METRIC_FIXTURE = ROOT / "benchmarks" / "fixtures" / "default_metrics.csv"


def metric_qualities(metric: str) -> list[np.ndarray]:
    """Per object of the fixture: the metric's goodness for its 28 meshes, z-scored."""
    table = pd.read_csv(METRIC_FIXTURE)
    table = table[table["metric"] == metric].sort_values(["object", "kind", "level"])
    sign = -1.0 if metric_directions([metric])[metric] else 1.0
    out = []
    for _, group in table.groupby("object", sort=True):
        q = sign * group["value"].to_numpy(float)
        out.append((q - q.mean()) / q.std())
    return out


def latent(truth: str, rep: int, seed: int, cache: dict) -> np.ndarray:
    """The 28 latent qualities of repetition ``rep`` (mean 0, population std 1)."""
    if truth == "levels":
        levels = np.tile(np.arange(1, 5), N_MESHES // 4)
        return -(levels - levels.mean()) / levels.std()
    if truth == "continuous":
        q = np.random.default_rng([seed, rep, 7]).standard_normal(N_MESHES)
        return (q - q.mean()) / q.std()
    if truth not in cache:
        cache[truth] = metric_qualities(truth)
    return cache[truth][rep % len(cache[truth])]


def play(design: str, quality, noise, seeds, rng):
    if design == "asap-pooled":
        return asap.play(quality, noise, seeds, 6, rng, pooled=True)
    return designs.get(design).play(quality, noise, seeds, 6, rng)


def run(noises, reps: int, seed: int = 0, truths=("levels",)) -> dict:
    results, cache = {}, {}
    for truth in truths:
        for noise in noises:
            for design in DESIGNS:
                res = {key: np.full((reps, len(SESSIONS)), np.nan) for key in
                       ("rmse", "srocc", "rmse_jod", "srocc_jod", "srocc_miu")}
                for r in range(reps):
                    quality = latent(truth, r, seed, cache)
                    truth_jod = quality * SIGMA / (noise * math.sqrt(2))
                    truth_jod = truth_jod - truth_jod.mean()
                    rng = np.random.default_rng([seed, r, int(noise * 1000)])
                    counts = play(design, quality, noise, rng.integers(2**31, size=max(SESSIONS)),
                                  rng)
                    for k, s in enumerate(SESSIONS):
                        total = counts[:s].sum(axis=0)
                        with warnings.catch_warnings():
                            warnings.simplefilter("ignore")
                            fits = {"": asap.posterior(total)[0] * SIGMA, "_jod": jod_scale(total)}
                        for suffix, q in fits.items():
                            q = q - q.mean()
                            res["rmse" + suffix][r, k] = math.sqrt(np.mean((q - truth_jod) ** 2))
                            res["srocc" + suffix][r, k] = spearmanr(q, truth_jod)[0]
                        if design == "swiss":
                            res["srocc_miu"][r, k] = spearmanr(total.sum(axis=1), truth_jod)[0]
                results[truth, noise, design] = res
    return results


def interval(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mean = np.nanmean(x, axis=0)
    half = 1.96 * np.nanstd(x, axis=0, ddof=1) / math.sqrt(len(x))
    return mean, half


def report(results, noises, truth: str, suffix: str = "") -> str:
    lines = []
    for noise in noises:
        lines.append(f"\ntruth {truth}, scores "
                     f"{'jod (pwcmp posterior mode)' if suffix else 'map (Thurstone, N(0,1) prior)'}, "
                     f"noise {noise:g}")
        lines.append("| design | " + " | ".join(f"RMSE@{84 * s}" for s in SESSIONS) + " | "
                     + " | ".join(f"SROCC@{84 * s}" for s in SESSIONS) + " |")
        lines.append("|---|" + "---:|" * (2 * len(SESSIONS)))
        for design in DESIGNS:
            res = results[truth, noise, design]
            (m1, h1), (m2, h2) = interval(res["rmse" + suffix]), interval(res["srocc" + suffix])
            lines.append(f"| {design} | " + " | ".join(f"{a:.3f}±{b:.3f}" for a, b in zip(m1, h1))
                         + " | " + " | ".join(f"{a:.3f}±{b:.3f}" for a, b in zip(m2, h2)) + " |")
            if design == "swiss" and not suffix:
                m3, h3 = interval(res["srocc_miu"])
                lines.append("| swiss (miu) | " + " | ".join("" for _ in SESSIONS) + " | "
                             + " | ".join(f"{a:.3f}±{b:.3f}" for a, b in zip(m3, h3)) + " |")
        if suffix:
            continue
        # the same repetitions (latent truth and random stream) for every design: paired
        swiss = results[truth, noise, "swiss"]
        for key in ("rmse", "srocc"):
            lines.append(f"\n{key.upper()} minus swiss's, paired over the repetitions")
            lines.append("| design | " + " | ".join(f"{84 * s}" for s in SESSIONS) + " |")
            lines.append("|---|" + "---:|" * len(SESSIONS))
            for design in DESIGNS[1:]:
                m, h = interval(results[truth, noise, design][key] - swiss[key])
                lines.append(f"| {design} | " + " | ".join(f"{a:+.3f}±{b:.3f}" for a, b in zip(m, h))
                             + " |")
    return "\n".join(lines)


def figure(results, noises, truth: str, path: Path, reps: int) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = 84 * np.array(SESSIONS)
    fig, axes = plt.subplots(2, len(noises), figsize=(3.4 * len(noises), 5.6), squeeze=False)
    for c, noise in enumerate(noises):
        for row, key in enumerate(("rmse", "srocc")):
            ax = axes[row, c]
            for design in DESIGNS:
                m, h = interval(results[truth, noise, design][key])
                ax.plot(x, m, marker="o", ms=3, label=design)
                ax.fill_between(x, m - h, m + h, alpha=0.2)
            ax.set_xscale("log", base=2)
            ax.set_xticks(x, [str(v) for v in x])
            ax.set_xlabel("judgments per object")
            ax.set_ylabel("RMSE vs truth (JOD)" if key == "rmse" else "SROCC vs truth")
            ax.set_title(f"noise {noise:g}", fontsize=9)
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"Pair designs, 28 meshes, truth: {TRUTH_TITLES[truth]}; Thurstone MAP scores (JOD "
                 f"units), mean and 95 % interval over {reps} repetitions", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def figure_against_swiss(results, noises, truths, path: Path, reps: int) -> None:
    """SROCC minus Swiss's, paired over the repetitions: a row per truth, a column per noise."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = 84 * np.array(SESSIONS)
    fig, axes = plt.subplots(len(truths), len(noises), figsize=(3.4 * len(noises),
                                                              2.5 * len(truths)), squeeze=False)
    for r, truth in enumerate(truths):
        for c, noise in enumerate(noises):
            ax = axes[r, c]
            swiss = results[truth, noise, "swiss"]["srocc"]
            ax.axhline(0, color="C0", lw=1, label="swiss")
            for k, design in enumerate(DESIGNS[1:], start=1):
                m, h = interval(results[truth, noise, design]["srocc"] - swiss)
                ax.plot(x, m, marker="o", ms=3, color=f"C{k}", label=design)
                ax.fill_between(x, m - h, m + h, color=f"C{k}", alpha=0.2)
            ax.set_xscale("log", base=2)
            ax.set_xticks(x, [str(v) for v in x])
            ax.set_title(f"{truth}, noise {noise:g}", fontsize=9)
            ax.grid(alpha=0.3)
            if r == len(truths) - 1:
                ax.set_xlabel("judgments per object")
            if c == 0:
                ax.set_ylabel("SROCC − Swiss's")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"Pair designs against Swiss: SROCC difference on the same repetitions (mean and "
                 f"95 % interval over {reps}), Thurstone MAP scores", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--reps", type=int, default=30)
    parser.add_argument("--noise", type=float, nargs="+", default=[0.25, 0.5, 1.0])
    parser.add_argument("--truth", nargs="+", choices=TRUTHS, default=list(TRUTHS))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=str(ROOT / "out" / "bench"))
    args = parser.parse_args(argv)
    started = time.perf_counter()
    results = run(args.noise, args.reps, args.seed, args.truth)
    for truth in args.truth:
        print(report(results, args.noise, truth))
        print(report(results, args.noise, truth, "_jod"))
        path = Path(args.out) / ("bench_designs.png" if truth == "levels" else
                                 f"bench_designs_{truth}.png")
        figure(results, args.noise, truth, path, args.reps)
        print(f"\nfigure -> {path}")
    path = Path(args.out) / "bench_designs_vs_swiss.png"
    figure_against_swiss(results, args.noise, args.truth, path, args.reps)
    print(f"figure -> {path}")
    print(f"({time.perf_counter() - started:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
