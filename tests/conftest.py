"""Shared fixtures: the quick dataset (built once per session / xdist worker) and small meshes."""
from __future__ import annotations

from pathlib import Path

import pytest
import trimesh

from shape_grading.build import build_dataset, prepare_reference
from shape_grading.manifest import resolve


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
