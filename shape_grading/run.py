"""``shape-grading run``: build → measure → human scores → train-weights → report.

The layout of ``OUT`` (default ``out/{profile}``) is in :mod:`shape_grading.outputs`.

Human scores, in this order: ``OUT/judgments.sqlite`` when it holds complete sessions; else the
dataset's ``human/human_scores.csv`` (written by ``import-official`` or ``import-scores``); else simulated observers
(``--subjects`` subjects, ``--oracle levels`` by default, ``--noise``). Simulated scores are
labelled as such in every table and on the page.

Every step is skipped when its outputs exist and its inputs' contents and settings are those of
the run that made them (``OUT/run-state.json``); build and measure also resume their own
partial work.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import sys
import time
from pathlib import Path

import metrics

from .benchmark.measure import measure
from .benchmark.metric_calls import add_plugin_argument, load_plugins, parse_metrics
from .benchmark.report import report
from .benchmark.train import DEFAULT_EPSILON, HELDOUT_FILE, train_weights
from .dataset.build import add_selection_arguments, build_dataset, selection
from .dataset.reader import Dataset
from .errors import ShapeGradingError
from .executors import default_jobs, local_executor
from .fileio import sha256_file, write_json
from .outputs import MEASURE_TABLE, SIMULATION_FILE, STATE_FILE
from .study.scores import scores
from .study.simulate import check_oracle, simulate
from .study.store import JudgmentStore

SOURCE_FILE = "source.json"  # which judgment database state the scores were computed from
PROFILES = {"quick": {"subjects": 4, "bootstrap": 200},
            "default": {"subjects": 12, "bootstrap": 1000},
            "paper": {"subjects": 12, "bootstrap": 1000}}


def _fingerprint(inputs, settings) -> str:
    """Hash of the input files' contents (absent ones count as absent) and the settings."""
    h = hashlib.sha256(json.dumps(settings, sort_keys=True).encode())
    for path in map(Path, inputs):
        h.update(f"{path.name}:{sha256_file(path) if path.is_file() else 'absent'};".encode())
    return h.hexdigest()


class _Steps:
    """Which steps ran on which inputs (``OUT/run-state.json``): a step is skipped when its
    outputs exist and its inputs' contents and settings are unchanged (file times are no
    guide: build rewrites dataset.json, SQLite touches its file on open)."""

    def __init__(self, out: Path, say):
        self.path, self.say = out / STATE_FILE, say
        self.state = _json(self.path)

    def run(self, name: str, outputs, inputs, settings: dict, action) -> None:
        key = _fingerprint(inputs, settings)
        if self.state.get(name) == key and all(Path(p).is_file() for p in outputs):
            self.say(f"{name}: up to date ({Path(outputs[0])})")
            return
        self.state.pop(name, None)
        write_json(self.path, self.state)
        action()
        self.state[name] = key
        write_json(self.path, self.state)


class _Incomplete(Exception):
    """A step finished with failures: its outputs are used but it is not marked done."""


def _json(path: Path) -> dict:
    try:
        return json.loads(path.read_text()) if path.is_file() else {}
    except json.JSONDecodeError:
        return {}


def _database_state(db: Path) -> tuple[int, str]:
    """(complete sessions, fingerprint of every session's state) of a judgment database.

    File times are no guide: opening an SQLite database may checkpoint its journal.
    """
    sessions = JudgmentStore(db).sessions()
    state = [[s["id"], s["status"], s["n_judgments"], s.get("accepted")] for s in sessions]
    return sum(s["complete"] for s in sessions), json.dumps(state)


def _human_scores(ds_dir: Path, out: Path, metrics_csv: Path, subjects: int, oracle: str,
                  noise: float, seed: int, jobs: int, pool, say) -> Path:
    """Path of the human scores to use, computing them if needed (module docstring order)."""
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
            scores(db, out=human_dir, dataset=ds_dir, jobs=jobs, pool=pool)
            write_json(source_file, source)
        return human_csv
    official = ds_dir / "human" / "human_scores.csv"
    if official.is_file():
        say(f"scores: the dataset's own {official}")
        return official

    settings = {"oracle": oracle, "noise": noise, "subjects": subjects, "seed": seed}
    sim_db = out / "simulated" / "judgments.sqlite"
    previous = _json(human_dir / SIMULATION_FILE)
    source_file.unlink(missing_ok=True)
    if oracle != "levels":
        settings["measure"] = _fingerprint([metrics_csv], {})
    if previous == settings and human_csv.is_file():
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
    scores(sim_db, out=human_dir, dataset=ds_dir, seed=seed, jobs=jobs, pool=pool)
    write_json(human_dir / SIMULATION_FILE, settings)
    return human_csv


def run(profile: str = "default", dataset=None, out=None, jobs: int | None = None,
        subjects: int | None = None, oracle: str = "levels", noise: float = 0.5, seed: int = 0,
        bootstrap: int | None = None, epsilon: float = DEFAULT_EPSILON,
        progress: bool = True, say=None, objects=None, extra_meshes=None,
        allow_missing: bool = False, draw: bool = True, metric_modules=()) -> Path:
    """The whole pipeline; returns the report's ``index.html``.

    ``objects`` and ``extra_meshes`` (own meshes, name → path) select what is built, as in
    :func:`shape_grading.dataset.build.build_dataset`; ``allow_missing``: see report;
    ``draw=False``: the report without figures (tables and page only); ``metric_modules``:
    modules or ``.py`` files registering metrics of one's own, measured and reported beside the
    built-in ones (as are installed plugins and metrics registered before the call)."""

    if profile not in PROFILES:
        raise ShapeGradingError(f"unknown profile {profile!r} (choose from {', '.join(PROFILES)})")
    check_oracle(oracle)
    load_plugins(metric_modules)   # a bad plugin is refused before any work
    external = {n: metrics.get(n).source.record() for n in parse_metrics("default")
                if metrics.get(n).external}
    say = say or (lambda text: print(text, file=sys.stderr))
    subjects = PROFILES[profile]["subjects"] if subjects is None else subjects
    bootstrap = PROFILES[profile]["bootstrap"] if bootstrap is None else bootstrap
    out = Path(out) if out else Path("out") / profile
    workers = jobs or default_jobs()   # build, scores and report; measure records its own default
    started = time.perf_counter()
    with contextlib.ExitStack() as stack:
        # one pool for every step: workers are spawned, and import the libraries, once per run
        pool = stack.enter_context(local_executor(workers)) if workers > 1 else None
        if dataset is None:
            say(f"build: profile {profile} -> {out / 'dataset'}")
            ds_dir = Path(build_dataset(out / "dataset", profile=profile, jobs=workers,
                                        progress=progress, objects=objects,
                                        extra_meshes=extra_meshes, pool=pool))
        else:
            ds_dir = Path(dataset)
        Dataset(ds_dir)  # clear error when the folder is not a dataset

        steps = _Steps(out, say)
        metrics_csv = out / MEASURE_TABLE
        knots_csv = metrics_csv.parent / "knot_masses.csv"
        measure_json = metrics_csv.parent / "measure.json"

        def do_measure():
            say(f"measure: {ds_dir} -> {metrics_csv}")
            measure(ds_dir, out=metrics_csv, jobs=jobs, progress=progress, pool=pool,
                    metric_modules=metric_modules)
            failed = _json(measure_json).get("failed_cells", 0)
            if failed:  # not recorded as done: the next run retries the failed cells
                say(f"measure: warning: {failed} cells failed; the report counts them as missing")
                raise _Incomplete

        try:
            # the external metrics are settings of the step: a new or changed plugin measures
            steps.run("measure", [metrics_csv, knots_csv, measure_json], [ds_dir / "dataset.json"],
                      {"external metrics": external} if external else {}, do_measure)
        except _Incomplete:
            pass

        scores_csv = _human_scores(ds_dir, out, metrics_csv, subjects, oracle, noise, seed,
                                   workers, pool, say)

        weights = out / "weights" / "weights.json"
        heldout = weights.parent / HELDOUT_FILE

        def do_train():
            say(f"train-weights: -> {weights}")
            train_weights(metrics_csv.parent, scores_csv, weights, epsilon)

        try:
            steps.run("train-weights", [weights, heldout], [knots_csv, scores_csv],
                      {"epsilon": epsilon}, do_train)
        except ShapeGradingError as exc:  # e.g. no knot masses: report without learned weights
            say(f"train-weights: skipped ({exc}); saucd_weighted will be reported unavailable")
            weights.unlink(missing_ok=True)
            heldout.unlink(missing_ok=True)

        report_dir = out / "report"
        index = report_dir / "index.html"
        inputs = [ds_dir / "dataset.json", metrics_csv, measure_json, scores_csv,
                  scores_csv.with_suffix(".json"), scores_csv.parent / SIMULATION_FILE, weights,
                  heldout]

        def do_report():
            say(f"report: -> {report_dir}")
            report(ds_dir, report_dir, metrics_csv, scores_csv,
                   weights.parent if weights.is_file() else None, n_boot=bootstrap, seed=seed,
                   progress=progress, allow_missing=allow_missing, jobs=workers, draw=draw,
                   pool=pool)

        steps.run("report", [index], inputs,
                  {"bootstrap": bootstrap, "seed": seed, "allow_missing": allow_missing,
                   "draw": draw}, do_report)
    say(f"run: done in {time.perf_counter() - started:.1f} s")
    return index


def add_arguments(parser) -> None:
    """The options of ``shape-grading run``, added to ``parser``."""
    parser.add_argument("--profile", default="default", choices=list(PROFILES),
                        help="dataset profile to build and its defaults (default: default)")
    add_selection_arguments(parser)
    parser.add_argument("--dataset", help="use this dataset folder instead of building one "
                        "(e.g. from import-official)")
    parser.add_argument("--out", help="output folder (default out/PROFILE)")
    parser.add_argument("--jobs", type=int, help="worker processes for build, measure, scores "
                        "and report (default: all cores)")
    add_plugin_argument(parser)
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
    parser.add_argument("--allow-missing", action="store_true",
                        help="report over the objects that have human scores (default: an "
                        "object without scores is an error)")
    parser.add_argument("--no-figures", action="store_true",
                        help="report tables and page only, no figures (faster)")


def main(args) -> int:
    """``shape-grading run`` with the parsed ``args``; returns the exit status."""
    if args.dataset and (args.mesh or args.objects):
        raise ShapeGradingError("--mesh and --objects choose what is built; they cannot be "
                                "combined with --dataset")
    index = run(args.profile, args.dataset, args.out, args.jobs, args.subjects, args.oracle,
                args.noise, args.seed, args.bootstrap, args.epsilon,
                allow_missing=args.allow_missing, draw=not args.no_figures,
                metric_modules=args.metric_module, **selection(args))
    print(f"report: {index}")
    print((index.parent / "tables" / "srocc.md").read_text(), end="")
    return 0
