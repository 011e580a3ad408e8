"""Pair designs at equal judgments per object: Swiss vs ASAP vs random, on simulated observers.

One object of the default dataset's layout: 28 meshes, 7 kinds x 4 levels, latent quality =
-level z-scored (``simulate``'s observers: each mesh of a pair gets N(0, noise^2) per comparison).
A study is S sessions of 84 judgments (6 Swiss rounds x 14 pairs; every design spends the same
budget per session), S = 1, 2, 4, 8, so 84 ... 672 judgments per object. Designs:

- ``swiss``: the paper's Swiss system; ``random``: a fresh random pairing every round;
- ``asap``: ASAP batches drawn from the session's own answers (what ``--design asap`` does in
  ``simulate`` and ``study serve``, where sessions are independent);
- ``asap-pooled``: ASAP batches drawn from every answer of the object so far (the ASAP paper's
  setting, sessions played one after another).

Scores, the same estimators for every design, from the study's summed comparisons:

- ``map``: the Thurstone posterior mode with a N(0, 1) prior in probit units (ASAP's own model,
  ``designs.asap.posterior``), times 1.4826 to JOD; the figure and the first table;
- ``jod``: pwcmp's maximum likelihood (``jod_scale``, its defaults). With one or two sessions
  most pairs are compared once, every such pair is unanimous and pwcmp's prior barely holds the
  scale, so its RMSE is large there (the second table);
- Swiss also with its mean points (``miu``, SROCC only).

Against the latent truth in JOD units (``q * 1.4826 / (noise * sqrt 2)``, since
P(i over j) = Phi((q_i - q_j) / (noise sqrt 2))), both centred: RMSE, and SROCC (at most 0.969:
the truth ties the 7 meshes of a level). Each point is the mean over --reps repetitions with a
95 % interval (mean +- 1.96 standard errors).

Usage: python benchmarks/bench_designs.py [--reps 30] [--noise 0.25 0.5 1.0] [--out DIR]
Prints a table per noise level and writes ``OUT/bench_designs.png`` (default out/bench).
"""
from __future__ import annotations

import argparse
import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from shape_grading.study import designs  # noqa: E402
from shape_grading.study.designs import asap  # noqa: E402
from shape_grading.study.jod import SIGMA, jod_scale  # noqa: E402

SESSIONS = (1, 2, 4, 8)
DESIGNS = ("swiss", "asap", "asap-pooled", "random")


def play(design: str, quality, noise, seeds, rng):
    if design == "asap-pooled":
        return asap.play(quality, noise, seeds, 6, rng, pooled=True)
    return designs.get(design).play(quality, noise, seeds, 6, rng)


def run(noises, reps: int, seed: int = 0) -> dict:
    levels = np.tile(np.arange(1, 5), 7)
    quality = -(levels - levels.mean()) / levels.std()
    results = {}
    for noise in noises:
        truth = quality * SIGMA / (noise * math.sqrt(2))
        truth = truth - truth.mean()
        for design in DESIGNS:
            res = {key: np.full((reps, len(SESSIONS)), np.nan) for key in
                   ("rmse", "srocc", "rmse_jod", "srocc_jod", "srocc_miu")}
            for r in range(reps):
                rng = np.random.default_rng([seed, r, int(noise * 1000)])
                counts = play(design, quality, noise, rng.integers(2**31, size=max(SESSIONS)), rng)
                for k, s in enumerate(SESSIONS):
                    total = counts[:s].sum(axis=0)
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        fits = {"": asap.posterior(total)[0] * SIGMA, "_jod": jod_scale(total)}
                    for suffix, q in fits.items():
                        q = q - q.mean()
                        res["rmse" + suffix][r, k] = math.sqrt(np.mean((q - truth) ** 2))
                        res["srocc" + suffix][r, k] = spearmanr(q, truth)[0]
                    if design == "swiss":
                        res["srocc_miu"][r, k] = spearmanr(total.sum(axis=1), truth)[0]
            results[noise, design] = res
    return results


def interval(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mean = np.nanmean(x, axis=0)
    half = 1.96 * np.nanstd(x, axis=0, ddof=1) / math.sqrt(len(x))
    return mean, half


def report(results, noises, suffix: str = "") -> str:
    lines = []
    for noise in noises:
        lines.append(f"\nscores {'jod (pwcmp MLE)' if suffix else 'map (Thurstone, N(0,1) prior)'}, "
                     f"noise {noise:g}")
        lines.append("| design | " + " | ".join(f"RMSE@{84 * s}" for s in SESSIONS) + " | "
                     + " | ".join(f"SROCC@{84 * s}" for s in SESSIONS) + " |")
        lines.append("|---|" + "---:|" * (2 * len(SESSIONS)))
        for design in DESIGNS:
            res = results[noise, design]
            (m1, h1), (m2, h2) = interval(res["rmse" + suffix]), interval(res["srocc" + suffix])
            lines.append(f"| {design} | " + " | ".join(f"{a:.3f}±{b:.3f}" for a, b in zip(m1, h1))
                         + " | " + " | ".join(f"{a:.3f}±{b:.3f}" for a, b in zip(m2, h2)) + " |")
            if design == "swiss" and not suffix:
                m3, h3 = interval(res["srocc_miu"])
                lines.append("| swiss (miu) | " + " | ".join("" for _ in SESSIONS) + " | "
                             + " | ".join(f"{a:.3f}±{b:.3f}" for a, b in zip(m3, h3)) + " |")
    return "\n".join(lines)


def figure(results, noises, path: Path, reps: int) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = 84 * np.array(SESSIONS)
    fig, axes = plt.subplots(2, len(noises), figsize=(3.4 * len(noises), 5.6), squeeze=False)
    for c, noise in enumerate(noises):
        for row, key in enumerate(("rmse", "srocc")):
            ax = axes[row, c]
            for design in DESIGNS:
                m, h = interval(results[noise, design][key])
                ax.plot(x, m, marker="o", ms=3, label=design)
                ax.fill_between(x, m - h, m + h, alpha=0.2)
            ax.set_xscale("log", base=2)
            ax.set_xticks(x, [str(v) for v in x])
            ax.set_xlabel("judgments per object")
            ax.set_ylabel("RMSE vs truth (JOD)" if key == "rmse" else "SROCC vs truth")
            ax.set_title(f"noise {noise:g}", fontsize=9)
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"Pair designs, 28 meshes, Thurstone MAP scores (JOD units), mean and 95 % interval over {reps} "
                 "repetitions", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--reps", type=int, default=30)
    parser.add_argument("--noise", type=float, nargs="+", default=[0.25, 0.5, 1.0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=str(ROOT / "out" / "bench"))
    args = parser.parse_args(argv)
    started = time.perf_counter()
    results = run(args.noise, args.reps, args.seed)
    print(report(results, args.noise))
    print(report(results, args.noise, "_jod"))
    path = Path(args.out) / "bench_designs.png"
    figure(results, args.noise, path, args.reps)
    print(f"\nfigure -> {path} ({time.perf_counter() - started:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
