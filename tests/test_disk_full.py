"""A full disk is one line naming the file, exit 2, nothing half-written, and a rerun resumes.

The outputs go to a real small filesystem: a tmpfs of a few hundred KB mounted for the test
(needs root, as on the project's machines and CI; ``mount -o remount,size=`` frees space).
"""
from __future__ import annotations

import hashlib
import os
import subprocess
from pathlib import Path

import pytest

from helpers.study_data import make_dataset
from shape_grading.cli import main as cli_main


@pytest.fixture
def small_disk(tmp_path):
    """A mounted 192 KB tmpfs (Path); unmounted afterwards."""
    mount = tmp_path / "small"
    mount.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=192k", "tmpfs", str(mount)], check=True)
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=True)


def _resize(mount: Path, size: str) -> None:
    subprocess.run(["mount", "-o", f"remount,size={size}", str(mount)], check=True)


def _fill(mount: Path) -> None:
    """Take all the free space of the filesystem."""
    fd = os.open(mount / "filler", os.O_WRONLY | os.O_CREAT)
    try:
        while os.write(fd, b"\0" * 4096):
            pass
    except OSError:
        pass
    finally:
        os.close(fd)


def _full_disk_line(argv, capsys, mount: Path) -> str:
    code = cli_main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    err = [line for line in err if "error:" in line]
    assert code == 2 and len(err) == 1, err
    assert "No space left on device" in err[0] and "rerun" in err[0], err[0]
    assert f"cannot write {mount}" in err[0], err[0]
    assert not [p for p in mount.rglob("*") if p.name.endswith(".tmp")]  # nothing half-written
    return err[0]


def _digests(folder: Path) -> dict:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*.ply"))}


@pytest.mark.slow
def test_build_on_a_full_disk_says_which_file_and_a_rerun_resumes(small_disk, capsys,
                                                                  quick_dataset):
    out = small_disk / "dataset"
    argv = ["build", "--profile", "quick", "--objects", "bone", "--out", str(out)]
    line = _full_disk_line(argv, capsys, small_disk)
    assert ".ply" in line or ".json" in line
    written = len(list(out.rglob("*.ply")))
    assert written >= 1                                   # the disk filled part-way through
    _resize(small_disk, "8m")
    assert cli_main(argv) == 0
    capsys.readouterr()
    quick = {k: v for k, v in _digests(quick_dataset).items() if "bone" in k}
    assert _digests(out) == quick                         # resumed, same bytes as a clean build


def test_measure_on_a_full_disk_is_one_line(small_disk, capsys, tmp_path):
    dataset = make_dataset(tmp_path / "dataset", objects=("bunny",))
    _fill(small_disk)
    out = small_disk / "measure" / "metrics.csv"
    line = _full_disk_line(["measure", "--dataset", str(dataset), "--metrics", "chamfer",
                            "--samples", "200", "--jobs", "1", "--out", str(out)],
                           capsys, small_disk)
    assert "metrics.csv" in line


def test_simulate_into_a_full_disk_names_the_database(small_disk, capsys, tmp_path):
    dataset = make_dataset(tmp_path / "dataset", objects=("bunny",))
    db = small_disk / "judgments.sqlite"
    _fill(small_disk)
    line = _full_disk_line(["simulate", "--dataset", str(dataset), "--db", str(db),
                            "--subjects", "2"], capsys, small_disk)
    assert str(db) in line
