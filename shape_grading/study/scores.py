"""Human scores from the judgment database (docs/tournament.md): screening, mean points, Bradley–Terry.

- Only complete sessions count (all rounds judged, or imported with final points); imported
  sessions flagged ``F`` by their source are left out as *rejected at source*.
- Careless-answering rules, applied before the screening below (so such sessions do not shape
  the consensus): a session that failed more than ``max_catch_failures`` catch trials (picked
  the distorted mesh over the reference itself) is *rejected (catch trials)*; one whose median
  response time (its judgments and catch trials with a stored time) is under
  ``min_response_ms`` is *rejected (response time)*. A session failing both counts under the
  catch rule. Sessions without catch trials or stored times are not judged by that rule.
- Screening: a session's *error* is the mean over meshes of the squared difference between its
  points and the mean points of the OTHER counted sessions on the same object. A session whose
  error exceeds the threshold is rejected. ``max_error`` fixes the threshold; by default it is
  derived per session from random answering: the ``AUTO_QUANTILE`` (1 %) quantile of the error
  that ``RANDOM_SESSIONS`` simulated sessions with coin-flip choices would have against the same
  consensus. So a subject answering at random passes with probability about 1 %, while a
  subject who is merely noisy but informative lies far below the random errors. An object with
  fewer than ``MIN_SCREENED`` (3) sessions cannot be screened (with two, both errors are equal):
  its sessions are kept and marked unscreened.
- ``miu``: mean points over the accepted sessions; ``std``: their sample standard deviation
  (ddof = 1, NaN for one session); ``n_sessions``: their number.
- ``bt``: Bradley–Terry log-strength (mean 0 per object) fitted by ``choix.ilsr_pairwise_dense`` with
  L2 regularization ``BT_ALPHA`` on the raw pairwise choices of the accepted played sessions;
  ``bt_ci_low``/``bt_ci_high``: 95 % percentile bootstrap interval, resampling sessions with
  replacement (seeded). NaN where there are no pairwise choices (imported sessions only) or, for
  the interval, fewer than two played sessions. ``jod`` and its interval likewise, from the same
  resamples (:mod:`.models`, :mod:`.jod`). A played session's points are its wins, counted from
  its judgments (read once per session).
- ``observers``: ``"simulated observers"`` when any counted session of the object comes from a
  simulated subject, else ``"human"``; the sidecar ``human_scores.json`` says the same for the
  whole table and records counts, the screening rule and the model.
"""
from __future__ import annotations

import importlib.metadata
import math
import sys
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ..dataset.published import write_user_study_stats
from ..errors import ShapeGradingError
from ..executors import local_executor
from ..fileio import write_json, write_text
from . import subjects
from .models import BT_ALPHA, JOD_PRIOR, JOD_REGULARIZATION, fit_with_bootstrap
from .store import JudgmentStore
from . import designs

AUTO_QUANTILE = 0.01
MIN_SCREENED = 3  # with two sessions the errors are equal: no telling which one is off
RANDOM_SESSIONS = 1000
SCREENED_AT_ONCE = 64  # sessions whose random-answer errors are computed together
BOOTSTRAP = 200
COLUMNS = ["object", "kind", "level", "miu", "std", "n_sessions", "observers",
           "bt", "bt_ci_low", "bt_ci_high", "jod", "jod_ci_low", "jod_ci_high"]
SIDECAR_FORMAT = "shape-grading-human-scores/1"
MAX_CATCH_FAILURES = 1
REJECTED_CATCH, REJECTED_FAST = "rejected (catch trials)", "rejected (response time)"


def split_mesh_name(obj: str, mesh: str) -> tuple[str, int]:
    """``{object}_{kind}_{level}`` → (kind, level); anything else → ShapeGradingError."""
    rest = mesh[len(obj) + 1:] if mesh.startswith(obj + "_") else ""
    kind, _, level = rest.rpartition("_")
    if not kind or not level.isdigit():
        raise ShapeGradingError(f"mesh {mesh!r} of object {obj!r} is not named "
                                f"{obj}_{{kind}}_{{level}}")
    return kind, int(level)


def _object_seed(seed: int, obj: str) -> list[int]:
    return [seed, zlib.crc32(obj.encode())]


# ---- screening --------------------------------------------------------------------------
def screening_errors(points: np.ndarray) -> np.ndarray:
    """Per session (row): mean squared difference to the mean of the other rows
    (NaN for all when there are fewer than MIN_SCREENED rows)."""
    n = len(points)
    if n < MIN_SCREENED:
        return np.full(n, np.nan)
    others = (points.sum(axis=0, keepdims=True) - points) / (n - 1)
    return ((points - others) ** 2).mean(axis=1)


def random_sessions(n_meshes: int, rounds: int, reps: int, seed: int,
                    design: str = designs.DEFAULT) -> np.ndarray:
    """Points (reps × n_meshes) of sessions of ``design`` whose every choice is a fair coin flip
    (the design's vectorised ``play`` with equally good meshes: it draws a session's pairs as its
    ``Session`` does)."""
    rng = np.random.default_rng([seed, n_meshes, rounds])
    seeds = rng.integers(2**63, size=reps)
    counts = designs.get(design).play(np.zeros(n_meshes), 1.0, seeds, rounds, rng)
    return counts.sum(axis=2)


def auto_thresholds(points: np.ndarray, null: np.ndarray, quantile: float = AUTO_QUANTILE) -> np.ndarray:
    """Per session: the ``quantile`` of random sessions' errors against its leave-one-out consensus."""
    n = len(points)
    if n < MIN_SCREENED:
        return np.full(n, np.nan)
    others = (points.sum(axis=0, keepdims=True) - points) / (n - 1)          # n × m
    out = np.empty(n)
    for start in range(0, n, SCREENED_AT_ONCE):   # n × reps × m at once: gigabytes at thousands
        part = others[start:start + SCREENED_AT_ONCE]
        errors = ((null[None, :, :] - part[:, None, :]) ** 2).mean(axis=2)  # sessions × reps
        out[start:start + SCREENED_AT_ONCE] = np.quantile(errors, quantile, axis=1)
    return out


# ---- aggregation ------------------------------------------------------------------------
@dataclass
class Scores:
    """The human scores of a judgment database: the table (``COLUMNS``), the ``human_scores.json``
    sidecar, and each session's screening verdict (accepted, error)."""
    table: pd.DataFrame                      # COLUMNS
    sidecar: dict                            # human_scores.json
    verdicts: dict[int, tuple[bool, float]] = field(default_factory=dict)  # session → (accepted, error)


def _dataset_meshes(dataset_dir) -> tuple[list[str], dict[str, set[str]]]:
    from ..dataset.reader import Dataset   # loads the mesh libraries; only with --dataset

    ds = Dataset(dataset_dir)
    return ds.objects, {o: {m.name for m in ds.meshes_of(o)} for o in ds.objects}


def careless(store: JudgmentStore, sessions: list[dict], max_catch_failures: int,
             min_response_ms: float | None) -> tuple[dict[int, str], dict[int, dict]]:
    """Sessions the careless-answering rules reject (id → status) and every session's figures
    (catch trials shown and failed, median response time in ms)."""
    catches: dict[int, list[bool]] = {}
    times: dict[int, list[float]] = {}
    for c in store.catch_trials():
        catches.setdefault(c["session_id"], []).append(c["correct"])
        if c["response_ms"] is not None:
            times.setdefault(c["session_id"], []).append(c["response_ms"])
    status, figures = {}, {}
    for s in sessions:
        if s["imported"]:
            continue
        ms = times.get(s["id"], []) + [j["response_ms"] for j in store.judgments(s["id"])
                                       if j["response_ms"] is not None]
        shown = catches.get(s["id"], [])
        figures[s["id"]] = {"catch_trials": len(shown), "catch_failures": shown.count(False),
                            "median_response_ms": float(np.median(ms)) if ms else None}
        if shown.count(False) > max_catch_failures:
            status[s["id"]] = REJECTED_CATCH
        elif min_response_ms is not None and ms and np.median(ms) < min_response_ms:
            status[s["id"]] = REJECTED_FAST
    return status, figures


def compute_scores(store: JudgmentStore, dataset_dir=None, max_error: float | None = None,
                   bootstrap: int = BOOTSTRAP, seed: int = 0,
                   max_catch_failures: int = MAX_CATCH_FAILURES,
                   min_response_ms: float | None = None, jobs: int = 1, pool=None) -> Scores:
    """Screen the store's complete sessions and aggregate them into per-mesh scores.

    ``jobs``: worker processes for the model fits (1 = in this process), or a running executor
    ``pool`` to fit on; every object's bootstrap replicates are spread over them
    (:mod:`.models`), and each object has its own random stream, so the scores depend on
    neither."""
    if max_error is not None and not (math.isfinite(max_error) and max_error >= 0):
        raise ShapeGradingError(f"--max-error must be a non-negative number, got {max_error}")
    if max_catch_failures < 0:
        raise ShapeGradingError(f"--max-catch-failures must be >= 0, got {max_catch_failures}")
    if min_response_ms is not None and not (math.isfinite(min_response_ms)
                                            and min_response_ms >= 0):
        raise ShapeGradingError(f"--min-response-ms must be a non-negative number, "
                                f"got {min_response_ms}")
    sessions = store.sessions()
    if dataset_dir is not None:
        object_order, known = _dataset_meshes(dataset_dir)
        for s in sessions:
            if s["object"] not in known:
                raise ShapeGradingError(f"session {s['id']}: object {s['object']!r} is not in "
                                        f"dataset {dataset_dir}")
            unknown = [m for m in s["stimuli"] if m not in known[s["object"]]]
            if unknown:
                raise ShapeGradingError(f"session {s['id']}: mesh {unknown[0]!r} is not in "
                                        f"dataset {dataset_dir}")
    else:
        object_order = sorted({s["object"] for s in sessions})

    status = {s["id"]: "incomplete" for s in sessions if not s["complete"]}
    status.update({s["id"]: "rejected at source" for s in sessions
                   if s["complete"] and s["imported"] and s["accepted"] == 0})
    rejected, figures = careless(store, [s for s in sessions if s["id"] not in status],
                                 max_catch_failures, min_response_ms)
    status.update(rejected)
    screened = [s for s in sessions if s["id"] not in status]
    if not screened:
        raise ShapeGradingError(f"{store.path}: no complete sessions to score "
                                f"({len(sessions)} sessions in total)")
    nulls: dict[tuple[int, int], np.ndarray] = {}
    rows, per_session, objects_info, verdicts = [], [], {}, {}
    fitting = []   # (object, meshes, kept points, observers, per-session wins) to fit
    for obj in [o for o in object_order if any(s["object"] == o for s in screened)]:
        group = [s for s in screened if s["object"] == obj]
        meshes = sorted(group[0]["stimuli"], key=lambda m: split_mesh_name(obj, m))
        for s in group:
            if sorted(s["stimuli"]) != sorted(meshes):
                raise ShapeGradingError(f"object {obj!r}: session {s['id']} grades other meshes "
                                        f"than session {group[0]['id']}")
        if len({s["rounds"] for s in group}) > 1:
            raise ShapeGradingError(f"object {obj!r}: sessions with different numbers of rounds")
        if len({s["design"] for s in group}) > 1:
            raise ShapeGradingError(f"object {obj!r}: sessions of different pair designs "
                                    f"({', '.join(sorted({s['design'] for s in group}))}); "
                                    "score them separately")
        index = {m: i for i, m in enumerate(meshes)}
        wins = np.zeros((len(group), len(meshes), len(meshes)))   # per session, [winner, loser]
        for n, s in enumerate(group):
            for j in [] if s["imported"] else store.judgments(s["id"]):
                loser = j["mesh_b"] if j["winner"] == j["mesh_a"] else j["mesh_a"]
                wins[n, index[j["winner"]], index[loser]] += 1
        # a played session's points are its wins (every design's tournament gives a point per
        # choice won); an imported one has its final points only
        points = wins.sum(axis=2)
        for n, s in enumerate(group):
            if s["imported"]:
                stored = store.points(s["id"])
                points[n] = [stored[m] for m in meshes]
        errors = screening_errors(points)
        if max_error is not None:
            thresholds = np.full(len(group), float(max_error))
        else:
            key = (len(meshes), group[0]["rounds"], group[0]["design"])
            if key not in nulls and len(group) >= MIN_SCREENED:
                nulls[key] = random_sessions(key[0], key[1], RANDOM_SESSIONS, seed, key[2])
            thresholds = auto_thresholds(points, nulls.get(key))
        accepted = ~(errors > thresholds)  # NaN error (lone session) → accepted, unscreened
        for s, e, th, ok in zip(group, errors, thresholds, accepted):
            verdicts[s["id"]] = (bool(ok), float(e))
            status[s["id"]] = ("accepted" if ok else "rejected") if math.isfinite(e) else "unscreened"
            per_session.append({"id": s["id"], "subject_id": s["subject_id"], "object": obj,
                                "simulated": s["simulated"], "imported": s["imported"],
                                "error": _finite(e), "threshold": _finite(th)})
        kept = [s for s, ok in zip(group, accepted) if ok]
        kept_points = points[accepted]
        observers = "simulated observers" if any(s["simulated"] for s in kept) else "human"
        objects_info[obj] = {"observers": observers, "sessions_accepted": len(kept),
                             "sessions_rejected": int((~accepted).sum()),
                             "sessions_with_choices": 0}
        if not kept:  # every session screened out: no scores for this object
            continue
        played = accepted & ~np.array([s["imported"] for s in group])
        fitting.append((obj, meshes, kept_points, observers, wins[played]))
        objects_info[obj]["sessions_with_choices"] = int(played.sum())
    with local_executor(jobs, pool) as running:  # the bootstrap's replicates, spread over it
        fits = fit_with_bootstrap([wins for *_, wins in fitting], bootstrap,
                                  [np.random.default_rng(_object_seed(seed, obj))
                                   for obj, *_ in fitting], running)
    for (obj, meshes, kept_points, observers, _), fit in zip(fitting, fits):
        (bt, low, high), (jod, jod_low, jod_high) = fit["bt"], fit["jod"]
        n = len(kept_points)
        std = kept_points.std(axis=0, ddof=1) if n > 1 else np.full(len(meshes), np.nan)
        for i, m in enumerate(meshes):
            kind, level = split_mesh_name(obj, m)
            rows.append((obj, kind, level, kept_points[:, i].mean(), std[i], n, observers,
                         bt[i], low[i], high[i], jod[i], jod_low[i], jod_high[i]))
    table = pd.DataFrame(rows, columns=COLUMNS)
    for entry in per_session:
        entry.update(figures.get(entry["id"], {}))
    per_session += [{"id": s["id"], "subject_id": s["subject_id"], "object": s["object"],
                     "simulated": s["simulated"], "imported": s["imported"], "error": None,
                     "threshold": None, **figures[s["id"]]} for s in sessions if s["id"] in rejected]
    per_session.sort(key=lambda e: e["id"])
    sidecar = _sidecar(store, dataset_dir, max_error, bootstrap, seed, sessions, status,
                       per_session, objects_info)
    sidecar["rejections"] = {
        "catch_trials": {"rule": f"more than {max_catch_failures} failed catch trial(s)",
                         "sessions": sum(v == REJECTED_CATCH for v in status.values())},
        "response_time": {"rule": None if min_response_ms is None else
                          f"median response under {min_response_ms:g} ms",
                          "sessions": sum(v == REJECTED_FAST for v in status.values())},
        "error": {"rule": "screening error over its threshold",
                  "sessions": sum(v == "rejected" for v in status.values())},
        "order": "a session is counted under the first rule it fails: catch trials, response "
                 "time, error"}
    sidecar["objects_without_scores"] = [o for o in object_order if o not in set(table.object)]
    return Scores(table, sidecar, verdicts)


def _finite(x) -> float | None:
    return float(x) if x is not None and math.isfinite(x) else None


def _sidecar(store, dataset_dir, max_error, bootstrap, seed, sessions, status, per_session,
             objects_info) -> dict:
    by_id = {s["id"]: s for s in sessions}
    counted = [by_id[i] for i, st in status.items() if st in ("accepted", "unscreened")]
    for entry in per_session:
        entry["status"] = status[entry["id"]]
    simulated = any(s["simulated"] for s in counted)
    count = {st: sum(1 for v in status.values() if v == st) for st in
             ("accepted", "unscreened", "rejected", REJECTED_CATCH, REJECTED_FAST,
              "rejected at source", "incomplete")}
    return {
        "format": SIDECAR_FORMAT,
        "observers": "simulated observers" if simulated else "human",
        "n_subjects": len({s["subject_id"] for s in counted}),
        "n_subjects_simulated": len({s["subject_id"] for s in counted if s["simulated"]}),
        "n_sessions": {"total": len(sessions), "counted": len(counted),
                       "complete": len(sessions) - count["incomplete"], **count},
        "screening": {
            "error": "mean over meshes of (session points - mean points of the other sessions)^2",
            "threshold": max_error if max_error is not None else "auto",
            "auto_rule": None if max_error is not None else
            f"{AUTO_QUANTILE} quantile of the errors of {RANDOM_SESSIONS} random-answer sessions "
            "against the same consensus",
            "seed": seed},
        "model": {"name": "bradley-terry", "fit": "choix.ilsr_pairwise_dense", "alpha": BT_ALPHA,
                  "choix": importlib.metadata.version("choix"),
                  "scale": "log-strength, mean 0 per object",
                  "bootstrap": {"replicates": bootstrap, "unit": "session",
                                "interval": "95% percentile", "seed": seed}},
        "jod": {"name": "thurstone case V (JOD)", "fit": "shape_grading.study.jod.jod_scale, as pwcmp pw_scale",
                "prior": JOD_PRIOR, "regularization": JOD_REGULARIZATION,
                "scale": "JOD: 1 = 75 % preference; mean ~0 per object",
                "bootstrap": {"replicates": bootstrap, "unit": "session",
                              "interval": "95% percentile", "seed": seed,
                              "resamples": "the same as bradley-terry's"}},
        "objects": objects_info,
        "sessions": per_session,
        "database": str(store.path),
        "dataset": None if dataset_dir is None else str(dataset_dir),
    }


def write_scores(result: Scores, out_dir) -> list[Path]:
    """``human_scores.csv``, ``user_study_stats.json`` and ``human_scores.json`` in ``out_dir``."""
    out_dir = Path(out_dir)
    paths = [out_dir / "human_scores.csv", out_dir / "user_study_stats.json",
             out_dir / "human_scores.json"]
    write_text(paths[0], result.table.to_csv(index=False, float_format="%.10g"))
    write_user_study_stats(paths[1], result.table)
    write_json(paths[2], result.sidecar)
    return paths


def scores(db, out=None, dataset=None, max_error=None, bootstrap=BOOTSTRAP, seed=0,
           import_subjects=None, export_subjects=None, max_catch_failures=MAX_CATCH_FAILURES,
           min_response_ms=None, jobs=1, pool=None) -> Scores:
    """The ``scores`` command as a function; ``out`` defaults to ``{db folder}/human``.

    ``db`` must exist (a mistyped path is refused, not created) unless ``import_subjects`` fills it.
    """
    if import_subjects is None and not Path(db).is_file():
        raise ShapeGradingError(f"{db}: no judgment database here (scores only reads one; "
                                "--import-subjects DIR creates it)")
    store = JudgmentStore(db)
    if import_subjects is not None:
        subjects.import_subjects(store, import_subjects)
    result = compute_scores(store, dataset, max_error, bootstrap, seed, max_catch_failures,
                            min_response_ms, jobs, pool)
    write_scores(result, Path(db).parent / "human" if out is None else out)
    if export_subjects is not None:
        subjects.export_subjects(store, export_subjects, result.verdicts)
    return result


def add_arguments(parser) -> None:
    """The options of ``shape-grading scores``, added to ``parser``."""
    parser.add_argument("--db", required=True, help="judgment database (SQLite file)")
    parser.add_argument("--out", help="output folder (default: human/ beside the database)")
    parser.add_argument("--dataset", help="dataset folder: check every stored mesh name exists in it "
                        "and order objects as it does")
    parser.add_argument("--max-error", type=float, default=None,
                        help="screening threshold on a session's mean squared difference to the "
                        "other sessions (points²); default: derived from random answering "
                        f"(a random answerer passes with probability ≈ {AUTO_QUANTILE:g})")
    parser.add_argument("--max-catch-failures", type=int, default=MAX_CATCH_FAILURES,
                        help="reject a session that failed more catch trials than this "
                        f"(default {MAX_CATCH_FAILURES})")
    parser.add_argument("--min-response-ms", type=float, default=None,
                        help="reject a session whose median response time is under this many "
                        "milliseconds (default: no such rule)")
    parser.add_argument("--bootstrap", type=int, default=BOOTSTRAP,
                        help=f"bootstrap replicates for the Bradley–Terry intervals (default "
                        f"{BOOTSTRAP}; 0 = none)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random-answer null and bootstrap")
    parser.add_argument("--jobs", type=int, default=1,
                        help="worker processes for the model fits, the bootstrap replicates "
                        "spread over them (default 1; the scores do not depend on it)")
    parser.add_argument("--import-subjects", metavar="DIR",
                        help="first import the published per-subject JSON files of DIR into --db")
    parser.add_argument("--export-subjects", metavar="DIR",
                        help="also write one published per-subject JSON file per complete session")


def main(args) -> int:
    """``shape-grading scores`` with the parsed ``args``; returns the exit status."""
    result = scores(args.db, args.out, args.dataset, args.max_error, args.bootstrap, args.seed,
                    args.import_subjects, args.export_subjects, args.max_catch_failures,
                    args.min_response_ms, args.jobs)
    n = result.sidecar["n_sessions"]
    out = args.out or str(Path(args.db).parent / "human")
    print(f"{result.sidecar['observers']}: {len(result.sidecar['objects'])} objects, "
          f"{n['counted']} of {n['complete']} complete sessions counted "
          f"({n['rejected']} rejected by screening, {n[REJECTED_CATCH]} by catch trials, "
          f"{n[REJECTED_FAST]} by response time, {n['rejected at source']} at source, "
          f"{n['incomplete']} incomplete) -> {out}/human_scores.csv")
    unscored = result.sidecar["objects_without_scores"]
    if unscored:
        print(f"warning: no scores for object(s) {', '.join(unscored)} (no accepted complete "
              "session); 'report' refuses them unless --allow-missing", file=sys.stderr)
    return 0
