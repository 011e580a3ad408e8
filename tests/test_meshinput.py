"""The one mesh input (meshinput): every registry metric takes a path, a Trimesh or a
(vertices, faces) pair with the same value; bad input gets one clear MeshError."""
import numpy as np
import pytest
import trimesh

import distortions
import meshinput
import metrics
from shape_grading.meshio import MeshError


@pytest.fixture(scope="module")
def ssfid_random_weights(tmp_path_factory):
    """Randomly initialised SSFID classifier weights (the published file is not shipped)."""
    torch = pytest.importorskip("torch")
    from metrics import ssfid

    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("ssfid") / "random.pth"
    torch.save(ssfid.build_classifier().state_dict(), path)
    return path


@pytest.mark.parametrize("name", list(metrics.METRICS))
def test_every_registry_metric_takes_all_three_forms(name, sphere_pair, ssfid_random_weights):
    options = {"samples": 2000} if "samples" in metrics.get(name).options else {}
    if name == "ssfid":
        options = {"weights": ssfid_random_weights, "resolution": 32}
    pair = sphere_pair
    values = {form: metrics.get(name)(pair["test"][form], pair["reference"][form], **options)
              for form in ("path", "trimesh", "arrays")}
    assert np.isfinite(values["path"])
    assert values["trimesh"] == values["path"] and values["arrays"] == values["path"]


def test_texture_seams_do_not_split_the_surface():
    """Duplicated vertex positions (a seam) are merged, so SAUCD sees one piece."""
    mesh = trimesh.creation.icosphere(subdivisions=2)
    faces = mesh.faces.copy()
    seam = np.vstack([mesh.vertices, mesh.vertices[faces[:40].ravel()]])
    faces[:40] = len(mesh.vertices) + np.arange(120).reshape(40, 3)
    split = trimesh.Trimesh(seam, faces, process=False)
    assert len(meshinput.as_mesh(split).vertices) == len(mesh.vertices)
    assert metrics.get("saucd")(split, mesh) == pytest.approx(0.0, abs=1e-9)


def _scene():
    return trimesh.Scene([trimesh.creation.box(), trimesh.creation.icosphere()])


@pytest.mark.parametrize("bad, reason", [
    (trimesh.PointCloud(np.random.default_rng(0).random((10, 3))), "point cloud of 10 points"),
    (_scene(), "Scene of 2 geometries"),
    ((np.zeros((0, 3)), np.zeros((0, 3), dtype=int)), "no faces"),
    (([[0, 0, 0], [np.nan, 0, 0], [0, 1, 0]], [[0, 1, 2]]), "non-finite"),
    (([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 7]]), "face index out of range"),
    ("no/such/file.obj", "file.obj: file not found"),
    (42, "expected a file path, a trimesh.Trimesh or a \\(vertices, faces\\) pair, got int"),
])
def test_bad_input_is_one_clear_error(bad, reason, tiny_mesh):
    with pytest.raises(meshinput.MeshError, match=reason) as info:
        metrics.get("chamfer")(bad, tiny_mesh)
    assert isinstance(info.value, ValueError) and "\n" not in str(info.value)
    with pytest.raises(meshinput.MeshError, match=reason):
        distortions.apply(bad, "whiteNoise", 1, 0, {"sigma": 0.1})


def test_a_scene_of_one_mesh_is_that_mesh(tiny_mesh):
    scene = trimesh.Scene([tiny_mesh])
    assert np.array_equal(meshinput.as_mesh(scene).vertices, tiny_mesh.vertices)


def test_point_cloud_file_and_nan_file_name_the_file(tmp_path):
    cloud = tmp_path / "cloud.ply"
    trimesh.PointCloud(np.random.default_rng(1).random((5, 3))).export(cloud)
    with pytest.raises(meshinput.MeshError, match="cloud.ply: mesh has no faces \\(a point cloud"):
        metrics.get("saucd")(str(cloud), str(cloud))
    nan = tmp_path / "nan.obj"
    nan.write_text("v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(meshinput.MeshError, match="nan.obj: 1 vertices have non-finite"):
        distortions.apply(nan, "smoothness", 1, 0, {"iterations": 1, "lambda": 0.5, "mu": -0.53})


def test_project_mesh_error_is_both_kinds():
    assert issubclass(MeshError, meshinput.MeshError)
    from shape_grading.errors import ShapeGradingError
    assert issubclass(MeshError, ShapeGradingError)


def test_saucd_entries_take_max_vertices(tiny_mesh):
    """The too-large message tells users to pass max_vertices=...; the registry accepts it."""
    with pytest.raises(metrics.MeshTooLarge, match="max_vertices=") as info:
        metrics.get("saucd")(tiny_mesh, tiny_mesh, max_vertices=100)
    assert "162 vertices" in str(info.value)
    for name in ("saucd", "saucd_topo", "saucd_weighted"):
        assert metrics.get(name)(tiny_mesh, tiny_mesh, max_vertices=200) == pytest.approx(0, abs=1e-9)
