"""Outputs are shareable: every file the pipeline writes gets 0666 & ~umask, as open() would."""
from __future__ import annotations

import os
import stat

import pytest

from metrics.spectrum_cache import SpectrumCache
from shape_grading.dataset.build import build_dataset
from shape_grading.fileio import write_text
from shape_grading.benchmark.measure import measure
from shape_grading.benchmark.report import report
from shape_grading.study.scores import scores
from shape_grading.study.simulate import simulate


@pytest.fixture
def umask_022():
    previous = os.umask(0o022)
    try:
        yield
    finally:
        os.umask(previous)


def _modes(root) -> dict[str, int]:
    """Relative path → permission bits of every file under ``root``."""
    return {str(p.relative_to(root)): stat.S_IMODE(p.stat().st_mode)
            for p in root.rglob("*") if p.is_file()}


def test_a_real_build_measure_and_report_write_0644_files(tmp_path, umask_022):
    dataset = build_dataset(tmp_path / "dataset", profile="quick", objects=["bone"],
                            progress=False)
    csv = measure(dataset, metrics="chamfer,saucd", jobs=1, samples=500, progress=False)
    simulate(dataset, tmp_path / "sim.sqlite", 2, seed=1)
    scores_csv = tmp_path / "human" / "human_scores.csv"
    scores(tmp_path / "sim.sqlite", out=scores_csv.parent, dataset=dataset, bootstrap=0)
    index = report(dataset, tmp_path / "report", csv, scores_csv, n_boot=0, progress=False)
    modes = _modes(tmp_path)
    for must in ("dataset/dataset.json", "dataset/reference/bone.ply",
                 "dataset/distorted/bone_whiteNoise_4.ply", "dataset/measure/metrics.csv",
                 "dataset/measure/metrics.parquet", "human/human_scores.csv",
                 "report/index.html", "report/tables/srocc.csv",
                 "report/figures/contact_bone.png", "report/figures/average_srocc.png"):
        assert must in modes, must
    assert any(name.startswith("dataset/cache/spectra/") for name in modes)  # spectrum cache
    assert index.is_file()
    wrong = {name: oct(mode) for name, mode in modes.items() if mode != 0o644}
    assert not wrong


def test_the_atomic_writer_and_the_spectrum_cache_follow_the_umask(tmp_path, tiny_mesh):
    previous = os.umask(0o027)
    try:
        write_text(tmp_path / "a.txt", "x")
        cache = SpectrumCache(tmp_path / "cache")
        cache.get_or_compute(tiny_mesh)
    finally:
        os.umask(previous)
    modes = _modes(tmp_path)
    assert modes.pop("a.txt") == 0o640
    # the one spectrum entry and the one solved block, no temporary file left
    assert sorted(name.count("/") for name in modes) == [1, 2]
    for entry, mode in modes.items():
        assert entry.startswith("cache/") and entry.endswith(".npz") and mode == 0o640
