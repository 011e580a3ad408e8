"""Shared fixtures: the quick dataset (built once per session / xdist worker) and small meshes."""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest
import trimesh

from shape_grading.dataset.build import build_dataset, prepare_reference
from shape_grading.dataset.manifest import resolve


@pytest.fixture(scope="session")
def quick_dataset(tmp_path_factory) -> Path:
    """Folder of ``shape-grading build --profile quick`` (2 objects × 28 meshes, ~800 faces)."""
    return build_dataset(tmp_path_factory.mktemp("quick_dataset"), profile="quick", progress=False)


@pytest.fixture(scope="session")
def quick_recipe():
    """The resolved quick profile of the repository's manifest."""
    return resolve(profile="quick")


@pytest.fixture(scope="session")
def quick_references(quick_recipe) -> dict[str, trimesh.Trimesh]:
    """The quick profile's reference meshes, prepared in memory (name → mesh)."""
    return {spec.name: prepare_reference(spec)[0] for spec in quick_recipe.objects}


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


def load_benchmark(name: str):
    """The module ``benchmarks/{name}.py`` (benchmarks are scripts, not a package)."""
    path = Path(__file__).resolve().parent.parent / "benchmarks" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module
