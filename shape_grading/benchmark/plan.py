"""Study planner (``shape-grading plan-study``): how many subjects a study needs, by simulation.

For each number of subjects N in ``SUBJECTS`` the planner simulates ``reps`` whole studies of
the dataset (every subject grades every object once, with the chosen design, observers as
``simulate``: latent quality from ``oracle``, -level by default, z-scored per object, plus
N(0, noise^2) per mesh and comparison) and reports, over those replicate studies:

- **split-half reliability**: subjects split into two halves of N/2, per object the Pearson
  correlation over meshes between the halves' scores, averaged over objects, then stepped up to
  N subjects by Spearman-Brown (2r / (1 + r));
- **95 % half-width** of the metric's average per-object SROCC against the scores: half the
  distance between the 2.5 and 97.5 percentiles of that SROCC over the replicate studies, i.e.
  how far one study's SROCC may land from another's because of who took part;
- each with its Monte-Carlo standard error (the standard deviation of the estimate over 200
  bootstrap resamples of the replicate studies);
- the smallest N whose half-width is at most the target, interpolated on log N / log half-width
  between the simulated N (the half-width falls roughly as 1 / sqrt(N)).

Scores are ``miu`` (mean points, the paper's score and the one ``report`` correlates) or, with
``score="jod"``, pwcmp-style JOD from the summed comparisons. Observer noise comes from
``--noise`` or from a pilot judgment database: the pilot's split-half correlation (uncorrected,
over 200 random splits of its subjects) is matched with that of simulated studies of the same
size over a grid of noise values (monotone interpolation). That noise is an *effective* one: it
makes simulated level-following observers as consistent as the pilot's people.
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..errors import ShapeGradingError
from ..study import designs
from ..study.jod import jod_scale
from .correlation import pearson_rows, spearman_rows

SUBJECTS = (4, 8, 16, 32, 64, 128)
REPS = 200
ROUNDS = 6
BOOT = 200
NOISE_GRID = np.geomspace(0.05, 5.0, 25)


@dataclass
class Plan:
    """A study plan: per number of subjects, the split-half reliability of the scores and the 95 %
    half-width of a metric's average SROCC (each with its standard error), and the subjects
    needed for the target half-width."""
    noise: float
    subjects: tuple
    reliability: np.ndarray       # per N: mean split-half reliability (Spearman-Brown)
    reliability_se: np.ndarray
    halfwidth: np.ndarray         # per N: 95 % half-width of the average SROCC
    halfwidth_se: np.ndarray
    srocc: np.ndarray             # per N: mean average SROCC
    target: float
    needed: float | None          # interpolated N reaching the target (None: beyond the grid)


def _scores(counts: np.ndarray, score: str) -> np.ndarray:
    """Scores of one object from per-session counts (sessions x n x n)."""
    if score == "miu":
        return counts.sum(axis=2).mean(axis=0)
    return jod_scale(counts.sum(axis=0))


def _split_half(counts: np.ndarray, score: str, rng=None) -> float:
    """Pearson r between the scores of two halves of the sessions (random halves if rng)."""
    order = rng.permutation(len(counts)) if rng is not None else np.arange(len(counts))
    half = len(counts) // 2
    a, b = _scores(counts[order[:half]], score), _scores(counts[order[half:2 * half]], score)
    return float(pearson_rows(a[None], b[None])[0])


def simulate_studies(qualities, goodness, noise: float, subjects=SUBJECTS, reps: int = REPS,
                     design: str = designs.DEFAULT, score: str = "miu", seed: int = 0,
                     rounds: int = ROUNDS, progress: bool = False) -> dict[int, dict]:
    """Per N: ``reliability`` (reps,) Spearman-Brown split-half and ``srocc`` (reps,) average
    per-object SROCC of ``goodness`` against the scores. A replicate's studies of different N use
    its first N subjects (nested), so one simulation of max(N) subjects serves every N."""
    play = designs.get(design).play
    top = max(subjects)
    out = {n: {"reliability": np.empty(reps), "srocc": np.empty(reps)} for n in subjects}
    for r in tqdm(range(reps), desc="planner studies", unit="study", disable=not progress,
                  leave=False):
        rel = {n: [] for n in subjects}
        rho = {n: [] for n in subjects}
        for k, (q, g) in enumerate(zip(qualities, goodness)):
            rng = np.random.default_rng([seed, r, k])
            counts = play(q, noise, rng.integers(2**31, size=top), rounds, rng)
            for n in subjects:
                with np.errstate(invalid="ignore"):
                    half = _split_half(counts[:n], score)
                rel[n].append(half)
                s = _scores(counts[:n], score)
                rho[n].append(float(spearman_rows(np.asarray(g)[None], s[None])[0]))
        for n in subjects:
            r_half = np.nanmean(rel[n]) if np.isfinite(rel[n]).any() else np.nan
            out[n]["reliability"][r] = 2 * r_half / (1 + r_half)
            out[n]["srocc"][r] = np.nanmean(rho[n]) if np.isfinite(rho[n]).any() else np.nan
    return out


def halfwidth(values: np.ndarray) -> float:
    """Half the width of the 2.5-97.5 percentile interval of ``values`` (NaNs ignored)."""
    lo, hi = np.nanpercentile(values, [2.5, 97.5])
    return float((hi - lo) / 2)


def _boot_se(values: np.ndarray, statistic, seed: int) -> float:
    rng = np.random.default_rng(seed)
    idx = rng.integers(len(values), size=(BOOT, len(values)))
    return float(np.std([statistic(values[i]) for i in idx], ddof=1))


def summarise(studies: dict[int, dict], target: float, seed: int = 0, noise: float = math.nan
              ) -> Plan:
    """The :class:`Plan` of simulated studies (number of subjects → their reliabilities and SROCCs)
    for a target half-width."""
    ns = tuple(sorted(studies))
    rel = np.array([np.nanmean(studies[n]["reliability"]) for n in ns])
    rel_se = np.array([_boot_se(studies[n]["reliability"], np.nanmean, seed) for n in ns])
    hw = np.array([halfwidth(studies[n]["srocc"]) for n in ns])
    hw_se = np.array([_boot_se(studies[n]["srocc"], halfwidth, seed) for n in ns])
    rho = np.array([np.nanmean(studies[n]["srocc"]) for n in ns])
    return Plan(noise, ns, rel, rel_se, hw, hw_se, rho, target, needed_subjects(ns, hw, target))


def needed_subjects(ns, hw, target: float) -> float | None:
    """Smallest N with half-width <= target, log-log interpolated (None beyond the grid)."""
    hw = np.asarray(hw, float)
    if hw[0] <= target:
        return float(ns[0])
    for k in range(1, len(ns)):
        if hw[k] <= target:
            if hw[k] <= 0:
                return float(ns[k])
            t = (math.log(target) - math.log(hw[k - 1])) / (math.log(hw[k]) - math.log(hw[k - 1]))
            return float(math.exp(math.log(ns[k - 1]) + t * (math.log(ns[k]) - math.log(ns[k - 1]))))
    return None


def pilot_points(db) -> list[np.ndarray]:
    """Per object of a pilot judgment database: per-session win counts (sessions x meshes),
    complete played sessions only, meshes in sorted name order."""
    from ..study.store import JudgmentStore

    if not Path(db).is_file():
        raise ShapeGradingError(f"{db}: no judgment database here (--pilot)")
    store = JudgmentStore(db)
    by_object: dict[str, list] = {}
    for s in store.sessions():
        if s["complete"] and not s["imported"]:
            by_object.setdefault(s["object"], []).append(s)
    out = []
    for obj, sessions in sorted(by_object.items()):
        meshes = sorted(sessions[0]["stimuli"])
        index = {m: i for i, m in enumerate(meshes)}
        counts = np.zeros((len(sessions), len(meshes), len(meshes)))
        for k, s in enumerate(sessions):
            for j in store.judgments(s["id"]):
                loser = j["mesh_b"] if j["winner"] == j["mesh_a"] else j["mesh_a"]
                counts[k, index[j["winner"]], index[loser]] += 1
        out.append(counts)
    if not out or max(len(c) for c in out) < 2:
        raise ShapeGradingError(f"{db}: the pilot needs at least 2 complete played sessions "
                                "of an object to measure agreement")
    return out


def pilot_agreement(pilot: list[np.ndarray], score: str = "miu", seed: int = 0,
                    splits: int = 200) -> float:
    """Mean over objects and random splits of the split-half Pearson r (not stepped up)."""
    rng = np.random.default_rng(seed)
    values = [_split_half(c, score, rng) for c in pilot if len(c) >= 2 for _ in range(splits)]
    return float(np.nanmean(values))


def estimate_noise(pilot: list[np.ndarray], qualities, design: str = designs.DEFAULT,
                   score: str = "miu", seed: int = 0, reps: int = 40,
                   rounds: int = ROUNDS) -> tuple[float, float]:
    """(noise, pilot split-half r): the noise at which simulated studies with the pilot's number
    of subjects per object have the pilot's split-half agreement."""
    target = pilot_agreement(pilot, score, seed)
    sizes = [len(c) for c in pilot]
    n = int(np.median(sizes))
    simulated = []
    for noise in NOISE_GRID:
        r = []
        for rep in range(reps):
            for k, q in enumerate(qualities):
                rng = np.random.default_rng([seed, 7, rep, k])
                counts = designs.get(design).play(q, noise, rng.integers(2**31, size=n), rounds, rng)
                with np.errstate(invalid="ignore"):
                    r.append(_split_half(counts, score, rng))
        simulated.append(np.nanmean(r))
    simulated = np.array(simulated)
    if not target < simulated[0]:
        return float(NOISE_GRID[0]), target
    if not target > simulated[-1]:
        return float(NOISE_GRID[-1]), target
    # agreement falls with noise: interpolate log noise on the (reversed) agreement curve
    return float(np.exp(np.interp(target, simulated[::-1], np.log(NOISE_GRID[::-1])))), target


def table_text(plan: Plan, metric: str, design: str) -> str:
    """The plan as a Markdown table, one row per number of subjects."""
    lines = [f"design {design}, noise {plan.noise:.3g}, metric {metric}, target half-width "
             f"{plan.target:g}",
             "| subjects | split-half reliability | 95 % half-width of SROCC | mean SROCC |",
             "|---:|---:|---:|---:|"]
    for k, n in enumerate(plan.subjects):
        lines.append(f"| {n} | {plan.reliability[k]:.3f} ± {plan.reliability_se[k]:.3f} | "
                     f"{plan.halfwidth[k]:.4f} ± {plan.halfwidth_se[k]:.4f} | {plan.srocc[k]:.3f} |")
    lines.append("(± = Monte-Carlo standard error)")
    lines.append(f"subjects needed for half-width <= {plan.target:g}: "
                 + (f"{math.ceil(plan.needed)} (interpolated {plan.needed:.1f})" if plan.needed
                    else f"more than {plan.subjects[-1]}"))
    return "\n".join(lines)


def figure(plan: Plan, path: Path, title: str) -> None:
    """The plan's two panels (reliability, SROCC half-width against subjects) as a PNG at ``path``."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.6))
    n = np.array(plan.subjects)
    a.errorbar(n, plan.reliability, 2 * plan.reliability_se, marker="o", capsize=3)
    a.set(xscale="log", xlabel="subjects", ylabel="split-half reliability (Spearman-Brown)",
          xticks=n, xticklabels=[str(v) for v in n])
    b.errorbar(n, plan.halfwidth, 2 * plan.halfwidth_se, marker="o", capsize=3)
    b.axhline(plan.target, color="grey", ls="--", lw=1, label=f"target {plan.target:g}")
    b.set(xscale="log", yscale="log", xlabel="subjects", ylabel="95 % half-width of SROCC",
          xticks=n, xticklabels=[str(v) for v in n])
    b.legend()
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)


def _dataset_inputs(dataset, metric: str, measure=None, oracle: str = "levels"):
    """Per object: latent quality (``simulate``'s oracle) and the metric's goodness, in mesh order."""
    from ..dataset.reader import Dataset
    from ..outputs import MEASURE_TABLE, pipeline_path, read_measure_table
    from ..study.simulate import _lower_is_better, latent_quality

    ds = Dataset(dataset)
    quality = latent_quality(ds, oracle, measure)
    names = {o: sorted(quality[o]) for o in ds.objects}
    qualities = [np.array([quality[o][m] for m in names[o]]) for o in ds.objects]
    if metric == "levels":
        return qualities, qualities
    measure = Path(measure) if measure else pipeline_path(ds.root, MEASURE_TABLE)
    table = read_measure_table(measure)
    table = table[table["metric"] == metric]
    if table.empty:
        raise ShapeGradingError(f"{measure}: no values of metric {metric!r}")
    sign = -1.0 if _lower_is_better(metric, measure) else 1.0
    values = {f"{r.object}_{r.kind}_{int(r.level)}": r.value for r in table.itertuples(index=False)}
    goodness = []
    for o in ds.objects:
        missing = [m for m in names[o] if not math.isfinite(values.get(m, math.nan))]
        if missing:
            raise ShapeGradingError(f"{measure}: no finite {metric} value for {missing[0]}")
        goodness.append(sign * np.array([values[m] for m in names[o]]))
    return qualities, goodness


def add_arguments(parser) -> None:
    """The options of ``shape-grading plan-study``, added to ``parser``."""
    parser.add_argument("--dataset", required=True, help="dataset folder (its objects and meshes)")
    parser.add_argument("--pilot", help="pilot judgment database: estimate the observer noise "
                        "from its split-half agreement (else --noise)")
    parser.add_argument("--noise", type=float, default=None,
                        help="observer noise as in 'simulate --noise' (default 0.5 without --pilot)")
    parser.add_argument("--design", choices=designs.DESIGNS, default=designs.DEFAULT,
                        help="pair design of the simulated sessions (default swiss)")
    parser.add_argument("--metric", default="levels",
                        help="metric whose per-object SROCC is planned for, from the --measure "
                        "table; 'levels' (default) = the distortion level itself")
    parser.add_argument("--oracle", default="levels",
                        help="latent quality of the simulated observers, as 'simulate --oracle': "
                        "'levels' (default) or a metric of the --measure table")
    parser.add_argument("--measure", help="metrics table (default: the dataset's measure/metrics.csv)")
    parser.add_argument("--score", choices=("miu", "jod"), default="miu",
                        help="score the SROCC is taken against (default miu, as the report)")
    parser.add_argument("--target-halfwidth", type=float, default=0.05,
                        help="wanted 95 %% half-width of the SROCC (default 0.05)")
    parser.add_argument("--reps", type=int, default=REPS,
                        help=f"simulated studies per number of subjects (default {REPS})")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--out", default="plan-study.png", help="PNG of both curves")


def main(args) -> int:
    """``shape-grading plan-study`` with the parsed ``args``; returns the exit status."""
    if args.pilot and args.noise is not None:
        raise ShapeGradingError("give --pilot or --noise, not both")
    if not args.target_halfwidth > 0:
        raise ShapeGradingError(f"--target-halfwidth must be positive, got {args.target_halfwidth}")
    if args.reps < 10:
        raise ShapeGradingError(f"--reps must be at least 10, got {args.reps}")
    qualities, goodness = _dataset_inputs(args.dataset, args.metric, args.measure, args.oracle)
    if args.pilot:
        noise, agreement = estimate_noise(pilot_points(args.pilot), qualities, args.design,
                                          args.score, args.seed)
        print(f"pilot {args.pilot}: split-half r {agreement:.3f} -> noise {noise:.3g}")
    else:
        noise = 0.5 if args.noise is None else args.noise
        if not (math.isfinite(noise) and noise >= 0):
            raise ShapeGradingError(f"--noise must be a non-negative number, got {noise}")
    studies = simulate_studies(qualities, goodness, noise, SUBJECTS, args.reps, args.design,
                               args.score, args.seed, progress=sys.stderr.isatty())
    plan = summarise(studies, args.target_halfwidth, args.seed, noise)
    print(table_text(plan, args.metric, args.design))
    figure(plan, Path(args.out), f"{args.dataset}: design {args.design}, noise {noise:.3g}, "
           f"metric {args.metric}, {args.reps} simulated studies per N")
    print(f"figure -> {args.out}")
    return 0
