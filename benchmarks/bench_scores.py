"""Benchmark of ``scores`` at the seed's scale: the code of commit 601339f and this one, side by side.

Studies of S simulated subjects, S = 12, 100, 800 and 3,200, on the default dataset's layout
(4 objects × 28 meshes, 7 kinds × 4 levels), one Swiss session per subject and object
(``simulate``'s level-following observers, noise 0.5, seed 0: at 800 subjects 67,200 judgments
per object), are built once through the judgment store into ``OUT/studies/S.sqlite`` (beside a
dataset folder that holds the mesh names only; ``scores`` reads nothing else). For each S, in this
process, one after the other:

- ``compute_scores`` with the default screening and 200 bootstrap replicates (what
  ``shape-grading scores --db S.sqlite --jobs J`` computes, without writing files), once with the
  baseline's code and once with this checkout's, on ``--jobs`` workers. The baseline is
  ``shape_grading/study/{scores,jod}.py`` of ``--baseline`` (default 601339f), read with
  ``git show`` into a temporary package whose imports of the rest of the project point at this
  checkout (the rest is unchanged);
- seconds per fit of each model and objective evaluations per fit (Bradley–Terry: choix's LSR
  iterations; JOD: evaluations of pwcmp's objective, with its Hessian or not): ``--fits``
  bootstrap replicates of the first object, each started from the full-data estimate as the
  bootstrap does, fitted alone in this process;
- equality: the largest absolute difference between the two tables' estimates and interval
  bounds (``bt``, ``jod`` and their intervals; ``miu`` and ``std`` too), and how far each code's
  full-data JOD estimate of every object lies from the exact minimum of the baseline's own
  objective (the Newton step on the baseline's gradient: the baseline's L-BFGS stops early), and
  this code's from its own objective's (the only one at 3,200 subjects, where the baseline's
  objective is NaN: its prior underflows beyond about 500 comparisons of a pair).

Before the timings each code scores the smallest study once, untimed (imports, file cache).

The machine unit is bench_demo's (one single-thread ``eigvalsh`` of the fixed 3,010-vertex cotan
Laplacian), timed before and after; the load average is printed with it. The goal: S = 800 in at
most 20 s on the idle 2-core machine with ``--jobs 2`` (about 9 units).

Usage: python benchmarks/bench_scores.py [--subjects 12 100 800 3200] [--jobs 2]
       [--fits 20] [--out out/bench/scores] [--baseline 601339f] [--no-baseline]
"""
from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"     # the machine unit is one thread (set before numpy loads BLAS)
os.environ["PYTHONWARNINGS"] = "ignore"   # workers too: the baseline's NaNs at 3,200 subjects

import argparse  # noqa: E402
import importlib  # noqa: E402
import json  # noqa: E402
import re  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(HERE))

from bench_demo import machine_unit  # noqa: E402
from shape_grading.dataset.manifest import load_manifest  # noqa: E402
from shape_grading.study import jod, models, scores  # noqa: E402
from shape_grading.study.simulate import simulate  # noqa: E402
from shape_grading.study.store import JudgmentStore  # noqa: E402

SUBJECTS = (12, 100, 800, 3200)
GOAL_SUBJECTS, GOAL_SECONDS, GOAL_UNITS = 800, 20.0, 9.0
COMPARED = ("bt", "bt_ci_low", "bt_ci_high", "jod", "jod_ci_low", "jod_ci_high", "miu", "std")


def names_only_dataset(folder: Path) -> Path:
    """A dataset folder of the default profile's mesh names (files are empty placeholders)."""
    _, manifest = load_manifest()
    objects = manifest["profiles"]["default"]["objects"]
    meshes = [{"name": f"{o}_{k}_{level}", "object": o, "kind": k, "level": level,
               "path": f"distorted/{o}_{k}_{level}.ply"}
              for o in objects for k in manifest["kinds"] for level in range(1, 5)]
    for sub in ("distorted", "reference"):
        (folder / sub).mkdir(parents=True, exist_ok=True)
    for m in meshes:
        (folder / m["path"]).touch()
    info = {"format": "shape-grading-dataset/1", "meshes": meshes,
            "objects": {o: {"path": f"reference/{o}.ply"} for o in objects}}
    (folder / "dataset.json").write_text(json.dumps(info))
    return folder


def study(out: Path, subjects: int) -> Path:
    """``OUT/studies/{subjects}.sqlite``, simulated once (resumed if interrupted)."""
    db = out / "studies" / f"{subjects}.sqlite"
    done = db.with_suffix(".done")
    if not done.is_file():
        db.parent.mkdir(parents=True, exist_ok=True)
        began = time.perf_counter()
        simulate(names_only_dataset(out / "studies" / "dataset"), db, subjects, noise=0.5, seed=0)
        done.write_text(f"{time.perf_counter() - began:.0f} s\n")
    return db


def load_baseline(commit: str, folder: Path):
    """(scores, jod) modules of ``commit`` as package ``scores_{commit}`` in ``folder`` (put on
    sys.path, so that worker processes find it): their relative imports of the rest of the
    project are rewritten to absolute ones into this checkout; ``.jod`` stays the baseline's."""
    package = folder / f"scores_{commit}"
    package.mkdir(parents=True, exist_ok=True)
    (package / "__init__.py").write_text("")
    for name in ("scores", "jod"):
        text = subprocess.run(["git", "show", f"{commit}:shape_grading/study/{name}.py"],
                              cwd=ROOT, check=True, capture_output=True, text=True).stdout
        text = re.sub(r"from \.\.(\w)", r"from shape_grading.\1", text)
        text = re.sub(r"from \.(?!jod\b)(\w+) import", r"from shape_grading.study.\1 import", text)
        text = text.replace("from . import", "from shape_grading.study import")
        (package / f"{name}.py").write_text(text)
    sys.path.insert(0, str(folder))
    importlib.invalidate_caches()
    return (importlib.import_module(f"scores_{commit}.scores"),
            importlib.import_module(f"scores_{commit}.jod"))


def per_session_wins(store: JudgmentStore, obj: str) -> np.ndarray:
    """The complete sessions of ``obj``: win matrices (sessions × 28 × 28), meshes sorted by name."""
    sessions = [s for s in store.sessions(object=obj) if s["complete"]]
    meshes = sorted(sessions[0]["stimuli"])
    index = {m: i for i, m in enumerate(meshes)}
    wins = np.zeros((len(sessions), len(meshes), len(meshes)))
    for n, s in enumerate(sessions):
        for j in store.judgments(s["id"]):
            loser = j["mesh_b"] if j["winner"] == j["mesh_a"] else j["mesh_a"]
            wins[n, index[j["winner"]], index[loser]] += 1
    return wins


class Counted:
    """Counts calls of ``owner.name`` while active."""

    def __init__(self, owner, name: str):
        self.owner, self.name, self.calls = owner, name, 0

    def __enter__(self):
        self.original = getattr(self.owner, self.name)

        def counting(*args, **kwargs):
            self.calls += 1
            return self.original(*args, **kwargs)

        setattr(self.owner, self.name, counting)
        return self

    def __exit__(self, *exc):
        setattr(self.owner, self.name, self.original)


def fit_costs(wins: np.ndarray, fits: int, bt, jod_fit, objective_class) -> dict:
    """Seconds and evaluations per replicate fit of each model (``bt(wins, initial)``,
    ``jod_fit(wins, initial)``), on ``fits`` resamples started from the full-data estimate."""
    import choix.lsr

    replicates = models.resample(wins, fits, np.random.default_rng(1))
    full = wins.sum(axis=0)
    out = {}
    for name, fit in (("bt", bt), ("jod", jod_fit)):
        estimate = fit(full, None)
        began = time.perf_counter()
        for w in replicates:
            fit(w, estimate)
        seconds = (time.perf_counter() - began) / fits
        counter = (Counted(choix.lsr, "lsr_pairwise_dense") if name == "bt"
                   else Counted(objective_class, "__call__"))
        with counter:
            for w in replicates:
                fit(w, estimate)
        out[name] = {"seconds_per_fit": seconds, "evaluations_per_fit": counter.calls / fits}
    return out


def minimum_distance(D: np.ndarray, q: np.ndarray, baseline_jod=None) -> float:
    """How far scores ``q`` (mean 0) lie from the exact minimum of the JOD objective: the largest
    component of the Newton step (this code's Hessian) on the gradient of the baseline's
    objective, or of this code's without ``baseline_jod``, in JOD (NaN where the baseline's
    objective is NaN)."""
    joined, unanimous = jod._joined(D)
    objective = jod._Objective(joined, unanimous, "gaussian")
    _, gradient, hessian = objective(q[1:] - q[0])
    if baseline_jod is not None:
        gradient = baseline_jod._Objective(joined, unanimous, "gaussian", "fix0")(q[1:] - q[0])[1]
    return float(np.abs(np.linalg.solve(hessian, gradient)).max())


def timed_scores(module, db: Path, jobs: int) -> tuple[float, object]:
    began = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            result = module.compute_scores(JudgmentStore(db), jobs=jobs)
        except Exception as exc:  # the baseline's failure is a result to report
            return time.perf_counter() - began, f"{type(exc).__name__}: {exc}"
    return time.perf_counter() - began, result.table


def run(subjects, jobs: int, fits: int, out: Path, baseline: str | None) -> dict:
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        old = load_baseline(baseline, Path(tmp)) if baseline else None
        for module in (scores, old[0]) if old else (scores,):   # warm: imports, files, pools
            timed_scores(module, study(out, min(subjects)), jobs)
        for s in subjects:
            db = study(out, s)
            store = JudgmentStore(db)
            row = {"subjects": s, "judgments_per_object":
                   int(sum(len(store.judgments(x["id"])) for x in store.sessions(object="bunny")))}
            row["seconds"], table = timed_scores(scores, db, jobs)
            row["seconds_baseline"], old_table = timed_scores(old[0], db, jobs) if old else (None, None)
            objects = sorted({x["object"] for x in store.sessions()})
            wins = per_session_wins(store, objects[0])
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                row["fits"] = fit_costs(wins, fits, models.bradley_terry,
                                        lambda w, q: jod.jod_fit(w, initial=q)[0], jod._Objective)
                if old:
                    row["fits_baseline"] = fit_costs(
                        wins, fits, old[0].bradley_terry,
                        lambda w, q: old[1].jod_scale(w, initial=q), old[1]._Objective)
                    if isinstance(old_table, str):
                        row["baseline_failed"] = old_table
                    else:
                        row["max_abs_difference"] = {
                            c: float(np.nanmax(np.abs(table[c].to_numpy() - old_table[c].to_numpy())))
                            for c in COMPARED}
                        distances = {"this": [], "baseline": [], "this, own objective": []}
                        for obj in objects:
                            D = per_session_wins(store, obj).sum(axis=0)
                            q, q_old = jod.jod_scale(D), old[1].jod_scale(D)
                            distances["this"].append(minimum_distance(D, q, old[1]))
                            distances["baseline"].append(minimum_distance(D, q_old, old[1]))
                            distances["this, own objective"].append(minimum_distance(D, q))
                            row["baseline_jod_all_zero"] = bool(np.all(q_old == 0))
                        row["distance_from_minimum"] = {k: max(v) for k, v in distances.items()}
            results[s] = row
            print(f"  {s} subjects: {row['seconds']:.1f} s" + (
                f" (baseline {row['seconds_baseline']:.1f} s)" if old else ""), flush=True)
    return results


def report(results: dict, unit: float, baseline: str | None) -> str:
    lines = ["| subjects | judgments per object | seconds (units) | " + (
        f"{baseline} seconds (units) | ratio | " if baseline else "")
        + "JOD ms per fit | JOD evaluations per fit | BT ms per fit | BT iterations per fit |",
        "|---:|---:|---:|" + ("---:|---:|" if baseline else "") + "---:|---:|---:|---:|"]
    for s, r in results.items():
        def cell(key, fmt, scale=1.0):
            now = format(r["fits"][key[0]][key[1]] * scale, fmt)
            return now + (f" ({format(r['fits_baseline'][key[0]][key[1]] * scale, fmt)})"
                          if baseline else "")
        lines.append(
            f"| {s:,} | {r['judgments_per_object']:,} | {r['seconds']:.1f} ({r['seconds'] / unit:.1f}) | "
            + (f"{r['seconds_baseline']:.1f} ({r['seconds_baseline'] / unit:.1f}) | "
               f"{r['seconds_baseline'] / r['seconds']:.1f}× | " if baseline else "")
            + f"{cell(('jod', 'seconds_per_fit'), '.1f', 1e3)} | {cell(('jod', 'evaluations_per_fit'), '.1f')} | "
            f"{cell(('bt', 'seconds_per_fit'), '.2f', 1e3)} | {cell(('bt', 'evaluations_per_fit'), '.1f')} |")
    if baseline:
        lines.append(f"\n(per fit: this code ({baseline} in brackets))\n")
        lines.append("| subjects | max abs difference: " + " | ".join(COMPARED)
                     + " | distance from the minimum of the baseline's objective: this | baseline "
                     "| of this code's: this |")
        lines.append("|---:|" + "---:|" * (len(COMPARED) + 3))
        for s, r in results.items():
            if "baseline_failed" in r:
                lines.append(f"| {s:,} | baseline failed: {r['baseline_failed'][:100]} |")
                continue
            d = r["max_abs_difference"]
            m = r["distance_from_minimum"]
            lines.append(f"| {s:,} | " + " | ".join(f"{d[c]:.1e}" for c in COMPARED) + " | "
                         + " | ".join("NaN" if np.isnan(m[k]) else f"{m[k]:.1e}"
                                      for k in ("this", "baseline", "this, own objective"))
                         + " |" + (" baseline's JOD all 0 (its objective is NaN)"
                                   if r.get("baseline_jod_all_zero") else ""))
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--subjects", type=int, nargs="+", default=list(SUBJECTS))
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--fits", type=int, default=20)
    parser.add_argument("--out", default=str(ROOT / "out" / "bench" / "scores"))
    parser.add_argument("--baseline", default="601339f")
    parser.add_argument("--no-baseline", action="store_true")
    args = parser.parse_args(argv)
    out = Path(args.out)
    baseline = None if args.no_baseline else args.baseline
    for s in args.subjects:   # build the studies first: their simulation is not timed
        study(out, s)
    unit, n = machine_unit(3)
    load = os.getloadavg()
    print(f"machine unit (eigvalsh, N = {n}): {unit:.2f} s; load average {load[0]:.1f} "
          f"{load[1]:.1f} {load[2]:.1f}; --jobs {args.jobs}", flush=True)
    results = run(args.subjects, args.jobs, args.fits, out, baseline)
    unit_after, _ = machine_unit(1)
    load = os.getloadavg()
    print(f"machine unit after: {unit_after:.2f} s; load average {load[0]:.1f} {load[1]:.1f} "
          f"{load[2]:.1f}")
    print(report(results, unit, baseline))
    if GOAL_SUBJECTS in results:
        r = results[GOAL_SUBJECTS]
        print(f"\ngoal: {GOAL_SUBJECTS} subjects in <= {GOAL_SECONDS:g} s on the idle machine "
              f"(~{GOAL_UNITS:g} units): {r['seconds']:.1f} s = {r['seconds'] / unit:.1f} units")
    (out / "bench_scores.json").write_text(json.dumps(
        {"unit": unit, "unit_after": unit_after, "jobs": args.jobs, "baseline": baseline,
         "results": results}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
