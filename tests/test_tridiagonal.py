"""metrics.tridiagonal: eigenvalues and ZᵀY of a symmetric tridiagonal matrix without forming Z,
checked against scipy's dense and tridiagonal solvers and basis-free identities."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sl

from metrics import tridiagonal
from metrics.tridiagonal import ql_projections

ROOT = Path(__file__).resolve().parents[1]


def dense(d, e):
    return np.diag(d) + np.diag(e, 1) + np.diag(e, -1)


def assert_moments(d, e, y, values, projections, tol):
    """Σ_k λ_kʲ p_k p_kᵀ = Yᵀ Tʲ Y for j = 0, 1, 2: true in any eigenbasis, signs included."""
    t = dense(d, e)
    scale = max(np.abs(values).max(), 1e-300)
    for power in range(3):
        expected = y.T @ np.linalg.matrix_power(t, power) @ y
        got = (projections * values[:, None] ** power).T @ projections
        assert np.abs(got - expected).max() <= tol * scale**power * np.abs(y).sum() ** 2


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_tridiagonal_matches_scipy(seed):
    rng = np.random.default_rng(seed)
    n = 300
    d, e = rng.standard_normal(n), rng.standard_normal(n - 1)
    y = rng.standard_normal((n, 4))
    values, projections = ql_projections(d, e, y)
    reference, vectors = sl.eigh_tridiagonal(d, e)
    assert np.all(np.diff(values) >= 0)
    assert np.abs(values - reference).max() <= 50 * np.finfo(float).eps * np.abs(reference).max()
    # distinct eigenvalues: each row is uᵀY up to the eigenvector's sign
    expected = vectors.T @ y
    signs = np.sign(np.sum(projections * expected, axis=1))
    assert np.abs(projections - signs[:, None] * expected).max() <= 1e-10
    assert_moments(d, e, y, values, projections, 1e-12)


def test_graded_and_extreme_scales_neither_overflow_nor_lose_accuracy():
    rng = np.random.default_rng(3)
    n = 120
    grading = 10.0 ** np.linspace(-6, 6, n)
    d = grading * (1 + rng.random(n))
    e = np.sqrt(grading[:-1] * grading[1:]) * rng.random(n - 1)
    y = rng.standard_normal((n, 3))
    values, projections = ql_projections(d, e, y)
    reference = sl.eigh_tridiagonal(d, e, eigvals_only=True)
    assert np.abs(values - reference).max() <= 100 * np.finfo(float).eps * reference.max()
    assert_moments(d, e, y, values, projections, 1e-11)
    for factor in (1e-300, 1e300):          # squares of these would underflow / overflow
        scaled, scaled_projections = ql_projections(d * factor, e * factor, y)
        assert np.abs(scaled / factor - values).max() <= 1e-13 * values.max()
        assert np.allclose(np.abs(scaled_projections), np.abs(projections), rtol=1e-9, atol=1e-12)


def test_repeated_eigenvalues_keep_their_energy():
    """Three decoupled copies of one block (e = 0 between them): every eigenvalue is triple, and
    the energy of each eigenspace is that of the three blocks together."""
    rng = np.random.default_rng(4)
    block_d, block_e = rng.random(20) + 1, rng.random(19)
    d = np.tile(block_d, 3)
    e = np.concatenate([block_e, [0.0], block_e, [0.0], block_e])
    y = rng.standard_normal((60, 2))
    values, projections = ql_projections(d, e, y)
    block_values, block_vectors = sl.eigh_tridiagonal(block_d, block_e)
    assert np.allclose(values, np.repeat(block_values, 3), rtol=0, atol=1e-13)
    energy = (projections**2).sum(axis=1).reshape(20, 3).sum(axis=1)
    expected = sum(((block_vectors.T @ y[20 * i:20 * (i + 1)]) ** 2).sum(axis=1) for i in range(3))
    assert np.allclose(energy, expected, rtol=1e-10)


def test_small_and_empty_inputs():
    values, projections = ql_projections(np.array([2.5]), np.array([]), np.array([[1.0, -2.0]]))
    assert values.tolist() == [2.5] and projections.tolist() == [[1.0, -2.0]]
    values, projections = ql_projections(np.array([1.0, 1.0]), np.array([1.0]), np.eye(2))
    assert values == pytest.approx([0.0, 2.0], abs=1e-15)
    assert np.abs(projections) == pytest.approx(np.full((2, 2), np.sqrt(0.5)))
    values, projections = ql_projections(np.array([3.0, 1.0, 2.0]), np.zeros(2), np.zeros((3, 0)))
    assert values.tolist() == [1.0, 2.0, 3.0] and projections.shape == (3, 0)
    values, projections = ql_projections(np.zeros(0), np.zeros(0), np.zeros((0, 3)))
    assert values.shape == (0,) and projections.shape == (0, 3)


def test_no_convergence_is_an_error(monkeypatch):
    rng = np.random.default_rng(5)
    d, e, y = rng.random(50), rng.random(49) + 0.5, rng.random((50, 1))
    monkeypatch.setattr(tridiagonal, "MAX_SWEEPS", 0)
    with pytest.raises(np.linalg.LinAlgError, match="did not converge"):
        ql_projections(d, e, y)
    monkeypatch.undo()
    d[7] = np.nan
    with pytest.raises(np.linalg.LinAlgError, match="non-finite"):
        ql_projections(d, e, y)


def test_works_where_numba_can_cache_nothing(tmp_path):
    """A read-only installation with no writable home gives numba no cache folder: the kernel is
    then compiled in memory, with the same numbers (``ZipCacheLocator`` alone finds no place for
    a plain source file, as happens there)."""
    rng = np.random.default_rng(6)
    d, e, y = rng.random(40), rng.random(39), rng.random((40, 2))
    np.savez(tmp_path / "t.npz", d=d, e=e, y=y)
    code = ("import sys, numpy as np\n"
            "from metrics.tridiagonal import ql_projections\n"
            f"t = np.load({str(tmp_path / 't.npz')!r})\n"
            "values, projections = ql_projections(t['d'], t['e'], t['y'])\n"
            f"np.savez({str(tmp_path / 'out.npz')!r}, values=values, projections=projections)\n")
    env = {**os.environ, "NUMBA_CACHE_LOCATOR_CLASSES": "ZipCacheLocator"}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          cwd=ROOT, timeout=300)
    assert done.returncode == 0, done.stderr
    out = np.load(tmp_path / "out.npz")
    values, projections = ql_projections(d, e, y)
    assert np.array_equal(out["values"], values)
    assert np.array_equal(out["projections"], projections)
