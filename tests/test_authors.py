"""The authors' SAUCD convention (metrics.authors, convention="authors") against the values their
published code gives (tests/fixtures/authors-saucd), dense eigh, and their formulas by hand."""
from __future__ import annotations

import functools
import importlib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import scipy.linalg
import trimesh

import metrics
from metrics import authors, saucd, saucd_from_spectra
from metrics.spectrum import compute_spectrum

engine = importlib.import_module("metrics.spectrum")   # the module (metrics.spectrum is the function)
from helpers.sample_meshes import bunny, with_floating_spheres

FIXTURE = Path(__file__).parent / "fixtures" / "authors-saucd"
OPERATOR = {"cotan": "cotan", "topo": "topology"}


@functools.lru_cache(maxsize=None)
def fixture_spectrum(path: str, operator: str):
    mesh = trimesh.load(path)            # default processing, as their read_mesh does
    return compute_spectrum((mesh.vertices, mesh.faces), operator, convention="authors")


@functools.lru_cache(maxsize=None)
def fixture_values(operator: str) -> pd.DataFrame:
    """The fixture's rows of ``operator`` (their name for it) with our value and the difference
    (per operator: an xdist worker computes only the spectra its tests need)."""
    table = pd.read_csv(FIXTURE / "values.csv")
    table = table[table["operator"] == operator].reset_index(drop=True)
    table["ours"] = [saucd_from_spectra(
        fixture_spectrum(str(FIXTURE / "distorted" / f"{r.mesh}.ply"), OPERATOR[r.operator]),
        fixture_spectrum(str(FIXTURE / "reference" / f"{r.reference}.ply"), OPERATOR[r.operator]))
        for r in table.itertuples()]
    table["difference"] = (table["ours"] - table["authors_float64"]).abs()
    return table


@pytest.mark.parametrize("operator", ["cotan", "topo"])
def test_single_component_meshes_match_the_authors_code(operator):
    """The agreement asked of the reimplementation: |ours − authors_float64| ≤ 1e-4 wherever
    the method defines the value (one component: no repeated eigenvalue whose basis the solver
    would choose)."""
    table = fixture_values(operator)
    single = table[table["components"] == 1]
    assert len(single) == 47
    print(f"\n{operator}, {len(single)} single-component meshes: |ours - authors_float64| max "
          f"{single['difference'].max():.2e}, median {single['difference'].median():.2e}")
    assert single["difference"].max() <= 1e-4


@pytest.mark.parametrize("operator", ["cotan", "topo"])
def test_several_component_meshes_are_reported(operator, record_property):
    """Floating spheres and a two-piece surface: a repeated zero eigenvalue, so their single
    amplitudes depend on the basis their solver picked; ours share the eigenspace energy. The
    differences are printed and recorded, and stay within what the float32/float64 runs of their
    own code disagree by on these meshes."""
    table = fixture_values(operator)
    multi = table[table["components"] > 1]
    assert len(multi) == 9 and multi["ours"].between(0, 2).all()
    lines = [f"{r.mesh} ({r.components} components): ours {r.ours:.4f}, authors "
             f"{r.authors_float64:.4f}, difference {r.difference:.4f}" for r in multi.itertuples()]
    print(f"\n{operator}:\n" + "\n".join(lines))
    record_property(f"differences_{operator}", lines)
    own = (multi["authors_float32"] - multi["authors_float64"]).abs().max()
    assert multi["difference"].max() <= max(0.15, own)


def test_fixture_is_the_one_the_values_were_computed_on():
    import hashlib

    table = pd.read_csv(FIXTURE / "values.csv").drop_duplicates("mesh")
    for row in table.itertuples():
        digest = hashlib.sha256((FIXTURE / "distorted" / f"{row.mesh}.ply").read_bytes())
        assert digest.hexdigest() == row.sha256, row.mesh


@pytest.mark.parametrize("operator", ["cotan", "topology"])
def test_indefinite_operators_match_dense_eigh(operator):
    """Their cotan operator is negative semidefinite and A + I indefinite; the shifted PSD engine
    must give dense eigh's eigenvalues, and per eigenspace the same energy of the raw coordinates."""
    mesh = with_floating_spheres()
    vertices = np.vstack([mesh.vertices, [[3.0, 3.0, 3.0]]])        # plus an unreferenced vertex
    faces, _ = authors.clean_faces(vertices, mesh.faces)
    matrix = authors.laplacian(vertices, faces, operator)
    values, vectors = scipy.linalg.eigh(matrix.toarray())
    eigenvalues, amplitudes = engine._indefinite_spectrum(matrix, vertices)
    scale = np.abs(values).max()
    assert np.abs(eigenvalues - values).max() <= 1e-12 * scale
    if operator == "cotan":
        assert values.max() <= 1e-12 * scale
    else:
        assert values.min() < -1 and values.max() > 1
    labels = np.concatenate([[0], np.cumsum(np.diff(values) > 1e-8 * scale)])
    energy = np.bincount(labels, weights=np.linalg.norm(vectors.T @ vertices, axis=1) ** 2)
    ours = np.bincount(labels, weights=amplitudes**2)
    assert np.allclose(ours, energy, rtol=1e-9, atol=1e-9 * energy.sum())


def test_meshes_are_loaded_as_their_trimesh_load_does():
    """A seam (a vertex split in two) is merged and an unused vertex dropped, as their
    trimesh.load(path) does, before anything else."""
    mesh = trimesh.creation.icosphere(subdivisions=2)
    v, f = mesh.vertices, mesh.faces.copy()
    split = np.vstack([v, v[:1], [[9.0, 9.0, 9.0]]])            # a copy of vertex 0, an unused one
    seam = np.flatnonzero((f == 0).any(axis=1))[:2]          # two faces now use the copy
    f[seam] = np.where(f[seam] == 0, len(v), f[seam])
    seamed = compute_spectrum((split, f), "cotan", convention="authors")
    whole = compute_spectrum(mesh, "cotan", convention="authors")
    assert len(seamed.eigenvalues) == len(v)
    assert np.allclose(seamed.eigenvalues, whole.eigenvalues, rtol=0, atol=1e-9 * np.abs(whole.eigenvalues).max())
    assert seamed.conditioning.faces_dropped == 0


def test_laplacian_formulas_on_two_triangles():
    """Two triangles sharing edge (0, 2), by hand: a right isosceles one (not obtuse: Voronoi
    shares) and one obtuse at vertex 3 (area/2 there, area/4 at the others)."""
    v = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0.3, 0.5, 0]])
    f = np.array([[0, 1, 2], [0, 2, 3]])
    lap = authors.laplacian(v, f).toarray()
    # triangle 0: right angle at 1 (cot 0, opposite edge (0, 2)), 45° at 0 and 2 (cot 1);
    # corner θ gets ½(area − ½·sin 2θ·R²) with area ½ and R² = ½.
    a45, a90 = 0.5 * (0.5 - 0.5 * 1.0 * 0.5), 0.5 * 0.5
    u, w = v[0] - v[3], v[2] - v[3]
    cos3 = u @ w / (np.linalg.norm(u) * np.linalg.norm(w))
    assert cos3 < 0
    area1 = 0.5 * abs(np.cross(v[2] - v[0], v[3] - v[0])[2])
    areas = np.array([a45 + area1 / 4, a90, a45 + area1 / 4, area1 / 2])
    assert np.allclose(authors.voronoi_areas(v, f), areas, rtol=1e-12)
    cot3 = abs(cos3 / (np.sqrt(1 - cos3**2) + 1e-10))
    assert lap[0, 2] == pytest.approx((0.0 + cot3) / (2 * np.sqrt(areas[0] * areas[2] + 1e-10)),
                                      rel=1e-9)
    assert lap[0, 1] == pytest.approx(1.0 / (2 * np.sqrt(areas[0] * areas[1] + 1e-10)), rel=1e-9)
    assert np.allclose(lap.sum(axis=1), 0, atol=1e-12) and np.allclose(lap, lap.T)
    topology = authors.laplacian(v, f, "topology").toarray()
    assert topology.tolist() == [[1, 1, 1, 1], [1, 1, 1, 0], [1, 1, 1, 1], [1, 0, 1, 1]]


def test_their_cotangent_sums_absolute_values():
    """|cot α| + |cot β|, not |cot α + cot β|: an edge between an obtuse and an acute corner."""
    v = np.array([[0.0, 0, 0], [2, 0, 0], [1, 2, 0], [1, -0.2, 0]])
    f = np.array([[0, 1, 2], [1, 0, 3]])
    cos = authors.corner_cosines(v, f)
    cot = np.abs(cos / (np.sqrt(1 - cos**2) + 1e-10))
    areas = authors.voronoi_areas(v, f)
    expected = (cot[0, 2] + cot[1, 2]) / (2 * np.sqrt(areas[0] * areas[1] + 1e-10))
    assert cos[1, 2] < 0                       # the corner opposite (0, 1) in face 1 is obtuse
    assert authors.laplacian(v, f)[0, 1] == pytest.approx(expected, rel=1e-12)


def test_clean_faces_follows_open3d():
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, 0.1], [2, 2, 2], [4, 4, 4]])
    faces = np.array([
        [0, 1, 2],      # kept
        [1, 2, 0],      # the same face rotated: dropped (remove_duplicated_triangles)
        [0, 2, 1],      # reversed copy: Open3D keeps it ... until the non-manifold step
        [0, 1, 3],      # a third and fourth face on edge (0, 1) with [0, 1, 2], [0, 2, 1]
        [1, 0, 4],      # the smallest on edge (0, 1)
        [2, 2, 3],      # uses a vertex twice: dropped
        [0, 5, 6],      # zero area (collinear): dropped by remove_non_manifold_edges
    ])
    kept, dropped = authors.clean_faces(v, faces)
    # edge (0,1) has [0,1,2], [0,2,1], [0,1,3], [1,0,4]: the two smallest go, areas 0.5, 0.5,
    # 0.5, 0.05 → [1,0,4] and then the first of the 0.5 ties, [0,1,2].
    assert kept.tolist() == [[0, 2, 1], [0, 1, 3]]
    assert dropped == 5


def test_bins_are_their_piecewise_constant_mirrored_weights():
    grain = 0.05 / 19
    right = np.array([-1.0, -0.05, -0.0264, -grain * 1.5, -grain * 0.5, -1e-12, 0.0, 0.3])
    # int(19 − (0 − clamp(λ', −0.05+1e−10, −1e−10))/grain): 0, 0, 8, 17, 18, 18, 18, 18
    masses = authors.bin_masses(np.concatenate([[-2.0], right]), np.arange(1.0, 9.0))
    expected = np.zeros(20)
    for area, index in zip(range(1, 9), [0, 0, 8, 17, 18, 18, 18, 18]):
        expected[index] += area
    assert masses.tolist() == expected.tolist()


def test_weighted_authors_score_is_their_binned_sum_and_is_clamped(tmp_path):
    a = fixture_spectrum(str(FIXTURE / "distorted" / "airplane_whiteNoise_4.ply"), "cotan")
    b = fixture_spectrum(str(FIXTURE / "reference" / "airplane.ply"), "cotan")
    plain = saucd_from_spectra(a, b)
    assert saucd_from_spectra(a, b, weights=np.ones(20)) == pytest.approx(plain, rel=1e-12)
    weights = np.linspace(0.0, 3.0, 20)
    masses = metrics.knot_masses(a, b)
    assert saucd_from_spectra(a, b, weights=weights) == pytest.approx(
        min(masses @ weights, 2.0), rel=1e-12)
    assert saucd_from_spectra(a, b, weights=np.full(20, 100.0)) == 2.0
    with pytest.raises(ValueError, match="cannot compare"):
        saucd_from_spectra(a, metrics.Spectrum(b.eigenvalues, b.amplitudes))


def test_registry_entries_use_the_authors_convention():
    test, reference = bunny(300), bunny(200)
    for name, operator in [("saucd_authors", "cotan"), ("saucd_topo_authors", "topology")]:
        assert metrics.get(name)(test, reference) == pytest.approx(
            saucd(test, reference, operator=operator, convention="authors"), rel=1e-12)
    assert metrics.get("saucd_weighted_authors")(test, reference) == pytest.approx(
        metrics.get("saucd_authors")(test, reference), rel=1e-12)
    assert metrics.get("saucd_authors").spectrum == ("cotan", "authors")
    assert metrics.get("saucd_authors")(test, reference) != pytest.approx(
        metrics.get("saucd")(test, reference), rel=1e-3)


def test_authors_checkpoint_weights(tmp_path):
    torch = pytest.importorskip("torch")
    values = np.linspace(-1.0, 1.0, 20)
    path = tmp_path / "model.pth"
    torch.save({"model": {"weight": torch.tensor(values)}, "epoch": 3}, path)
    assert np.allclose(metrics.load_weights(path), np.abs(values))
    bad = tmp_path / "other.pth"
    torch.save({"state": 1}, bad)
    with pytest.raises(metrics.WeightsError, match=r"\['model'\]\['weight'\]"):
        metrics.load_weights(bad)
    short = tmp_path / "short.pth"
    torch.save({"model": {"weight": torch.ones(5)}}, short)
    with pytest.raises(metrics.WeightsError, match="expected 20 weights"):
        metrics.load_weights(short)


def test_checkpoint_without_torch_is_a_clear_error(tmp_path, monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_torch(name, *args, **kwargs):
        if name == "torch":
            raise ImportError("no torch here")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_torch)
    with pytest.raises(metrics.WeightsError, match="needs torch"):
        metrics.load_weights(tmp_path / "model.pth")


def test_unknown_convention_is_rejected():
    with pytest.raises(ValueError, match="convention"):
        compute_spectrum(trimesh.creation.icosphere(subdivisions=1), convention="paper")
