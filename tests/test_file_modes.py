"""Outputs are shareable: every file the pipeline writes gets 0666 & ~umask, as open() would."""
from __future__ import annotations

import os

from installed_wheel import UMASK, file_modes
from metrics.spectrum_cache import SpectrumCache
from shape_grading.fileio import write_text


def test_a_whole_run_writes_0644_files_under_umask_022(installed_quick_run):
    """The installed wheel's ``run --profile quick`` (build, measure with every default metric
    and its spectrum cache, simulated judgments, scores, weights, report), run with umask 022;
    the modes as they were when it ended."""
    assert installed_quick_run.log["returncode"] == 0, installed_quick_run.log["stderr"]
    assert UMASK == 0o022
    modes = installed_quick_run.log["modes"]
    for must in ("dataset/dataset.json", "dataset/reference/bone.ply",
                 "dataset/distorted/bone_whiteNoise_4.ply", "measure/metrics.csv",
                 "measure/metrics.parquet", "measure/knot_masses.csv",
                 "simulated/judgments.sqlite", "human/human_scores.csv",
                 "weights/weights.json", "run-state.json", "report/index.html",
                 "report/tables/srocc.csv", "report/figures/contact_bone.png",
                 "report/figures/average_srocc.png"):
        assert must in modes, must
    assert any(name.startswith("dataset/cache/spectra/") for name in modes)  # spectrum cache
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
    modes = file_modes(tmp_path)
    assert modes.pop("a.txt") == 0o640
    # the one spectrum entry and the one solved block, no temporary file left
    assert sorted(name.count("/") for name in modes) == [1, 2]
    for entry, mode in modes.items():
        assert entry.startswith("cache/") and entry.endswith(".npz") and mode == 0o640
