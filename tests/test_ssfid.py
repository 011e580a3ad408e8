"""SSFID plumbing. These tests use RANDOMLY INITIALISED classifier weights (the published
Clsshapenet_128.pth is not shipped), so they check loading, voxelization and the Fréchet
distance, never the published SSFID values."""
import numpy as np
import pytest
import torch
import trimesh

import metrics
from metrics import ssfid, volume

SMALL = 32  # grid for the CNN tests (the real metric runs at 128³)


@pytest.fixture(scope="module")
def random_weights(tmp_path_factory):
    """A random state dict with the published file's shapes, saved as a .pth."""
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("ssfid") / "random_Clsshapenet_128.pth"
    torch.save(ssfid.build_classifier().state_dict(), path)
    return path


def test_ssfid_plumbing_random_weights_state_dict_shapes(random_weights):
    """Random weights: the layer names and shapes are those of the published classifier."""
    state = torch.load(random_weights, weights_only=True)
    assert state["conv_1.weight"].shape == (32, 1, 4, 4, 4)
    assert state["conv_2.weight"].shape == (64, 32, 4, 4, 4)
    assert state["conv_5.weight"].shape == (512, 256, 4, 4, 4)
    assert state["linear1.weight"].shape == (24, 512)
    model = ssfid.load_classifier(random_weights)
    logits = model(torch.zeros(1, 1, SMALL, SMALL, SMALL))
    assert logits.shape == (1, 24)
    # second-block features: 64 channels at 1/4 of the input resolution
    assert model.features(torch.zeros(1, 1, 64, 64, 64)).shape == (1, 64, 16, 16, 16)


def test_ssfid_plumbing_random_weights_identity_and_symmetry(random_weights):
    """Random weights: FD(x, x) = 0 and FD(a, b) = FD(b, a) > 0."""
    a = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    b = trimesh.creation.box(extents=[1.6, 1.2, 0.8])
    same = metrics.get("ssfid")(a, a.copy(), weights=random_weights, resolution=SMALL)
    ab = metrics.get("ssfid")(a, b, weights=random_weights, resolution=SMALL)
    ba = metrics.get("ssfid")(b, a, weights=random_weights, resolution=SMALL)
    assert abs(same) < 1e-6 * ab
    assert ab > 0
    assert ab == pytest.approx(ba, rel=1e-6)


def test_ssfid_plumbing_random_weights_env_variable(random_weights, monkeypatch):
    """Random weights given through SHAPE_GRADING_SSFID_WEIGHTS reach the same model."""
    a = trimesh.creation.icosphere(subdivisions=2)
    b = trimesh.creation.box(extents=[1.0, 1.0, 1.0])
    direct = ssfid.ssfid(a, b, weights=random_weights, resolution=SMALL)
    monkeypatch.setenv(ssfid.WEIGHTS_ENV, str(random_weights))
    assert ssfid.ssfid(a, b, resolution=SMALL) == direct


def test_ssfid_plumbing_random_weights_voxelization_fills_box():
    """The classifier input: a box on the cubic grid fills exactly the voxels of its extent."""
    box = trimesh.creation.box(bounds=[[0, 0, 0], [1.0, 0.47, 0.22]])
    grid = volume.union_grid([box], 16, cubic=True)
    solid = volume.solid_voxels(box, grid)
    # cells of 1/16 along x; the box is centred: its y faces fall at 4.24 and 11.76 cells,
    # its z faces at 6.24 and 9.76 cells, so it fills cells 4..11 in y and 6..9 in z
    expected = np.zeros((16, 16, 16), dtype=bool)
    expected[:, 4:12, 6:10] = True
    assert np.array_equal(solid, expected)


def test_frechet_distance_of_known_gaussians():
    """FD between N(μ1, diag(s1)) and N(μ2, diag(s2)) = ‖μ1−μ2‖² + Σ(√s1 − √s2)²."""
    mu1, mu2 = np.array([0.0, 1.0, 2.0]), np.array([1.0, 1.0, 0.0])
    s1, s2 = np.array([1.0, 4.0, 9.0]), np.array([4.0, 1.0, 1.0])
    expected = np.sum((mu1 - mu2) ** 2) + np.sum((np.sqrt(s1) - np.sqrt(s2)) ** 2)
    assert ssfid.frechet_distance(mu1, np.diag(s1), mu2, np.diag(s2)) == pytest.approx(expected)


def test_ssfid_without_weights_is_unavailable(monkeypatch):
    monkeypatch.delenv(ssfid.WEIGHTS_ENV, raising=False)
    mesh = trimesh.creation.icosphere(subdivisions=1)
    with pytest.raises(metrics.MetricUnavailable, match="--ssfid-weights"):
        metrics.get("ssfid")(mesh, mesh)


def test_ssfid_missing_weights_file_is_unavailable(tmp_path):
    mesh = trimesh.creation.icosphere(subdivisions=1)
    with pytest.raises(metrics.MetricUnavailable, match="not found"):
        metrics.get("ssfid")(mesh, mesh, weights=tmp_path / "nope.pth")


def test_ssfid_wrong_weights_file_names_the_file(tmp_path):
    bad = tmp_path / "other.pth"
    torch.save({"conv_1.weight": torch.zeros(3)}, bad)
    mesh = trimesh.creation.icosphere(subdivisions=1)
    with pytest.raises(ValueError, match="other.pth"):
        metrics.get("ssfid")(mesh, mesh, weights=bad)
