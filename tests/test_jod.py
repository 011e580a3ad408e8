"""JOD scaling (Thurstone Case V, as pwcmp's pw_scale) against pwcmp run in GNU Octave."""
import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import check_grad
from scipy.stats import binom, norm

from shape_grading.errors import ShapeGradingError
from shape_grading.study import jod
from shape_grading.study.jod import JODWarning, jod_scale

FIXTURE = json.loads((Path(__file__).parent / "fixtures" / "pwcmp" / "pw_scale.json").read_text())
CASES = FIXTURE["cases"]
OPTIONS = [("gaussian", "mean0"), ("gaussian", "fix0"), ("none", "mean0"), ("none", "fix0")]


def _divergent() -> set:
    """Cases with no finite maximum likelihood under prior "none" (pwcmp: where fminunc stops)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", JODWarning)
        return {name for name, case in CASES.items()
                if not jod._strongly_connected(jod._joined(np.array(case["counts"], float))[0])}


DIVERGENT = _divergent()


def scale(counts, prior, regularization):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", JODWarning)
        return jod_scale(np.array(counts), prior, regularization)


@pytest.mark.parametrize("prior,regularization", OPTIONS)
@pytest.mark.parametrize("name", sorted(CASES))
def test_agrees_with_pwcmp_in_octave(name, prior, regularization):
    if prior == "none" and name in DIVERGENT:
        with pytest.raises(ShapeGradingError, match="no finite maximum-likelihood"):
            scale(CASES[name]["counts"], prior, regularization)
        assert np.ptp(CASES[name]["jod_tol_1e-12"][f"{prior}/{regularization}"]) > 10
        return
    ours = scale(CASES[name]["counts"], prior, regularization)
    ref = np.array(CASES[name]["jod_tol_1e-12"][f"{prior}/{regularization}"])
    assert np.abs(ours - ref).max() < 1e-3


def test_fixture_covers_pwcmps_example_and_three_simulated_studies():
    assert {n for n in CASES if n.startswith("ex3_")} == {
        "ex3_corridor", "ex3_exhibition", "ex3_rivoli", "ex3_students", "ex3_window"}
    assert len([n for n in CASES if n.startswith("sim_")]) == 3
    assert DIVERGENT == {"sim_s4_n0.25"}


def test_one_jod_is_75_percent_preference():
    q = jod_scale([[0, 300], [100, 0]], prior="none", regularization="fix0")
    assert q[0] == 0 and q[1] == pytest.approx(-1.0, abs=1e-5)          # the MLE, analytically
    assert norm.cdf((q[0] - q[1]) / jod.SIGMA) == pytest.approx(0.75, abs=1e-5)
    q = jod_scale([[0, 300], [100, 0]])                                  # defaults: mean ~0
    assert q[0] - q[1] == pytest.approx(1.0, abs=1e-3) and abs(q.mean()) < 1e-3


@pytest.mark.parametrize("prior", jod.PRIORS)
@pytest.mark.parametrize("name", ["edge_unanimous", "sim_s32_n1.0"])
def test_gradient_and_hessian_match_finite_differences(name, prior):
    D = np.array(CASES[name]["counts"], float)
    joined, unanimous = jod._joined(D)
    objective = jod._Objective(joined, unanimous, prior)
    x = np.random.default_rng(0).normal(size=len(D) - 1)
    assert check_grad(lambda v: objective(v)[0], lambda v: objective(v)[1], x) < 1e-5 * (
        1 + np.abs(objective(x)[1]).max())
    h = 1e-5
    numeric = np.array([(objective(x + h * e)[1] - objective(x - h * e)[1]) / (2 * h)
                        for e in np.eye(len(x))])
    hessian = objective(x)[2]
    assert np.abs(numeric - hessian).max() < 1e-6 * np.abs(hessian).max()
    assert np.abs(hessian - hessian.T).max() < 1e-9 * np.abs(hessian).max()


def pwcmp_objective(q: np.ndarray, D: np.ndarray, prior: str) -> float:
    """pw_scale's negative log posterior written out over ordered pairs, with scipy's binomial
    probabilities (an independent transcription: no mirrored pairs, no log space)."""
    total = D + D.T
    unanimous = (total > 0) & ~((D > 0) & (D.T > 0))
    rows, cols = np.nonzero(total > 0)
    P = norm.cdf((q[rows] - q[cols]) / jod.SIGMA)
    value = -np.sum(D[rows, cols] * np.log(P) + D[cols, rows] * np.log1p(-P))
    if prior == "gaussian":
        shifted = D.copy()
        shifted[unanimous & (D == 0)] = 1
        shifted[unanimous & (D != 0)] -= 1
        n, k = total[rows, cols], shifted[rows, cols]
        like = binom.pmf(k[None, :], n[None, :], P[:, None])    # [at pair o, answers of pair o']
        prior_o = (like / like.sum(axis=0)).sum(axis=1)
        value -= np.sum(np.log(prior_o + 0.1))
    return value + 0.01 * q.mean() ** 2


@pytest.mark.parametrize("prior", jod.PRIORS)
@pytest.mark.parametrize("name", ["ex3_students", "sim_s8_n0.5", "edge_unanimous"])
def test_the_scores_are_the_minimum_of_pwcmps_objective(name, prior):
    # the finite-difference gradient of the written-out objective vanishes at the scores: an error
    # of 1e-7 JOD would leave a gradient of about 1e-7 times the curvature (tens to hundreds here)
    D = np.array(CASES[name]["counts"], float)
    if prior == "none" and name in DIVERGENT:
        return
    q = scale(D, prior, "mean0")
    h = 1e-5
    grad = [(pwcmp_objective(q + h * e, D, prior) - pwcmp_objective(q - h * e, D, prior)) / (2 * h)
            for e in np.eye(len(q))]
    assert np.abs(grad).max() < 1e-7
    assert abs(q.mean()) < 1e-12


def test_mean0_is_fix0_shifted_to_mean_zero():
    # the penalty only fixes the mean: everything else depends on differences
    for name in ("ex3_corridor", "sim_s8_n0.5"):
        fix0 = scale(CASES[name]["counts"], "gaussian", "fix0")
        mean0 = scale(CASES[name]["counts"], "gaussian", "mean0")
        assert fix0[0] == 0 and np.abs(mean0 - (fix0 - fix0.mean())).max() < 1e-12


def test_pairs_compared_thousands_of_times_do_not_underflow():
    # a binomial likelihood of 2,000 answers is below 1e-600 away from its peak: log space
    rng = np.random.default_rng(4)
    q = np.linspace(-2, 2, 6)
    P = norm.cdf((q[:, None] - q[None, :]) / jod.SIGMA)
    wins = np.triu(rng.binomial(2000, P), 1)
    D = (wins + np.tril(2000 - wins.T, -1)).astype(float)
    np.fill_diagonal(D, 0)
    fitted = jod_scale(D)
    assert np.all(np.isfinite(fitted)) and np.abs(fitted - (q - q.mean())).max() < 0.1


def test_never_compared_and_disconnected_are_joined_as_pwcmp_with_a_warning():
    for name in ("edge_never_compared", "edge_disconnected"):
        with pytest.warns(JODWarning, match="disconnected components"):
            q = jod_scale(CASES[name]["counts"])
        assert np.all(np.isfinite(q))
    # the never-compared condition is tied with the best of the rest, as pwcmp does
    q = scale(CASES["edge_never_compared"]["counts"], "gaussian", "mean0")
    assert q[4] == pytest.approx(q[:4].max(), abs=0.2)


def test_the_prior_bounds_a_unanimous_pair_that_others_place():
    # mesh 2 lost all 5 comparisons with mesh 0, which tied 3-3 with mesh 1: the prior keeps it
    # at a finite distance where the likelihood alone has none
    q = jod_scale([[0, 3, 5], [3, 0, 0], [0, 0, 0]])
    assert np.all(np.isfinite(q)) and 0 < q[0] - q[2] < 5 and q[0] == pytest.approx(q[1])
    with pytest.raises(ShapeGradingError, match="no finite maximum-likelihood"):
        jod_scale([[0, 3, 5], [3, 0, 0], [0, 0, 0]], prior="none")


def test_two_conditions_and_one_unanimous_pair_have_no_maximum_even_with_the_prior():
    # with a single pair the prior's normalisation cancels it: the posterior falls without end
    # as the distance grows; pwcmp returns where fminunc stops, we where Newton stops, and warn
    with pytest.warns(JODWarning, match="no maximum"):
        q = jod_scale([[0, 5], [0, 0]])
    assert np.all(np.isfinite(q)) and q[0] - q[1] > 5


def test_a_session_whose_scores_creep_off_without_end_stops_with_a_warning():
    # one simulated Swiss session (each pair seen about once): the posterior falls ever more
    # slowly as some scores grow, with an indefinite Hessian; the optimiser stops where the
    # gradient is below 1e-9 instead of running out of steps
    from shape_grading.study.designs import swiss

    levels = np.tile(np.arange(1, 5), 7)
    quality = -(levels - levels.mean()) / levels.std()
    rng = np.random.default_rng([0, 19, 500])
    D = swiss.play(quality, 0.5, rng.integers(2**31, size=8), 6, rng)[0]
    with pytest.warns(JODWarning, match="no maximum"):
        q, evaluations = jod.jod_fit(D)
    assert np.all(np.isfinite(q)) and evaluations < 200


@pytest.mark.parametrize("bad,match", [
    ([[0, 1, 2], [1, 0, 1]], "square"), ([[0, -1], [1, 0]], "non-negative integer"),
    ([[0, 0.5], [1, 0]], "non-negative integer"), ([[0]], "at least 2")])
def test_bad_counts_are_refused(bad, match):
    with pytest.raises(ShapeGradingError, match=match):
        jod_scale(bad)


def test_bad_options_are_refused():
    with pytest.raises(ShapeGradingError, match="prior must be"):
        jod_scale([[0, 1], [1, 0]], prior="bounded")
    with pytest.raises(ShapeGradingError, match="regularization must be"):
        jod_scale([[0, 1], [1, 0]], regularization="fix1")
