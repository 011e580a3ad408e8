"""Single-shape FID (SSFID) of Wu & Zheng 2022, "Learning to Generate 3D Shapes from a Single
Example" (SIGGRAPH Asia 2022), with their 3D voxel classifier pretrained on ShapeNet at 128³.

Optional: needs ``torch`` (``pip install '.[ssfid]'``) and the published weights file
``Clsshapenet_128.pth``, which is not shipped; pass ``weights=PATH`` or set
``SHAPE_GRADING_SSFID_WEIGHTS``. Without either, :func:`ssfid` raises :class:`MetricUnavailable`.

Protocol (as in their evaluation): both solids are voxelized on one grid (here the cubic
``resolution``³ grid over the union of both bounding boxes, see :mod:`metrics.volume`), run
through the classifier up to its second block, and every spatial position of that block's output
(32³ positions × 64 channels at 128³) is one feature vector. SSFID is the Fréchet distance between
the Gaussians fitted to the two sets of feature vectors:
``‖μ₁−μ₂‖² + Tr(Σ₁ + Σ₂ − 2(Σ₁Σ₂)^½)`` (unitless; lower is better).
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import scipy.linalg

from .errors import MetricUnavailable
from .volume import DEFAULT_RESOLUTION, solid_voxels, union_grid

WEIGHTS_ENV = "SHAPE_GRADING_SSFID_WEIGHTS"
WEIGHTS_FILE = "Clsshapenet_128.pth"
FEATURE_BLOCK = 2  # features of the second conv block feed the FID, as in the SSFID paper
_HOW = (f"ssfid needs the pretrained classifier weights {WEIGHTS_FILE} (Wu & Zheng 2022, "
        f"SingleShapeGen): pass --ssfid-weights PATH or set {WEIGHTS_ENV}")
_MODELS: dict = {}


def _torch():
    try:
        import torch
    except ImportError:
        raise MetricUnavailable("ssfid needs torch: pip install 'shape-grading[ssfid]'") from None
    return torch


def build_classifier(ef_dim: int = 32, z_dim: int = 512, classes: int = 24):
    """The 128³ voxel classifier: five stride-2 4³ convolutions (32, 64, 128, 256, 512 channels),
    instance norm (no affine parameters) and leaky ReLU (slope 0.01) after the first four, global
    average pooling, then one linear layer to 24 ShapeNet classes. Parameter names match the
    published state dict (``conv_1`` … ``conv_5``, ``linear1``)."""
    torch = _torch()
    nn = torch.nn

    class VoxelClassifier(nn.Module):
        def __init__(self):
            super().__init__()
            widths = [1, ef_dim, ef_dim * 2, ef_dim * 4, ef_dim * 8, z_dim]
            for i in range(1, 6):
                setattr(self, f"conv_{i}", nn.Conv3d(widths[i - 1], widths[i], 4, 2, 1))
            for i in range(1, 5):
                setattr(self, f"bn_{i}", nn.InstanceNorm3d(widths[i]))
            self.linear1 = nn.Linear(z_dim, classes)

        def block(self, x, i):
            x = getattr(self, f"bn_{i}")(getattr(self, f"conv_{i}")(x))
            return nn.functional.leaky_relu(x, 0.01)

        def features(self, x, depth: int = FEATURE_BLOCK):
            """Output of the first ``depth`` blocks, shape (batch, channels, d, h, w)."""
            for i in range(1, depth + 1):
                x = self.block(x, i)
            return x

        def forward(self, x):
            z = self.conv_5(self.features(x, 4)).mean(dim=(2, 3, 4))
            return self.linear1(nn.functional.leaky_relu(z, 0.01))

    return VoxelClassifier()


def resolve_weights(weights=None) -> Path:
    """The weights path from the argument or ``SHAPE_GRADING_SSFID_WEIGHTS``, else unavailable."""
    path = weights if weights is not None else os.environ.get(WEIGHTS_ENV)
    if not path:
        raise MetricUnavailable(_HOW)
    path = Path(path)
    if not path.is_file():
        raise MetricUnavailable(f"{path}: ssfid weights file not found ({_HOW})")
    return path


def load_classifier(weights=None):
    """The classifier with the state dict from ``weights`` (loaded once per process and file)."""
    path = resolve_weights(weights)
    torch = _torch()
    key = (str(path.resolve()), path.stat().st_mtime_ns)
    if key not in _MODELS:
        model = build_classifier()
        try:
            state = torch.load(path, map_location="cpu", weights_only=True)
            model.load_state_dict(state)
        except Exception as exc:
            raise ValueError(f"{path}: not a {WEIGHTS_FILE} classifier state dict ({exc})") from None
        _MODELS[key] = model.eval()
    return _MODELS[key]


def feature_statistics(voxels: np.ndarray, model) -> tuple[np.ndarray, np.ndarray]:
    """Mean (C,) and covariance (C, C) over the spatial feature vectors of one voxel grid."""
    torch = _torch()
    with torch.no_grad():
        x = torch.from_numpy(np.ascontiguousarray(voxels, dtype=np.float32))[None, None]
        act = model.features(x)[0]
    act = act.reshape(act.shape[0], -1).double().numpy().T  # (positions, channels)
    return act.mean(axis=0), np.cov(act, rowvar=False)


def frechet_distance(mu1, sigma1, mu2, sigma2, eps: float = 1e-6) -> float:
    """‖μ₁−μ₂‖² + Tr(Σ₁ + Σ₂ − 2(Σ₁Σ₂)^½) between two Gaussians (scipy.linalg.sqrtm)."""
    diff = np.asarray(mu1) - np.asarray(mu2)
    covmean = scipy.linalg.sqrtm(sigma1 @ sigma2)
    if not np.isfinite(covmean).all():  # near-singular product: regularize both covariances
        offset = np.eye(len(sigma1)) * eps
        covmean = scipy.linalg.sqrtm((sigma1 + offset) @ (sigma2 + offset))
    covmean = np.real(covmean)
    return float(diff @ diff + np.trace(sigma1) + np.trace(sigma2) - 2 * np.trace(covmean))


def ssfid(test_mesh, reference_mesh, weights=None, resolution: int = DEFAULT_RESOLUTION) -> float:
    """Single-shape FID between the two solids on one cubic ``resolution``³ grid.

    The Fréchet distance between Gaussians fitted to the layer-2 features of Wu & Zheng's 3D
    ShapeNet classifier (2022) on each solid's voxels (docs/metrics.md, ``ssfid``). The weights
    file is the user's to supply; nothing is downloaded.

    Parameters
    ----------
    test_mesh, reference_mesh : trimesh.Trimesh
        The mesh to score and its reference, validated (``metrics.get(name)`` also takes paths
        and ``(vertices, faces)`` pairs).
    weights : str or path, optional
        The classifier's weights ``Clsshapenet_128.pth``; default: the environment variable
        ``SHAPE_GRADING_SSFID_WEIGHTS``.
    resolution : int
        Voxels per axis (128 as published).

    Returns
    -------
    float
        ≥ 0, unitless.

    Raises
    ------
    metrics.MetricUnavailable
        No weights file given or found (the metric is then reported as unavailable, never
        guessed).

    Examples
    --------
    >>> import trimesh
    >>> from metrics.ssfid import ssfid
    >>> sphere = trimesh.creation.icosphere(subdivisions=2)
    >>> ssfid(sphere, sphere, weights="no/such/Clsshapenet_128.pth")
    Traceback (most recent call last):
    ...
    metrics.errors.MetricUnavailable: no/such/Clsshapenet_128.pth: ssfid weights file not found ...
    """
    model = load_classifier(weights)
    grid = union_grid([test_mesh, reference_mesh], resolution, cubic=True)
    mu1, s1 = feature_statistics(solid_voxels(test_mesh, grid), model)
    mu2, s2 = feature_statistics(solid_voxels(reference_mesh, grid), model)
    return frechet_distance(mu1, s1, mu2, s2)
