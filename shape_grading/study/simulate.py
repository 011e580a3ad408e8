"""Simulated observers: play real tournament sessions through the judgment store.

Each simulated subject grades every object of the dataset in one session, through the same
calls a person's browser makes (``JudgmentStore.start_session`` / ``tournament`` / ``record``).
In a pair it picks the mesh with the larger *latent quality + Gaussian noise*:

- ``oracle="levels"``: quality = −level (a milder distortion is better);
- ``oracle=METRIC``: quality = the metric's goodness from a ``measure`` table (−value for
  lower-is-better metrics, else value); by default the table ``measure`` or ``run`` wrote for the
  dataset (:func:`shape_grading.run.pipeline_path`). A name neither in that table nor in the
  metrics registry is refused first, with a "did you mean" hint.

The quality is standardized per object (z-score over its meshes), so ``noise`` is in units of
the latent spread: each mesh of a pair gets an independent N(0, noise²) draw per comparison.
Exact ties are broken by a fair coin. Subjects are stored with ``simulated=1`` and the label
``sim:{oracle}:noise={noise}:seed={seed}:{i}``; running again with the same settings reuses
those subjects, skips their complete sessions and finishes interrupted ones, and every choice
draws from its own stream (seed, subject, object, judgment number), so an interrupted run
resumed gives the same database content as an uninterrupted one (except timestamps).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from tqdm import tqdm

import metrics

from ..dataset.reader import Dataset
from ..errors import ShapeGradingError
from ..outputs import (MEASURE_TABLE, metric_directions, pipeline_path, read_measure_table,
                       recorded_directions)
from . import designs
from .store import JudgmentStore


def _lower_is_better(metric: str, table_path: Path) -> bool:
    """From ``measure.json`` beside the table, else from the metrics registry."""
    meta_path = table_path.parent / "measure.json"
    try:
        info = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
    except json.JSONDecodeError as exc:
        raise ShapeGradingError(f"{meta_path}: not valid JSON ({exc})") from None
    try:
        return metric_directions([metric], recorded_directions(info))[metric]
    except ValueError as exc:
        raise ShapeGradingError(f"{table_path}: cannot tell whether {metric!r} is lower-is-better "
                                f"(not in {meta_path.name} nor the metrics registry: {exc})") from None


def check_oracle(oracle: str, table_metrics=()) -> None:
    """ShapeGradingError unless ``oracle`` is "levels", a metric of the measure table or a
    registered metric; an unknown name gets the registry's "did you mean" hint."""
    if oracle == "levels" or oracle in table_metrics:
        return

    try:
        metrics.get(oracle)
    except metrics.UnknownMetric as exc:
        raise ShapeGradingError(f"--oracle: {exc}") from None


def latent_quality(dataset: Dataset, oracle: str = "levels", measure=None) -> dict[str, dict[str, float]]:
    """Per object, mesh name → standardized quality (mean 0, population std 1)."""
    if oracle != "levels":
        measure = Path(measure) if measure else pipeline_path(dataset.root, MEASURE_TABLE)
        table = read_measure_table(measure) if measure.is_file() else None
        check_oracle(oracle, () if table is None else set(table["metric"]))
        if table is None:
            table = read_measure_table(measure)  # its "no measure table here" error
        table = table[table["metric"] == oracle]
        if table.empty:
            raise ShapeGradingError(f"{measure}: no values of metric {oracle!r}")
        sign = -1.0 if _lower_is_better(oracle, measure) else 1.0
        values = {(r.object, r.kind, int(r.level)): r.value for r in table.itertuples(index=False)}
    out = {}
    for obj in dataset.objects:
        meshes = dataset.meshes_of(obj)
        if not meshes:
            raise ShapeGradingError(f"{dataset.root}: object {obj!r} has no distorted meshes")
        if oracle == "levels":
            good = np.array([-m.level for m in meshes], float)
        else:
            good = []
            for m in meshes:
                v = values.get((m.object, m.kind, m.level), math.nan)
                if not math.isfinite(v):
                    raise ShapeGradingError(f"{measure}: no finite {oracle} value for {m.name}")
                good.append(sign * v)
            good = np.array(good)
        spread = good.std()
        if not spread > 0:
            raise ShapeGradingError(f"oracle {oracle!r} is constant on object {obj!r}: "
                                    "it cannot order the meshes")
        out[obj] = dict(zip((m.name for m in meshes), (good - good.mean()) / spread))
    return out


def subject_label(oracle: str, noise: float, seed: int, index: int,
                  design: str = designs.DEFAULT) -> str:
    """The label of simulated subject ``index`` of (oracle, noise, seed, design): running again
    with the same values finds the same subjects."""
    tag = "" if design == designs.DEFAULT else f"design={design}:"
    return f"sim:{oracle}:noise={noise:g}:seed={seed}:{tag}{index}"


def simulate(dataset_dir, db_path, subjects: int, oracle: str = "levels", noise: float = 0.5,
             seed: int = 0, measure=None, design: str = designs.DEFAULT) -> dict:
    """Play ``subjects`` simulated subjects × every object into ``db_path``, their sessions'
    pairs drawn by ``design`` (:mod:`.designs`).

    Returns counts: subjects, sessions (played to completion by this call), judgments.
    """
    if subjects < 1:
        raise ShapeGradingError(f"--subjects must be at least 1, got {subjects}")
    if not (math.isfinite(noise) and noise >= 0):
        raise ShapeGradingError(f"--noise must be a non-negative number, got {noise}")
    designs.get(design)  # an unknown design is refused before any work
    dataset = Dataset(dataset_dir)
    quality = latent_quality(dataset, oracle, measure)
    store = JudgmentStore(db_path, durable=False)  # regenerable data: no fsync per choice
    existing = {s["label"]: s["id"] for s in store.subjects() if s["simulated"]}
    sessions = {}
    for s in store.sessions():
        sessions.setdefault((s["subject_id"], s["object"]), []).append(s)
    played = judged = 0
    work = [(i, k, obj) for i in range(subjects) for k, obj in enumerate(dataset.objects)]
    for i, k, obj in tqdm(work, desc="simulated sessions", unit="session", leave=False):
        label = subject_label(oracle, noise, seed, i, design)
        if label not in existing:
            existing[label] = store.add_subject(label=label, simulated=True)
        subject = existing[label]
        mine = sessions.get((subject, obj), [])
        if any(s["complete"] for s in mine):
            continue
        active = [s for s in mine if not s["complete"]]
        if active:
            sid = active[0]["id"]
        else:
            session_seed = int(np.random.default_rng([seed, i, k]).integers(2**31))
            sid = store.start_session(subject, obj, [m.name for m in dataset.meshes_of(obj)],
                                      seed=session_seed, design=design)
        q = quality[obj]
        t = store.tournament(sid)
        while not t.complete:
            a, b = t.pending()[0]
            rng = np.random.default_rng([seed, i, k, len(t.history)])
            qa, qb = q[a] + noise * rng.standard_normal(), q[b] + noise * rng.standard_normal()
            winner = a if qa > qb else b if qb > qa else (a, b)[rng.integers(2)]
            t = store.record(sid, (a, b), winner)
            judged += 1
        played += 1
    return {"subjects": subjects, "sessions": played, "judgments": judged}


def add_arguments(parser) -> None:
    """The options of ``shape-grading simulate``, added to ``parser``."""
    parser.add_argument("--dataset", required=True, help="dataset folder (its objects and meshes)")
    parser.add_argument("--db", required=True, help="judgment database (SQLite file; created if absent)")
    parser.add_argument("--subjects", type=int, required=True,
                        help="number of simulated subjects; each grades every object once. "
                        "Running again with the same oracle/noise/seed reuses those subjects: "
                        "complete sessions are kept, interrupted ones finished, extra ones added")
    parser.add_argument("--oracle", default="levels",
                        help="latent quality: 'levels' (= -distortion level) or a metric name whose "
                        "goodness is read from the --measure table (default: levels)")
    parser.add_argument("--noise", type=float, default=0.5,
                        help="standard deviation of the Gaussian noise added to each mesh's quality "
                        "per comparison, in units of the latent spread (quality is z-scored per "
                        "object); 0 = noiseless (default 0.5)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--design", choices=designs.DESIGNS, default=designs.DEFAULT,
                        help="how a session picks its pairs: swiss (the paper's tournament, "
                        "default), asap (active sampling by expected information gain) or "
                        "random; every design spends a Swiss session's number of judgments")
    parser.add_argument("--measure", help="metrics table (CSV or Parquet) for a metric oracle "
                        "(default: DATASET/measure/metrics.csv, or OUT/measure/metrics.csv "
                        "for a dataset that 'run' built in OUT/dataset)")


def main(args) -> int:
    """``shape-grading simulate`` with the parsed ``args``; returns the exit status."""
    done = simulate(args.dataset, args.db, args.subjects, args.oracle, args.noise, args.seed,
                    args.measure, args.design)
    print(f"simulated observers: {done['subjects']} subjects, {done['sessions']} sessions played "
          f"({done['judgments']} judgments) -> {args.db}")
    return 0
