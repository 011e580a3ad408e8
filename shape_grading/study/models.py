"""The models fitted to a study's pairwise choices, and their session bootstrap (docs/tournament.md).

- ``bt``: Bradley–Terry log-strengths (mean 0), ``choix.ilsr_pairwise_dense`` with
  regularization ``BT_ALPHA``;
- ``jod``: pwcmp's JOD scale (:func:`.jod.jod_scale`, prior ``JOD_PRIOR``, ``JOD_REGULARIZATION``).

Both are fitted to the summed win matrix of an object's sessions (``wins[i, j]`` = times mesh i
was picked over j). Their 95 % intervals are percentile intervals over ``reps`` resamples of
the sessions with replacement, the same resamples for both models; each replicate's fit starts
from the full-data estimate. The resamples are drawn here, one ``rng.integers`` call per
replicate in order, and the replicates are fitted in tasks of ``REPLICATES_PER_TASK`` on the
caller's executor, so an object's replicates spread over all its workers; a replicate's fit
depends only on its win matrix and the estimate, so the scores depend neither on the executor
nor on the number of workers. ``choix`` and ``scipy`` are imported by the fits, not with this
module (``shape-grading scores`` stays light to load).
"""
from __future__ import annotations

import functools
from concurrent.futures import Executor

import numpy as np

BT_ALPHA = 0.01
JOD_PRIOR, JOD_REGULARIZATION = "gaussian", "mean0"  # pwcmp's defaults
MODELS = ("bt", "jod")
REPLICATES_PER_TASK = 25


def bradley_terry(wins: np.ndarray, initial=None) -> np.ndarray:
    """Log-strengths (mean 0) from a win-count matrix (``wins[i, j]`` = times i beat j)."""
    import choix   # loads scipy.stats: imported here so that the module itself stays light

    params = choix.ilsr_pairwise_dense(wins, alpha=BT_ALPHA, initial_params=initial)
    return params - params.mean()


def jod(wins: np.ndarray, initial=None) -> np.ndarray:
    """pwcmp-style JOD (:mod:`.jod`, which loads scipy)."""
    from .jod import jod_scale

    return jod_scale(wins, JOD_PRIOR, JOD_REGULARIZATION, initial)


FITS = {"bt": bradley_terry, "jod": jod}


@functools.cache
def _blas():
    """This process's BLAS thread pools (``threadpoolctl``), found once the fits' libraries are
    loaded. The fits' products are small (a few hundred rows): BLAS's threads cost more than
    they save, up to three times the time when the cores are busy (docs/performance.md)."""
    import choix  # noqa: F401  (their BLAS is loaded before the pools are listed)
    from threadpoolctl import ThreadpoolController

    from . import jod as _  # noqa: F401

    return ThreadpoolController()


def _fit_all(wins: np.ndarray, initial: dict | None) -> dict[str, np.ndarray]:
    return {name: fit(wins, None if initial is None else initial[name])
            for name, fit in FITS.items()}


def fit_models(wins: np.ndarray, initial: dict | None = None) -> dict[str, np.ndarray]:
    """Every model of ``FITS`` fitted to one win matrix (each from ``initial[name]`` if given),
    BLAS on one thread."""
    with _blas().limit(limits=1, user_api="blas"):
        return _fit_all(wins, initial)


def fit_replicates(wins: np.ndarray, initial: dict) -> dict[str, np.ndarray]:
    """Every model fitted to each of a stack of win matrices (replicates × m × m), from
    ``initial``, BLAS on one thread."""
    with _blas().limit(limits=1, user_api="blas"):
        fits = [_fit_all(w, initial) for w in wins]
    return {name: np.array([f[name] for f in fits]) for name in FITS}


def resample(per_session: np.ndarray, reps: int, rng: np.random.Generator) -> np.ndarray:
    """Win matrices (reps × m × m) of ``reps`` resamples of the sessions with replacement."""
    n_sessions = len(per_session)
    counts = np.array([np.bincount(rng.integers(n_sessions, size=n_sessions),
                                   minlength=n_sessions) for _ in range(reps)])
    # integer counts: the sums are exact in floating point, in any order
    return (counts @ per_session.reshape(n_sessions, -1)).reshape(reps, *per_session.shape[1:])


def fit_with_bootstrap(objects: list[np.ndarray], reps: int, rngs: list[np.random.Generator],
                       running: Executor) -> list[dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]]:
    """Per object (its per-session win matrices, sessions × m × m, and its random stream): per
    model, (estimate, 2.5 and 97.5 percentiles) over ``reps`` session resamples, fitted on
    ``running``. NaN where there are no sessions, and for the interval with fewer than two
    sessions or ``reps`` ≤ 0."""
    estimates = [running.submit(fit_models, p.sum(axis=0)) if len(p) else None for p in objects]
    tasks = []
    for per_session, rng, estimate in zip(objects, rngs, estimates):
        if estimate is None or reps <= 0 or len(per_session) < 2:
            tasks.append([])
            continue
        wins = resample(per_session, reps, rng)
        initial = estimate.result()
        tasks.append([running.submit(fit_replicates, wins[start:start + REPLICATES_PER_TASK],
                                     initial)
                      for start in range(0, reps, REPLICATES_PER_TASK)])
    out = []
    for per_session, estimate, chunks in zip(objects, estimates, tasks):
        nan = np.full(per_session.shape[1], np.nan)
        if estimate is None:
            out.append({name: (nan, nan, nan) for name in FITS})
            continue
        fitted = estimate.result()
        if not chunks:
            out.append({name: (fitted[name], nan, nan) for name in FITS})
            continue
        draws = [chunk.result() for chunk in chunks]
        out.append({name: (fitted[name], *np.percentile(
            np.concatenate([d[name] for d in draws]), [2.5, 97.5], axis=0)) for name in FITS})
    return out
