"""JOD scaling (Thurstone Case V, as pwcmp's pw_scale) against pwcmp run in GNU Octave."""
import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import check_grad
from scipy.stats import norm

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


@pytest.mark.parametrize("prior,regularization", OPTIONS)
def test_gradient_matches_finite_differences(prior, regularization):
    D = np.array(CASES["edge_unanimous"]["counts"], float)
    joined, unanimous = jod._joined(D)
    objective = jod._Objective(joined, unanimous, prior, regularization)
    x = np.random.default_rng(0).normal(size=len(D) - (regularization == "fix0"))
    assert check_grad(lambda v: objective(v)[0], lambda v: objective(v)[1], x) < 1e-5


def test_never_compared_and_disconnected_are_joined_as_pwcmp_with_a_warning():
    for name in ("edge_never_compared", "edge_disconnected"):
        with pytest.warns(JODWarning, match="disconnected components"):
            q = jod_scale(CASES[name]["counts"])
        assert np.all(np.isfinite(q))
    # the never-compared condition is tied with the best of the rest, as pwcmp does
    q = scale(CASES["edge_never_compared"]["counts"], "gaussian", "mean0")
    assert q[4] == pytest.approx(q[:4].max(), abs=0.2)


def test_a_unanimous_pair_has_a_finite_scale_with_the_prior():
    q = jod_scale([[0, 5], [0, 0]])
    assert np.all(np.isfinite(q)) and 0 < q[0] - q[1] < 10
    with pytest.raises(ShapeGradingError, match="no finite maximum-likelihood"):
        jod_scale([[0, 5], [0, 0]], prior="none")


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
