import numpy as np
import pytest
import trimesh

from shape_grading.meshio import MeshError, load_mesh, save_ply, validate


def test_roundtrip_ply_is_exact(tmp_path):
    mesh = trimesh.creation.icosphere(subdivisions=2)
    path = tmp_path / "sphere.ply"
    save_ply(mesh, path)
    back = load_mesh(path)
    assert np.array_equal(back.vertices, mesh.vertices)
    assert np.array_equal(back.faces, mesh.faces)
    assert back.vertices.dtype == np.float64 and back.faces.dtype == np.int64


def test_merges_identical_vertices_and_drops_unused():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 0, 0], [5, 5, 5.0]])
    f = np.array([[0, 1, 2], [0, 3, 2]])
    m = validate(v, f)
    assert len(m.vertices) == 3
    assert m.faces.tolist() == [[0, 1, 2], [0, 1, 2]]


@pytest.mark.parametrize(
    "content, reason",
    [
        (b"", "cannot read|no faces|no triangle"),
        (b"this is not a mesh at all\n", "cannot read|no faces|no triangle"),
        (b"v 0 0 0\nv 1 0 0\nv 0 1 0\n", "no faces|no triangle|cannot read"),
        (b"v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n", "non-finite"),
    ],
)
def test_bad_files_name_file_and_reason(tmp_path, content, reason):
    path = tmp_path / "bad.obj"
    path.write_bytes(content)
    with pytest.raises(MeshError, match=reason) as info:
        load_mesh(path)
    assert "bad.obj" in str(info.value)


def test_missing_file(tmp_path):
    with pytest.raises(MeshError, match="not found"):
        load_mesh(tmp_path / "nope.ply")


def test_face_index_out_of_range():
    with pytest.raises(MeshError, match="out of range"):
        validate(np.zeros((3, 3)), np.array([[0, 1, 7]]), source="x.ply")
