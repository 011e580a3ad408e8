"""The exact spectrum engine (docs/saucd.md §4) against full dense scipy.linalg.eigh, and the vertex limit."""
from __future__ import annotations

import importlib

import numpy as np
import pytest
import scipy.linalg
import trimesh

from helpers.sample_meshes import bunny, with_floating_spheres
from metrics import MeshTooLarge, Spectrum, kept_reductions, laplacian, saucd, spectrum

engine = importlib.import_module("metrics.spectrum")   # the module (metrics.spectrum is the function)


def cube() -> trimesh.Trimesh:
    mesh = trimesh.creation.box()
    for _ in range(3):
        mesh = mesh.subdivide()
    return mesh


def seed_tetrahedron() -> trimesh.Trimesh:
    fold = np.arcsin(2 * np.sin(np.pi / 12))
    s = np.sqrt(3) / 2
    v = [[-s, 0, 0], [0, 0.5 * np.cos(fold), 0.5 * np.sin(fold)], [s, 0, 0],
         [0, 0.5 * np.cos(fold), -0.5 * np.sin(fold)]]
    return trimesh.Trimesh(v, [[1, 2, 0], [3, 0, 2], [0, 1, 3], [2, 3, 1]], process=False)


MESHES = {
    "sphere": lambda: trimesh.creation.icosphere(subdivisions=3),   # 642 vertices, degenerate
    "components": with_floating_spheres,                             # block diagonal Laplacian
    "cube": cube,                                                    # right angles: zero weights
    "bunny": lambda: bunny(700),
    "seed": seed_tetrahedron,
}


def dense_spectrum(mesh, operator):
    """Reference: full dense eigendecomposition (divide and conquer) with eigenvectors."""
    values, vectors = scipy.linalg.eigh(laplacian(mesh, operator).toarray(), driver="evd")
    centred = mesh.vertices - mesh.vertices.mean(axis=0)
    return np.maximum(values, 0), np.linalg.norm(vectors.T @ centred, axis=1)


def assert_same_spectrum(fast: Spectrum, values, amplitudes, total):
    """λ agree to 1e-9·max λ. With (near-)degenerate eigenvalues the individual eigenvectors are
    not unique, but the projection onto each eigenspace is: eigenvalues closer than 1e-6·max λ to
    their neighbour form a cluster, and per cluster sqrt(Σ F²) must agree to 1e-9·‖X‖ (‖X‖ =
    sqrt(Σ_k F_k²), the norm of the centred coordinates)."""
    scale = values.max()
    assert np.abs(fast.eigenvalues - values).max() <= 1e-9 * scale
    labels = np.concatenate([[0], np.cumsum(np.diff(values) > 1e-6 * scale)])
    ours = np.sqrt(np.bincount(labels, weights=fast.amplitudes**2))
    theirs = np.sqrt(np.bincount(labels, weights=amplitudes**2))
    assert np.abs(ours - theirs).max() <= 1e-9 * total
    return labels.max() + 1


@pytest.mark.parametrize("name, operator", [(name, "cotan") for name in MESHES]
                         + [("sphere", "topology"), ("cube", "topology"), ("components", "topology")])
def test_fast_path_matches_dense_eigh(name, operator):
    mesh = MESHES[name]()
    values, amplitudes = dense_spectrum(mesh, operator)
    total = np.linalg.norm(mesh.vertices - mesh.vertices.mean(axis=0))
    fast = spectrum(mesh, operator)
    clusters = assert_same_spectrum(fast, values, amplitudes, total)
    if name == "sphere":
        assert clusters < len(values) - 100      # the test really exercises degenerate clusters


def test_components_are_solved_block_by_block(monkeypatch):
    sizes = []
    solve = engine._block_eigen_projections
    monkeypatch.setattr(engine, "_block_eigen_projections",
                        lambda matrix, *args: sizes.append(matrix.shape[0])
                        or solve(matrix, *args))
    mesh = with_floating_spheres()
    spec = spectrum(mesh)
    assert sorted(sizes) == sorted([42] * 4 + [len(mesh.vertices) - 4 * 42])
    assert np.all(np.diff(spec.eigenvalues) >= 0)
    null = spec.eigenvalues <= 1e-9 * spec.eigenvalues.max()
    assert np.count_nonzero(null) == 5                      # one zero eigenvalue per component


def shuffled(mesh: trimesh.Trimesh, seed: int = 0) -> trimesh.Trimesh:
    """The same surface with its vertices renumbered."""
    order = np.random.default_rng(seed).permutation(len(mesh.vertices))
    return trimesh.Trimesh(mesh.vertices[order], np.argsort(order)[mesh.faces], process=False)


@pytest.mark.parametrize("name", ["sphere", "components", "bunny"])
def test_amplitudes_do_not_depend_on_vertex_order(name):
    """Renumbering vertices changes the basis LAPACK picks inside degenerate eigenspaces (the
    sphere's, the congruent floating spheres'); the reported amplitudes must not change."""
    mesh = MESHES[name]()
    a, b = spectrum(mesh), spectrum(shuffled(mesh))
    total = np.linalg.norm(mesh.vertices - mesh.vertices.mean(axis=0))
    assert np.abs(a.eigenvalues - b.eigenvalues).max() <= 1e-9 * a.eigenvalues.max()
    assert np.abs(a.amplitudes - b.amplitudes).max() <= 1e-9 * total
    reference = bunny(300)
    assert saucd(shuffled(mesh), reference) == pytest.approx(saucd(mesh, reference), abs=1e-9)


def test_degenerate_eigenspaces_share_their_energy():
    values = np.array([0.0, 1.0, 1.0 + 1e-13, 1.0 + 2e-13, 2.0])
    projections = np.array([[0, 0, 0], [3, 0, 0], [0, 4, 0], [0, 0, 0], [1, 1, 1.0]])
    amplitudes = engine.eigenspace_amplitudes(values, projections)
    assert amplitudes[1:4] == pytest.approx([np.sqrt(25 / 3)] * 3)
    assert amplitudes[0] == 0 and amplitudes[4] == pytest.approx(np.sqrt(3))


def test_mrrr_fallback_matches_dense_eigh(monkeypatch):
    def failing(*args):
        raise np.linalg.LinAlgError("forced")

    monkeypatch.setattr(engine, "_tridiagonal_projections", failing)
    mesh = trimesh.creation.icosphere(subdivisions=2)
    values, amplitudes = dense_spectrum(mesh, "cotan")
    total = np.linalg.norm(mesh.vertices - mesh.vertices.mean(axis=0))
    assert_same_spectrum(spectrum(mesh), values, amplitudes, total)


def test_spectrum_properties():
    mesh = bunny(700)
    spec = spectrum(mesh)
    centred = mesh.vertices - mesh.vertices.mean(axis=0)
    assert len(spec.eigenvalues) == len(mesh.vertices)
    assert (np.diff(spec.eigenvalues) >= 0).all() and spec.eigenvalues.min() >= 0
    assert spec.eigenvalues[0] <= 1e-12 * spec.eigenvalues[-1]
    # Parseval: the projections on an orthonormal basis keep the signal's energy; F_0 = 0.
    assert np.isclose((spec.amplitudes**2).sum(), (centred**2).sum(), rtol=1e-12)
    assert spec.amplitudes[0] <= 1e-12 * np.linalg.norm(centred)
    assert not spec.eigenvalues.flags.writeable
    assert spec.eigenvalues.max() <= 2 * laplacian(mesh).diagonal().max()    # seed §2, Eq. 21


def test_spectrum_is_invariant_to_rigid_motion():
    mesh = bunny(700)
    rotation = trimesh.transformations.random_rotation_matrix(np.random.default_rng(3).random(3))
    moved = mesh.copy()   # bunny() is cached: never modify its result in place
    moved.apply_transform(rotation)
    moved.apply_translation([5.0, -2.0, 1.0])
    a, b = spectrum(mesh), spectrum(moved)
    assert np.allclose(a.eigenvalues, b.eigenvalues, rtol=0, atol=1e-9 * a.eigenvalues.max())
    assert np.allclose(a.amplitudes, b.amplitudes, rtol=0, atol=1e-7 * a.amplitudes.max())


def test_raw_arrays_are_accepted():
    mesh = trimesh.creation.icosphere(subdivisions=1)
    a, b = spectrum(mesh), spectrum((mesh.vertices.tolist(), mesh.faces.tolist()))
    assert np.array_equal(a.eigenvalues, b.eigenvalues) and np.array_equal(a.amplitudes, b.amplitudes)


def test_too_many_vertices_is_refused_before_any_allocation(monkeypatch):
    def must_not_run(*args, **kwargs):
        raise AssertionError("the Laplacian was built for a refused mesh")

    monkeypatch.setattr(engine, "laplacian", must_not_run)
    n = 20_001
    huge = (np.random.default_rng(0).random((n, 3)), np.array([[0, 1, 2]]))
    with pytest.raises(MeshTooLarge) as info:
        spectrum(huge)
    message = str(info.value)
    assert "20001 vertices" in message and "20000" in message
    assert f"{2 * n**2 * 8 / 1e9:.1f} GB" in message and "min" in message
    assert "max_vertices" in message and "SHAPE_GRADING_MAX_VERTICES" in message


def test_vertex_limit_from_argument_and_environment(monkeypatch):
    mesh = trimesh.creation.icosphere(subdivisions=1)       # 42 vertices
    with pytest.raises(MeshTooLarge):
        spectrum(mesh, max_vertices=41)
    assert len(spectrum(mesh, max_vertices=42).eigenvalues) == 42
    monkeypatch.setenv("SHAPE_GRADING_MAX_VERTICES", "41")
    with pytest.raises(MeshTooLarge, match="limit of 41"):
        spectrum(mesh)
    assert len(spectrum(mesh, max_vertices=100).eigenvalues) == 42   # the argument wins
    monkeypatch.setenv("SHAPE_GRADING_MAX_VERTICES", "many")
    with pytest.raises(ValueError, match="SHAPE_GRADING_MAX_VERTICES"):
        spectrum(mesh)


def test_unknown_operator_is_rejected():
    with pytest.raises(ValueError, match="operator"):
        spectrum(trimesh.creation.icosphere(subdivisions=1), "spectral")


def with_sliver_flap(mesh: trimesh.Trimesh, height: float = 1e-12) -> trimesh.Trimesh:
    """The mesh plus one vertex a relative ``height`` off the midpoint of an edge, joined to that
    edge by a single sliver face (area ratio ~1e-12): max λ jumps to ~4e11 (the old default bone reference)."""
    a, b = mesh.faces[0, :2]
    v = mesh.vertices
    tip = 0.5 * (v[a] + v[b]) + height * np.linalg.norm(v[a] - v[b]) * mesh.face_normals[0]
    return trimesh.Trimesh(np.vstack([v, tip]), np.vstack([mesh.faces, [[a, b, len(v)]]]),
                           process=False)


def test_a_sliver_face_does_not_merge_distinct_eigenvalues():
    """The old clustering rule (gap ≤ 1e-10·max λ) put 127 of these 301 eigenvalues in one cluster
    and flattened their amplitudes. The bunny has no symmetry, so every eigenvalue is simple: each
    amplitude must be its own eigenvector's, as dense eigh computes it."""
    mesh = with_sliver_flap(bunny(300))
    values, amplitudes = dense_spectrum(mesh, "cotan")
    assert values.max() > 1e8 * np.median(values)            # really ill-conditioned
    old = np.concatenate([[0], np.cumsum(np.diff(values) > 1e-10 * values.max())])
    assert np.bincount(old).max() > 100                      # the bug's grouping
    fast = spectrum(mesh)
    assert np.array_equal(engine.eigenspace_clusters(fast.eigenvalues), np.arange(len(values)))
    total = np.linalg.norm(mesh.vertices - mesh.vertices.mean(axis=0))
    assert np.abs(fast.amplitudes - amplitudes).max() <= 1e-5 * total
    assert np.abs(fast.eigenvalues - values).max() <= 1e-13 * values.max()


def test_eigenspace_clusters_are_relative_to_their_own_size():
    eps = np.finfo(float).eps
    values = np.array([0.0, 1e-12, 1.0, 1.0 + 100 * eps, 1.0 + 1e-9, 1e5, 1e5 * (1 + 100 * eps)])
    # zero and its round-off neighbour (≤ 8ε·max λ); an exact pair split by 100ε; a distinct value
    # 1e-9 above, although below the old 1e-10·max λ = 1e-5; the top pair split by 100ε of its size.
    assert engine.eigenspace_clusters(values).tolist() == [0, 0, 1, 1, 2, 3, 3]
    assert engine.eigenspace_clusters(np.array([5.0])).tolist() == [0]


@pytest.mark.parametrize("convention", ["saucd", "authors"])
def test_topology_solution_is_reused_for_a_shared_connectivity(monkeypatch, convention):
    """Same faces, other coordinates: the second topology spectrum skips the tridiagonal
    reduction and is bitwise what a fresh solve gives; other operators are never kept."""
    kept_reductions.clear()
    reductions = []
    reduce = engine._tridiagonalize
    monkeypatch.setattr(engine, "_tridiagonalize",
                        lambda matrix: reductions.append(1) or reduce(matrix))
    mesh = bunny(300)
    moved = trimesh.Trimesh(mesh.vertices + 0.01 * np.random.default_rng(0).standard_normal(
        mesh.vertices.shape), mesh.faces, process=False)
    first = engine.compute_spectrum(mesh, "topology", convention=convention)
    second = engine.compute_spectrum(moved, "topology", convention=convention)
    assert len(reductions) == 1
    kept_reductions.clear()
    fresh = engine.compute_spectrum(moved, "topology", convention=convention)
    assert len(reductions) == 2
    assert np.array_equal(second.eigenvalues, fresh.eigenvalues)
    assert np.array_equal(second.amplitudes, fresh.amplitudes)
    assert np.array_equal(first.eigenvalues, second.eigenvalues)
    assert not np.array_equal(first.amplitudes, second.amplitudes)
    engine.compute_spectrum(moved, "cotan", convention=convention)
    assert len(kept_reductions._KEPT) == 1


def test_kept_solutions_stay_within_their_memory_budget(monkeypatch):
    """Over REUSE_BYTES or REUSE_ENTRIES, the least recently used solutions are dropped first;
    one larger than the budget is not kept at all (a 20,000-vertex solution is 3.2 GB). A
    dropped solution is solved again to the same numbers."""
    kept_reductions.clear()
    matrices = [engine.laplacian(bunny(n), "topology") for n in (200, 300, 400)]
    signals = [np.asfortranarray(np.ones((m.shape[0], 2))) for m in matrices]
    keys = [engine._matrix_key(m) for m in matrices]
    def reused(i):
        return engine._reused_projections(matrices[i], keys[i], signals[i])

    first = [reused(i) for i in range(3)]
    sizes = [s.nbytes for s in kept_reductions._KEPT.values()]
    assert sizes[0] >= 200**2 * 8
    monkeypatch.setattr(kept_reductions, "REUSE_BYTES", sizes[1] + sizes[2])
    reused(2)
    assert list(kept_reductions._KEPT) == keys[1:]
    reused(1)                                     # now the most recently used
    reused(0)                                     # solved again, the same; drops the 400
    assert list(kept_reductions._KEPT) == [keys[1], keys[0]]
    assert all(np.array_equal(a, b) for a, b in zip(reused(0), first[0]))
    monkeypatch.setattr(kept_reductions, "REUSE_BYTES", 1.0)
    reused(1)
    assert not kept_reductions._KEPT
    monkeypatch.setattr(kept_reductions, "REUSE_ENTRIES", 2)
    monkeypatch.setattr(kept_reductions, "REUSE_BYTES", 1e12)
    for i in range(3):
        reused(i)
    assert list(kept_reductions._KEPT) == keys[1:]
    kept_reductions.clear()


@pytest.mark.parametrize("operator, convention", [("cotan", "saucd"), ("cotan", "authors"),
                                                  ("topology", "saucd"), ("topology", "authors")])
def test_a_block_met_again_is_read_from_the_cache_not_solved(tmp_path, monkeypatch, operator,
                                                             convention):
    """The reference surface inside an outlier mesh (the reference plus floating spheres) is
    read from the spectrum cache's block store after the reference's own spectrum: the mean the
    spheres move and the authors' Gershgorin shift do not change that block. The result is
    bitwise the same as a solve without any cache."""
    from metrics.spectrum_cache import SpectrumCache

    kept_reductions.clear()
    reference = bunny(300)
    sphere = trimesh.creation.icosphere(subdivisions=1, radius=0.02).apply_translation([0.3, 1, 0])
    outliers = trimesh.Trimesh(np.vstack([reference.vertices, sphere.vertices]),
                               np.vstack([reference.faces, sphere.faces + len(reference.vertices)]),
                               process=False)
    cache = SpectrumCache(tmp_path)
    cache.get_or_compute(reference, operator, convention=convention)
    kept_reductions.clear()
    sizes = []
    reduce = engine._tridiagonalize
    monkeypatch.setattr(engine, "_tridiagonalize",
                        lambda matrix: sizes.append(matrix.shape[0]) or reduce(matrix))
    cached = cache.get_or_compute(outliers, operator, convention=convention)
    assert sizes == [len(sphere.vertices)]          # only the sphere was solved
    kept_reductions.clear()
    fresh = engine.compute_spectrum(outliers, operator, convention=convention)
    assert np.array_equal(cached.eigenvalues, fresh.eigenvalues)
    assert np.array_equal(cached.amplitudes, fresh.amplitudes)
    if convention == "saucd":     # and it is the exact spectrum (the authors' has its own tests)
        total = np.linalg.norm(outliers.vertices - outliers.vertices.mean(axis=0))
        assert_same_spectrum(fresh, *dense_spectrum(outliers, operator), total)


def test_small_blocks_are_solved_not_stored(tmp_path):
    """A floating sphere (42 vertices) is cheaper to solve than to read: only blocks of
    STORED_BLOCK_VERTICES or more reach the block store."""
    from metrics.spectrum_cache import SpectrumCache

    mesh = with_floating_spheres()            # a 300-vertex bunny and four 42-vertex spheres
    SpectrumCache(tmp_path).get_or_compute(mesh, "cotan")
    assert len(list((tmp_path / "blocks").iterdir())) == 1
    assert 42 < engine.STORED_BLOCK_VERTICES <= 300
