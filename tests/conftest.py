"""Shared fixtures: the quick dataset and the installed wheel's quick run (each made once per
session, shared by the xdist workers), small meshes, counted process pools; and the order the
tests start in (installed run, then ``slow``). Shared helpers that are not fixtures live in
``tests/helpers/``."""
from __future__ import annotations

import fcntl
import os
from pathlib import Path
from typing import Callable

import pytest
import trimesh

from helpers.pools import CountingPool
from shape_grading.dataset.build import build_dataset, prepare_reference
from shape_grading.dataset.manifest import resolve


@pytest.hookimpl(tryfirst=True)   # before ``-m`` deselects, so that it sees the added marks
def pytest_collection_modifyitems(items):
    """The order the tests start in: the tests of the session's installed run first (one xdist
    group: one worker, no waiting on the other's lock; make test passes ``--dist loadgroup``),
    then the tests marked ``slow``, then the rest, each in collection order, so that no long test
    starts near the end while the other worker idles. A test of the installed run is marked
    ``slow`` too (it needs the wheel built, installed and run)."""
    def installed(item) -> bool:
        return "installed_quick_run" in getattr(item, "fixturenames", ())

    for item in filter(installed, items):
        item.add_marker(pytest.mark.xdist_group("installed_quick_run"))
        item.add_marker(pytest.mark.slow)
    items.sort(key=lambda item: 0 if installed(item)
               else 1 if item.get_closest_marker("slow") else 2)


def shared_once(tmp_path_factory, name: str, make: Callable[[Path], object]) -> Path:
    """Folder ``name`` made once per test session by ``make(folder)`` and shared by every xdist
    worker: the first worker to ask makes it under an exclusive file lock, the others wait for it
    and reuse it. ``make`` must leave the folder complete or raise (a later worker then retries)."""
    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent  # the session's folder, shared by the workers' own basetemps
    folder, done = base / name, base / f"{name}.done"
    with open(base / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not done.exists():
            make(folder)
            done.touch()
    return folder


@pytest.fixture(scope="session")
def quick_dataset(tmp_path_factory) -> Path:
    """Folder of ``shape-grading build --profile quick`` (2 objects × 28 meshes, ~800 faces),
    built once per session in one process; tests read it (and may add to its spectrum cache),
    never change it."""
    return shared_once(tmp_path_factory, "quick_dataset",
                       lambda folder: build_dataset(folder, profile="quick", jobs=1,
                                                    progress=False))


@pytest.fixture(scope="session")
def installed_quick_run(tmp_path_factory):
    """The wheel installed into a fresh environment and its ``run --profile quick`` from another
    folder, made once per session (installed_wheel.py); tests read it, never change it."""
    import installed_wheel

    return installed_wheel.Installed(
        shared_once(tmp_path_factory, "installed_quick_run", installed_wheel.make))


@pytest.fixture(scope="session")
def quick_recipe():
    """The resolved quick profile of the repository's manifest."""
    return resolve(profile="quick")


@pytest.fixture(scope="session")
def quick_references(quick_recipe) -> dict[str, trimesh.Trimesh]:
    """The quick profile's reference meshes, prepared in memory (name → mesh)."""
    return {spec.name: prepare_reference(spec)[0] for spec in quick_recipe.objects}


@pytest.fixture
def counted_pools(monkeypatch) -> list[CountingPool]:
    """Every process pool ``shape_grading.executors`` starts, as a :class:`CountingPool`
    (appended to the returned list): which steps start pools, and what runs on each."""
    from shape_grading import executors

    made: list[CountingPool] = []

    def start(**kwargs):
        made.append(CountingPool(**kwargs))
        return made[-1]

    monkeypatch.setattr(executors, "ProcessPoolExecutor", start)
    return made


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> tuple[Path, Path]:
    """(dataset folder, measure table) of the report tests' tiny synthetic dataset
    (``helpers.tiny_report``), made once per module."""
    import numpy as np

    from helpers.tiny_report import tiny_dataset, tiny_measure

    root = tmp_path_factory.mktemp("tiny")
    return tiny_dataset(root / "dataset"), tiny_measure(root, np.random.default_rng(1))


@pytest.fixture
def tiny_mesh() -> trimesh.Trimesh:
    """A closed icosphere of radius 1 (162 vertices, 320 faces)."""
    return trimesh.creation.icosphere(subdivisions=2)


@pytest.fixture(scope="session")
def sphere_pair(tmp_path_factory) -> dict:
    """A perturbed icosphere ("test") and the icosphere ("reference"), 162 vertices each: for
    each, ``{"path": str of its binary PLY, "trimesh": Trimesh, "arrays": (V, F) lists}``."""
    import numpy as np

    from shape_grading.meshio import save_ply

    folder = tmp_path_factory.mktemp("sphere_pair")
    reference = trimesh.creation.icosphere(subdivisions=2)
    rng = np.random.default_rng(3)
    test = trimesh.Trimesh(reference.vertices + rng.normal(0, 0.02, reference.vertices.shape),
                           reference.faces, process=False)
    forms = {}
    for label, mesh in (("test", test), ("reference", reference)):
        path = folder / f"{label}.ply"
        save_ply(mesh, path)
        forms[label] = {"path": str(path), "trimesh": mesh,
                        "arrays": (mesh.vertices.tolist(), mesh.faces.tolist())}
    return forms


@pytest.fixture
def clean_registry():
    """The metric registry and the plugin loads as they were before the test (a test may
    register metrics and load plugins)."""
    import metrics
    from metrics import plugins

    saved, loaded = dict(metrics.METRICS), dict(plugins._LOADED)
    yield metrics
    metrics.METRICS.clear()
    metrics.METRICS.update(saved)
    plugins._LOADED.clear()
    plugins._LOADED.update(loaded)
