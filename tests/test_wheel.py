"""The built wheel is complete: installed (not editable) into a fresh virtual environment outside
the checkout, ``shape-grading run --profile quick`` works from another folder, reading the default
manifest and the study's static files from the installed package (see installed_wheel.py: the
session's one installation and run, whose outputs test_run.py checks too)."""
from __future__ import annotations

import hashlib
import json
import zipfile
from pathlib import Path

import pytest

from installed_wheel import ROOT, RUN, clean_env, run


def test_the_wheel_carries_the_default_manifest_and_the_study_page(installed_quick_run):
    wheel = installed_quick_run.wheel
    names = set(zipfile.ZipFile(wheel).namelist())
    manifest = "shape_grading/dataset/data_manifest.yaml"
    assert manifest in names
    assert {f"shape_grading/study/static/{f}" for f in
            ("index.html", "study.js", "viewer.js", "study.css")} <= names
    # the top-level data_manifest.yaml users edit is the packaged one (a link to it)
    top = ROOT / "data_manifest.yaml"
    assert top.resolve() == (ROOT / manifest).resolve()
    assert zipfile.ZipFile(wheel).read(manifest) == top.read_bytes()


@pytest.mark.slow
def test_the_installed_wheel_runs_the_quick_profile_from_another_folder(installed_quick_run):
    env, venv, python = clean_env(), installed_quick_run.venv, installed_quick_run.python
    elsewhere, log = installed_quick_run.elsewhere, installed_quick_run.log
    print(", ".join(f"{step} {seconds:.0f} s" for step, seconds in log["seconds"].items()))
    assert log["linked_distributions"] > 10 and "No broken requirements" in log["pip_check"]
    where = run([python, "-c", "import shape_grading, shape_grading.dataset.manifest as m;"
                 "print(shape_grading.__file__); print(m.default_manifest_path())"],
                elsewhere, env, 120).split()
    assert all(Path(p).is_relative_to(venv) for p in where), where
    assert not any(Path(p).is_relative_to(ROOT) for p in where), where
    assert log["returncode"] == 0, f"{RUN}: exit {log['returncode']}\n{log['stderr']}"
    q = installed_quick_run.out
    assert (q / "report" / "index.html").is_file(), log["stdout"]
    assert (q / "measure" / "metrics.csv").is_file()
    info = json.loads((q / "dataset" / "dataset.json").read_text())
    packaged = hashlib.sha256((ROOT / "data_manifest.yaml").read_bytes()).hexdigest()
    assert info["manifest"]["sha256"] == packaged
    # the study page is served from the installed package
    static = run([python, "-c",
                  "from shape_grading.study.server.app import STATIC; print(STATIC)"],
                 elsewhere, env, 120).strip()
    assert Path(static).is_relative_to(venv) and (Path(static) / "study.js").is_file()
