"""``shape-grading run``: build → measure → human scores → train-weights → report.

Layout of ``OUT`` (default ``out/{profile}``)::

    dataset/                 built here unless --dataset is given
    measure/                 metrics.csv, knot_masses.csv, measure.json
    judgments.sqlite         a judgment database of your own (e.g. from the browser study)
    simulated/judgments.sqlite   simulated sessions, when no human scores exist
    human/                   human_scores.csv (+ .json sidecar; simulation.json if simulated)
    weights/                 weights.json, heldout_scores.csv
    report/                  index.html, tables/, figures/

Human scores, in this order: ``OUT/judgments.sqlite`` when it holds complete sessions; else the
dataset's ``human/human_scores.csv`` (written by ``import-official``); else simulated observers
(``--subjects`` subjects, ``--oracle levels`` by default, ``--noise``). Simulated scores are
labelled as such in every table and on the page.

Every step is skipped when its outputs are newer than its inputs and were made with the same
settings; build and measure also resume their own partial work.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from .dataset import Dataset
from .errors import ShapeGradingError
from .fileio import write_json
from .report import SIMULATION_FILE
from .train import DEFAULT_EPSILON, HELDOUT_FILE

SOURCE_FILE = "source.json"  # which judgment database state the scores were computed from
PROFILES = {"quick": {"subjects": 4, "bootstrap": 200},
            "default": {"subjects": 12, "bootstrap": 1000}}


def _fresh(outputs, inputs) -> bool:
    """True when every output exists and none is older than any existing input."""
    outputs, inputs = [Path(p) for p in outputs], [Path(p) for p in inputs if Path(p).exists()]
    if not all(p.is_file() for p in outputs):
        return False
    newest = max((p.stat().st_mtime for p in inputs), default=0.0)
    return min(p.stat().st_mtime for p in outputs) >= newest


def _json(path: Path) -> dict:
    try:
        return json.loads(path.read_text()) if path.is_file() else {}
    except json.JSONDecodeError:
        return {}


def _database_state(db: Path) -> tuple[int, str]:
    """(complete sessions, fingerprint of every session's state) of a judgment database.

    File times are no guide: opening an SQLite database may checkpoint its journal.
    """
    from .store import JudgmentStore

    sessions = JudgmentStore(db).sessions()
    state = [[s["id"], s["status"], s["n_judgments"], s.get("accepted")] for s in sessions]
    return sum(s["complete"] for s in sessions), json.dumps(state)


def _human_scores(ds_dir: Path, out: Path, metrics_csv: Path, subjects: int, oracle: str,
                  noise: float, seed: int, say) -> Path:
    """Path of the human scores to use, computing them if needed (module docstring order)."""
    from .scores import scores

    human_dir = out / "human"
    human_csv = human_dir / "human_scores.csv"
    source_file = human_dir / SOURCE_FILE
    db = out / "judgments.sqlite"
    complete, state = _database_state(db) if db.is_file() else (0, "")
    if complete:
        (human_dir / SIMULATION_FILE).unlink(missing_ok=True)
        source = {"database": str(db.resolve()), "state": state}
        if not human_csv.is_file() or _json(source_file) != source:
            say(f"scores: from the judgment database {db}")
            scores(db, out=human_dir, dataset=ds_dir)
            write_json(source_file, source)
        return human_csv
    official = ds_dir / "human" / "human_scores.csv"
    if official.is_file():
        say(f"scores: the dataset's own {official}")
        return official
    from .simulate import simulate

    settings = {"oracle": oracle, "noise": noise, "subjects": subjects, "seed": seed}
    sim_db = out / "simulated" / "judgments.sqlite"
    previous = _json(human_dir / SIMULATION_FILE)
    source_file.unlink(missing_ok=True)
    if previous == settings and human_csv.is_file() and (
            oracle == "levels" or _fresh([human_csv], [metrics_csv])):
        say(f"scores: up to date (simulated observers, {human_csv})")
        return human_csv
    for stale in (sim_db, sim_db.with_name(sim_db.name + "-wal"),
                  sim_db.with_name(sim_db.name + "-shm"), human_csv):
        stale.unlink(missing_ok=True)  # regenerable: never mix two simulation settings
    say(f"scores: no human judgments — simulating {subjects} observers (oracle {oracle}, "
        f"noise {noise:g})")
    sim_db.parent.mkdir(parents=True, exist_ok=True)
    simulate(ds_dir, sim_db, subjects, oracle=oracle, noise=noise, seed=seed,
             measure=metrics_csv if oracle != "levels" else None)
    scores(sim_db, out=human_dir, dataset=ds_dir, seed=seed)
    write_json(human_dir / SIMULATION_FILE, settings)
    return human_csv


def run(profile: str = "default", dataset=None, out=None, jobs: int | None = None,
        subjects: int | None = None, oracle: str = "levels", noise: float = 0.5, seed: int = 0,
        bootstrap: int | None = None, epsilon: float = DEFAULT_EPSILON,
        progress: bool = True, say=None) -> Path:
    """The whole pipeline; returns the report's ``index.html``."""
    from .build import build_dataset
    from .measure import measure
    from .report import report
    from .train import train_weights

    if profile not in PROFILES:
        raise ShapeGradingError(f"unknown profile {profile!r} (choose from {', '.join(PROFILES)})")
    say = say or (lambda text: print(text, file=sys.stderr))
    subjects = PROFILES[profile]["subjects"] if subjects is None else subjects
    bootstrap = PROFILES[profile]["bootstrap"] if bootstrap is None else bootstrap
    out = Path(out) if out else Path("out") / profile
    started = time.perf_counter()

    if dataset is None:
        say(f"build: profile {profile} -> {out / 'dataset'}")
        ds_dir = Path(build_dataset(out / "dataset", profile=profile, jobs=jobs or 1,
                                    progress=progress))
    else:
        ds_dir = Path(dataset)
    Dataset(ds_dir)  # clear error when the folder is not a dataset

    metrics_csv = out / "measure" / "metrics.csv"
    knots_csv = metrics_csv.parent / "knot_masses.csv"
    measure_json = metrics_csv.parent / "measure.json"
    if _fresh([metrics_csv, knots_csv, measure_json], [ds_dir / "dataset.json"]) and \
            _json(measure_json).get("complete") and _json(measure_json).get("failed_cells") == 0:
        say(f"measure: up to date ({metrics_csv})")
    else:
        say(f"measure: {ds_dir} -> {metrics_csv}")
        measure(ds_dir, out=metrics_csv, jobs=jobs, progress=progress)
        failed = _json(measure_json).get("failed_cells", 0)
        if failed:
            say(f"measure: warning: {failed} cells failed; the report counts them as missing")

    scores_csv = _human_scores(ds_dir, out, metrics_csv, subjects, oracle, noise, seed, say)

    weights = out / "weights" / "weights.json"
    heldout = weights.parent / HELDOUT_FILE
    if _fresh([weights, heldout], [knots_csv, scores_csv]) and \
            _json(weights).get("loss", {}).get("epsilon") == epsilon:
        say(f"train-weights: up to date ({weights})")
    else:
        say(f"train-weights: -> {weights}")
        try:
            train_weights(metrics_csv.parent, scores_csv, weights, epsilon)
        except ShapeGradingError as exc:  # e.g. no knot masses: report without learned weights
            say(f"train-weights: skipped ({exc}); saucd_weighted will be reported unavailable")
            weights.unlink(missing_ok=True)
            heldout.unlink(missing_ok=True)

    report_dir = out / "report"
    index = report_dir / "index.html"
    settings = {"replicates": bootstrap, "seed": seed,
                "unit": "meshes resampled within each object"}
    if _fresh([index], [metrics_csv, scores_csv, weights, heldout, ds_dir / "dataset.json"]) \
            and _json(report_dir / "report.json").get("bootstrap") == settings:
        say(f"report: up to date ({index})")
    else:
        say(f"report: -> {report_dir}")
        report(ds_dir, report_dir, metrics_csv, scores_csv, weights.parent, n_boot=bootstrap,
               seed=seed, progress=progress)
    say(f"run: done in {time.perf_counter() - started:.1f} s")
    return index


def add_arguments(parser) -> None:
    parser.add_argument("--profile", default="default", choices=list(PROFILES),
                        help="dataset profile to build and its defaults (default: default)")
    parser.add_argument("--dataset", help="use this dataset folder instead of building one "
                        "(e.g. from import-official)")
    parser.add_argument("--out", help="output folder (default out/PROFILE)")
    parser.add_argument("--jobs", type=int, help="worker processes for build and measure")
    parser.add_argument("--subjects", type=int, help="simulated subjects when there are no human "
                        "scores (quick: 4, default: 12)")
    parser.add_argument("--oracle", default="levels", help="latent quality of the simulated "
                        "observers: 'levels' (default) or a metric name")
    parser.add_argument("--noise", type=float, default=0.5,
                        help="simulated observers' noise (default 0.5, see 'simulate --help')")
    parser.add_argument("--seed", type=int, default=0, help="seed of simulation and bootstrap")
    parser.add_argument("--bootstrap", type=int, help="bootstrap replicates (quick: 200, "
                        "default: 1000)")
    parser.add_argument("--epsilon", type=float, default=DEFAULT_EPSILON,
                        help=f"soft-rank regularization for train-weights ({DEFAULT_EPSILON})")


def main(args) -> int:
    index = run(args.profile, args.dataset, args.out, args.jobs, args.subjects, args.oracle,
                args.noise, args.seed, args.bootstrap, args.epsilon)
    print(f"report: {index}")
    print((index.parent / "tables" / "srocc.md").read_text(), end="")
    return 0
