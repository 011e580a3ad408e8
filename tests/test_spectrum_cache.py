"""Spectrum cache: keyed by content + operator + version, stores only (λ, F), atomic, self-healing."""
from __future__ import annotations

import zipfile

import numpy as np
import pytest
import trimesh

from metrics import SpectrumCache, saucd, saucd_from_spectra, spectrum
from metrics.spectrum_cache import CACHE_ENV, shared_cache, spectrum_key
from shape_grading.dataset.reader import Dataset
from shape_grading.meshio import load_mesh


@pytest.fixture(scope="module")
def mesh():
    return trimesh.creation.icosphere(subdivisions=2)


def entries(folder):
    """The spectrum entries (files) of a cache folder; solved blocks live in its blocks/."""
    return sorted(p.name for p in folder.iterdir() if p.is_file())


def test_miss_then_hit_on_disk_and_in_memory(tmp_path, mesh):
    cache = SpectrumCache(tmp_path)
    first = cache.get_or_compute(mesh, "cotan")
    again = cache.get_or_compute(mesh, "cotan")
    assert (cache.misses, cache.hits, cache.corrupt) == (1, 1, 0) and again is first
    (entry,) = entries(tmp_path)                       # no temporary files left behind
    assert len(entries(tmp_path / "blocks")) == 1      # the mesh's one block, solved
    assert entry == spectrum_key(mesh.vertices, mesh.faces, "cotan") + ".npz"
    fresh = SpectrumCache(tmp_path)                    # a new process would read the disk entry
    from_disk = fresh.get_or_compute(mesh, "cotan")
    assert (fresh.misses, fresh.hits) == (0, 1)
    assert np.array_equal(from_disk.eigenvalues, first.eigenvalues)
    assert np.array_equal(from_disk.amplitudes, first.amplitudes)


def test_entry_holds_only_eigenvalues_amplitudes_and_conditioning(tmp_path, mesh):
    computed = SpectrumCache(tmp_path).get_or_compute(mesh, "cotan")
    (entry,) = [p for p in tmp_path.iterdir() if p.is_file()]
    with np.load(entry) as stored:
        assert sorted(stored.files) == ["amplitudes", "eigenvalues", "faces_dropped",
                                        "min_face_area_ratio"]
        assert stored["eigenvalues"].shape == (len(mesh.vertices),)
        assert stored["faces_dropped"].shape == stored["min_face_area_ratio"].shape == ()
    assert SpectrumCache(tmp_path).get_or_compute(mesh, "cotan").conditioning == computed.conditioning
    assert entry.stat().st_size < 2 * len(mesh.vertices) * 8 + 2000   # npz headers of 4 arrays


def test_key_depends_on_content_and_operator(tmp_path, mesh):
    cache = SpectrumCache(tmp_path)
    cache.get_or_compute(mesh, "cotan")
    cache.get_or_compute(mesh, "topology")
    moved = trimesh.Trimesh(mesh.vertices + [0, 0, 1e-9], mesh.faces, process=False)
    cache.get_or_compute(moved, "cotan")
    flipped = trimesh.Trimesh(mesh.vertices, mesh.faces[:, ::-1], process=False)
    cache.get_or_compute(flipped, "cotan")
    assert cache.misses == 4 and cache.hits == 0 and len(entries(tmp_path)) == 4
    # The key is taken on float64 / int64 bytes, whatever the input dtype or container.
    assert spectrum_key(mesh.vertices, mesh.faces, "cotan") == spectrum_key(
        mesh.vertices.tolist(), mesh.faces.astype(np.int32), "cotan")


def corrupt_truncated(path):
    path.write_bytes(path.read_bytes()[:100])


def corrupt_garbage(path):
    path.write_bytes(b"not a zip file at all")


def corrupt_wrong_length(path):
    with np.load(path) as stored:
        eigenvalues, amplitudes = stored["eigenvalues"], stored["amplitudes"]
    with open(path, "wb") as stream:
        np.savez(stream, eigenvalues=eigenvalues[:-1], amplitudes=amplitudes[:-1])


def corrupt_bad_values(path):
    with np.load(path) as stored:
        eigenvalues, amplitudes = stored["eigenvalues"].copy(), stored["amplitudes"]
    eigenvalues[3] = np.nan
    with open(path, "wb") as stream:
        np.savez(stream, eigenvalues=eigenvalues, amplitudes=amplitudes)


def corrupt_missing_array(path):
    with open(path, "wb") as stream:
        np.savez(stream, eigenvalues=np.zeros(3))


@pytest.mark.parametrize("damage", [corrupt_truncated, corrupt_garbage, corrupt_wrong_length,
                                    corrupt_bad_values, corrupt_missing_array])
def test_corrupt_entry_is_recomputed_and_replaced(tmp_path, mesh, damage):
    good = SpectrumCache(tmp_path).get_or_compute(mesh, "cotan")
    (entry,) = [p for p in tmp_path.iterdir() if p.is_file()]
    damage(entry)
    cache = SpectrumCache(tmp_path)
    healed = cache.get_or_compute(mesh, "cotan")
    assert (cache.corrupt, cache.misses, cache.hits) == (1, 1, 0)
    assert np.array_equal(healed.eigenvalues, good.eigenvalues)
    with zipfile.ZipFile(entry) as archive:                       # the entry was rewritten
        assert archive.testzip() is None
    later = SpectrumCache(tmp_path)
    later.get_or_compute(mesh, "cotan")
    assert (later.hits, later.corrupt) == (1, 0) and entries(tmp_path) == [entry.name]


def test_location_from_argument_or_environment(tmp_path, monkeypatch, mesh):
    monkeypatch.delenv(CACHE_ENV, raising=False)
    assert shared_cache(None) is None                   # no folder configured: no disk cache
    spectrum(mesh)
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "from_env"))
    spectrum(mesh)
    assert len(entries(tmp_path / "from_env")) == 1
    spectrum(mesh, cache_dir=tmp_path / "from_arg")
    assert len(entries(tmp_path / "from_arg")) == 1
    assert shared_cache(tmp_path / "from_env") is shared_cache(None)


def test_reference_spectrum_is_computed_once(tmp_path, mesh):
    rng = np.random.default_rng(0)
    tests = [trimesh.Trimesh(mesh.vertices + rng.normal(0, 1e-3, mesh.vertices.shape), mesh.faces,
                             process=False) for _ in range(4)]
    for test in tests:
        saucd(test, mesh, cache_dir=tmp_path)
    cache = shared_cache(tmp_path)
    assert (cache.misses, cache.hits) == (5, 3)          # 4 tests + the reference once


@pytest.mark.slow
def test_quick_dataset_object_uses_one_reference_spectrum(quick_dataset, tmp_path):
    """All 28 meshes of one quick-dataset object against their reference, through the cache."""
    dataset = Dataset(quick_dataset)
    obj = dataset.objects[0]
    reference = dataset.reference(obj)
    meshes = [load_mesh(record.path) for record in dataset.meshes_of(obj)]
    assert len(meshes) == 28
    cache = SpectrumCache(tmp_path)
    scores = [saucd_from_spectra(cache.get_or_compute(m), cache.get_or_compute(reference))
              for m in meshes]
    assert np.isfinite(scores).all() and min(scores) >= 0 and max(scores) > 0
    distinct = {spectrum_key(m.vertices, m.faces, "cotan") for m in meshes + [reference]}
    assert cache.misses == len(distinct)              # every distinct mesh once, the reference once
    assert cache.hits == 2 * 28 - cache.misses and cache.corrupt == 0
