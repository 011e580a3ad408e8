"""``shape-grading train-weights``: learn the 20 human-adjusted SAUCD weights (docs/tournament.md (Learned weights)).

Score of a mesh: s = B·w, with B its 20 knot masses (``knot_masses.csv`` from ``measure``); all-ones
weights give plain SAUCD. SAUCD is lower-is-better, so the goodness correlated with the human
score (``miu``) is g = −s.

Loss (seed §1.4): mean over training objects of −λ_p·PLCC(g, miu) − λ_sr·SROCC_soft(g, miu), plus
λ_regu·Σ_k (w_k − 1)² added once (the same as averaging it over objects, since it does not depend
on the object). SROCC_soft is the Pearson correlation between the soft ranks (Blondel et al. 2020,
:mod:`shape_grading.benchmark.softrank`) of g/c and the average ranks of miu; c is the object's standard
deviation of plain SAUCD, so ε is measured in units of that spread and does not depend on the
mesh units. Small ε: SROCC_soft ≈ SROCC but its gradient is sparse (only near-ties contribute);
ε beyond the spread: SROCC_soft is the Pearson correlation of g with the human ranks. Objects with
fewer than 3 scored meshes or constant scores are left out of the loss. Minimised by L-BFGS-B from all ones with w ≥ 0 and the analytic gradient.

Protocol: leave-one-object-out — for each object, fit on the others and predict its meshes
(``heldout_scores.csv``: object, kind, level, value); then one fit on all objects gives
``weights.json``.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.optimize import minimize
from scipy.stats import rankdata

import metrics

from ..errors import ShapeGradingError
from ..fileio import atomic_path, write_json
from ..outputs import average_conditions, read_human_scores
from .correlation import correlate
from .softrank import soft_rank_vjp

N_KNOTS = 20
LAMBDAS = {"lambda_p": 0.1, "lambda_sr": 10.0, "lambda_regu": 1.0}
DEFAULT_EPSILON = 0.1
HELDOUT_FILE = "heldout_scores.csv"


@dataclass
class ObjectData:
    """One object's meshes: knot masses B (n × 20), human scores (NaN = none), mesh keys."""
    name: str
    masses: np.ndarray
    human: np.ndarray
    kinds: list[str]
    levels: list[int]

    @property
    def scored(self) -> np.ndarray:
        """Which of the object's meshes have a human score."""
        return np.isfinite(self.human)


def objects_from_tables(knot_masses: pd.DataFrame, human: pd.DataFrame) -> list[ObjectData]:
    """Pivot the tidy knot masses to one matrix per object and align the human scores."""
    missing = [c for c in ("object", "kind", "level", "k", "value") if c not in knot_masses]
    if missing:
        raise ShapeGradingError(f"knot masses: missing columns {missing}")
    wide = knot_masses.pivot_table(index=["object", "kind", "level"], columns="k",
                                   values="value", aggfunc="first")
    if list(wide.columns) != list(range(N_KNOTS)):
        raise ShapeGradingError(f"knot masses: expected k = 0..{N_KNOTS - 1}, "
                                f"got {list(wide.columns)}")
    incomplete = wide.index[~np.isfinite(wide.to_numpy(float)).all(axis=1)]
    if len(incomplete):
        raise ShapeGradingError(f"knot masses: mesh {'_'.join(map(str, incomplete[0]))} has "
                                f"missing or non-finite values ({len(incomplete)} meshes)")
    miu = human.set_index(["object", "kind", "level"])["miu"]
    miu = miu[~miu.index.duplicated()]
    out = []
    for obj in dict.fromkeys(wide.index.get_level_values("object")):
        part = wide.loc[obj]
        index = [(obj, k, int(lv)) for k, lv in part.index]
        out.append(ObjectData(obj, part.to_numpy(float),
                              miu.reindex(index).to_numpy(float),
                              [k for k, _ in part.index], [int(lv) for _, lv in part.index]))
    return out


# ---------------------------------------------------------------- loss and gradient

def _pearson_and_grad(a: np.ndarray, b: np.ndarray) -> tuple[float, np.ndarray]:
    """Pearson r(a, b) and ∂r/∂a (0 and a zero gradient when a or b is constant)."""
    ac, bc = a - a.mean(), b - b.mean()
    na, nb = np.linalg.norm(ac), np.linalg.norm(bc)
    if na <= 1e-15 * max(1.0, np.abs(a).max()) or nb == 0:
        return 0.0, np.zeros_like(a)
    r = float(ac @ bc / (na * nb))
    return r, bc / (na * nb) - r * ac / na**2


@dataclass
class _Prepared:
    masses: np.ndarray      # scored meshes only
    human: np.ndarray
    human_ranks: np.ndarray
    scale: float


def _prepare(objects: list[ObjectData]) -> list[_Prepared]:
    prepared = []
    for o in objects:
        ok = o.scored
        if ok.sum() < 3 or np.ptp(o.human[ok]) == 0:
            continue  # nothing to learn from: no or constant human scores
        masses = o.masses[ok]
        scale = float(np.std(masses.sum(axis=1))) or 1.0
        prepared.append(_Prepared(masses, o.human[ok], rankdata(o.human[ok]), scale))
    return prepared


def loss_and_grad(w: np.ndarray, prepared: list[_Prepared], epsilon: float,
                  lambdas: dict = LAMBDAS) -> tuple[float, np.ndarray]:
    """Training loss (module docstring) and its gradient with respect to the weights."""
    w = np.asarray(w, dtype=float)
    total, grad = 0.0, np.zeros_like(w)
    for p in prepared:
        g = -(p.masses @ w)
        plcc, d_plcc = _pearson_and_grad(g, p.human)
        ranks, vjp = soft_rank_vjp(g / p.scale, epsilon)
        srocc, d_srocc_ranks = _pearson_and_grad(ranks, p.human_ranks)
        d_srocc = vjp(d_srocc_ranks) / p.scale
        total += -lambdas["lambda_p"] * plcc - lambdas["lambda_sr"] * srocc
        d_g = -lambdas["lambda_p"] * d_plcc - lambdas["lambda_sr"] * d_srocc
        grad += -(p.masses.T @ d_g)
    n = max(1, len(prepared))
    regu = lambdas["lambda_regu"]
    return (total / n + regu * float(np.sum((w - 1) ** 2)),
            grad / n + 2 * regu * (w - 1))


def fit(objects: list[ObjectData], epsilon: float = DEFAULT_EPSILON,
        lambdas: dict = LAMBDAS) -> tuple[np.ndarray, dict]:
    """Weights minimising the loss on ``objects`` (L-BFGS-B from all ones, w ≥ 0)."""
    prepared = _prepare(objects)
    ones = np.ones(N_KNOTS)
    if not prepared:
        raise ShapeGradingError("train-weights: no object has at least 3 meshes with "
                                "non-constant human scores")
    result = minimize(loss_and_grad, ones, args=(prepared, epsilon, lambdas), jac=True,
                      method="L-BFGS-B", bounds=[(0.0, None)] * N_KNOTS,
                      options={"maxiter": 1000})
    start = loss_and_grad(ones, prepared, epsilon, lambdas)[0]
    return result.x, {"loss_start": float(start), "loss_final": float(result.fun),
                      "iterations": int(result.nit), "message": str(result.message),
                      "objects_used": len(prepared)}


def leave_one_object_out(objects: list[ObjectData], epsilon: float = DEFAULT_EPSILON,
                         lambdas: dict = LAMBDAS) -> tuple[pd.DataFrame, dict]:
    """Held-out predictions B·w_(−object) for every mesh of every object, and per-fold details.

    A fold's fit sees only the other objects' knot masses and scores. With fewer than two
    objects there is nothing to hold out: the table is empty.
    """
    rows, folds = [], {}
    if len(objects) < 2:
        return pd.DataFrame(columns=["object", "kind", "level", "value"]), folds
    for o in objects:
        others = [x for x in objects if x.name != o.name]
        w, info = fit(others, epsilon, lambdas)
        pred = o.masses @ w
        info["weights"] = w.tolist()
        ok = o.scored
        if ok.sum() >= 3:  # JSON-ready: an undefined correlation is null
            for key, values in (("heldout", pred[ok]), ("heldout_saucd", o.masses[ok].sum(1))):
                info[key] = {c: (v if np.isfinite(v) else None) for c, v in
                             correlate(values, o.human[ok], lower_is_better=True).items()}
        folds[o.name] = info
        rows += [[o.name, k, lv, v] for k, lv, v in zip(o.kinds, o.levels, pred)]
    return pd.DataFrame(rows, columns=["object", "kind", "level", "value"]), folds


# ---------------------------------------------------------------- the command

def read_knot_masses(measure: str | Path) -> pd.DataFrame:
    """``knot_masses.csv`` from a measure folder (or beside the given metrics file)."""
    measure = Path(measure)
    folder = measure if measure.is_dir() else measure.parent
    path = folder / "knot_masses.csv"
    if not path.is_file():
        raise ShapeGradingError(f"{path}: no knot masses (run 'shape-grading measure')")
    return pd.read_csv(path)


def train_weights(measure: str | Path, scores: str | Path, out: str | Path,
                  epsilon: float = DEFAULT_EPSILON) -> dict:
    """LOOO predictions → ``heldout_scores.csv`` beside ``out``; the all-objects fit → ``out``."""
    if not epsilon > 0:
        raise ShapeGradingError(f"train-weights: --epsilon must be > 0, got {epsilon}")
    started = time.perf_counter()
    human, provenance = read_human_scores(scores)
    human = average_conditions(human)          # one score per mesh: over its conditions
    objects = objects_from_tables(read_knot_masses(measure), human)
    heldout, folds = leave_one_object_out(objects, epsilon)
    weights, info = fit(objects, epsilon)
    out = Path(out)
    with atomic_path(out.parent / HELDOUT_FILE) as tmp:
        heldout.to_csv(tmp, index=False, float_format="%.17g")
    document = metrics.weights_document(
        weights,
        objects=[o.name for o in objects],
        loss=dict(LAMBDAS, epsilon=epsilon, soft_rank="Blondel et al. 2020, l2 (ascending)",
                  soft_rank_scale="per-object std of plain SAUCD",
                  regulariser="added once to the mean over objects",
                  optimizer="L-BFGS-B, w >= 0, start all ones"),
        fit=info,
        looo=folds,
        observers=provenance["observers"],
        inputs={"measure": str(measure), "scores": str(scores)},
        seconds=round(time.perf_counter() - started, 3))
    write_json(out, document)
    return document


def add_arguments(parser) -> None:
    """The options of ``shape-grading train-weights``, added to ``parser``."""
    parser.add_argument("--measure", required=True,
                        help="measure folder (or its metrics.csv) holding knot_masses.csv")
    parser.add_argument("--scores", required=True, help="human_scores.csv")
    parser.add_argument("--out", required=True, help="weights.json to write "
                        f"({HELDOUT_FILE} is written beside it)")
    parser.add_argument("--epsilon", type=float, default=DEFAULT_EPSILON,
                        help="soft-rank regularization, in units of each object's plain-SAUCD "
                        f"standard deviation (default {DEFAULT_EPSILON})")


def main(args) -> int:
    """``shape-grading train-weights`` with the parsed ``args``; returns the exit status."""
    doc = train_weights(args.measure, args.scores, args.out, args.epsilon)
    print(f"wrote {args.out}: loss {doc['fit']['loss_start']:.4f} -> "
          f"{doc['fit']['loss_final']:.4f} on {len(doc['objects'])} objects "
          f"({doc['seconds']:.1f} s)")
    return 0
