"""Image metrics of rendered views: ``render_ssim``, ``render_psnr`` and the view pairs as PNG.

Test and reference are drawn by the project's software rasterizer (:mod:`metrics.raster`) with
the *same* cameras, all derived from the reference: ``views`` orthographic cameras on the
reference's bounding sphere (centre = its bounding-box centre, radius = half its bounding-box
diagonal, D/2), looking at the centre from the directions of :func:`view_directions`, each image
spanning the sphere's diameter, so the whole reference is in every view and a test mesh is seen
where it is (parts outside the sphere's silhouette are cut off). One light, fixed to the camera
(the rasterizer's), flat two-sided Lambertian shading plus ambient, white background; grey
levels in [0, 1]. Everything is numpy in a fixed order: the images are the same to the bit on
every run and any thread count.

The renders of a mesh are kept for a few recent (mesh, reference, views, size), so the two
metrics of a pair render once, and the 28 test meshes of one reference render it once.
"""
from __future__ import annotations

from collections import OrderedDict
from pathlib import Path

import numpy as np

from .meshdata import mesh_arrays, mesh_digest
from .raster import camera_looking, render

DEFAULT_VIEWS = 12
DEFAULT_IMAGE_SIZE = 256
_GOLDEN_ANGLE = np.pi * (3.0 - np.sqrt(5.0))
# SSIM as Wang et al. 2004: an 11×11 Gaussian window of σ = 1.5 (truncated at 3.5 σ), population
# statistics, K1 = 0.01, K2 = 0.03, dynamic range 1.
_SSIM = {"data_range": 1.0, "gaussian_weights": True, "sigma": 1.5,
         "use_sample_covariance": False, "K1": 0.01, "K2": 0.03}


def view_directions(views: int = DEFAULT_VIEWS) -> np.ndarray:
    """``views`` unit vectors (from the centre toward each camera), spread evenly over the
    sphere: the Fibonacci (golden-angle) spiral about the up axis +Y, y_i = 1 − (2i + 1)/n,
    azimuth i · 137.5° from +X toward +Z. No direction is the up axis itself."""
    views = int(views)
    if views < 1:
        raise ValueError(f"views must be at least 1, got {views}")
    i = np.arange(views, dtype=np.float64)
    y = 1.0 - (2.0 * i + 1.0) / views
    ring = np.sqrt(1.0 - y * y)
    azimuth = i * _GOLDEN_ANGLE
    return np.stack([ring * np.cos(azimuth), y, ring * np.sin(azimuth)], axis=1)


def cameras(reference, views: int = DEFAULT_VIEWS) -> list[tuple]:
    """The cameras of :func:`view_directions` on the reference's bounding sphere (module doc)."""
    vertices, _ = mesh_arrays(reference)
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    centre, radius = (lo + hi) / 2, float(np.linalg.norm(hi - lo)) / 2
    if not radius > 0:
        raise ValueError("reference mesh has a zero-size bounding box (D = 0)")
    return [camera_looking(direction, centre, radius) for direction in view_directions(views)]


_RENDER_CACHE: OrderedDict = OrderedDict()
_CACHE_SIZE = 4


def render_views(mesh, reference, views: int = DEFAULT_VIEWS,
                 image_size: int = DEFAULT_IMAGE_SIZE) -> np.ndarray:
    """(views, size, size) grey images of ``mesh`` seen by the cameras of ``reference``."""
    image_size = int(image_size)
    if image_size < 8:
        raise ValueError(f"image_size must be at least 8 pixels, got {image_size}")
    key = (mesh_digest(mesh), mesh_digest(reference), int(views), image_size)
    if key in _RENDER_CACHE:
        _RENDER_CACHE.move_to_end(key)
        return _RENDER_CACHE[key]
    vertices, faces = mesh_arrays(mesh)
    images = np.stack([render(vertices, faces, image_size, camera)
                       for camera in cameras(reference, views)])
    images.flags.writeable = False
    _RENDER_CACHE[key] = images
    while len(_RENDER_CACHE) > _CACHE_SIZE:
        _RENDER_CACHE.popitem(last=False)
    return images


def _pair(test_mesh, reference_mesh, views, image_size):
    return (render_views(test_mesh, reference_mesh, views, image_size),
            render_views(reference_mesh, reference_mesh, views, image_size))


def ssim_per_view(test_images: np.ndarray, reference_images: np.ndarray) -> np.ndarray:
    """Mean SSIM (Wang et al. 2004, scikit-image) of each view pair, in [−1, 1]."""
    from skimage.metrics import structural_similarity

    return np.array([structural_similarity(t, r, **_SSIM)
                     for t, r in zip(test_images, reference_images)])


def psnr(test_images: np.ndarray, reference_images: np.ndarray) -> float:
    """10 · log10(1 / MSE) in dB, the MSE over every pixel of every view (peak 1); +inf when
    the images are identical."""
    mse = float(np.mean((np.asarray(test_images) - np.asarray(reference_images)) ** 2))
    return float("inf") if mse == 0 else float(10.0 * np.log10(1.0 / mse))


def render_ssim(test_mesh, reference_mesh, views=DEFAULT_VIEWS,
                image_size=DEFAULT_IMAGE_SIZE) -> float:
    """1 − the mean over views of the mean SSIM of the test and reference renders.

    Both meshes are drawn by the same cameras, all derived from the reference (module
    docstring); SSIM as Wang et al. 2004 (scikit-image, an 11×11 Gaussian window of σ = 1.5).

    Parameters
    ----------
    test_mesh, reference_mesh : trimesh.Trimesh
        The mesh to score and its reference, validated (``metrics.get(name)`` also takes paths
        and ``(vertices, faces)`` pairs).
    views : int
        Cameras on the reference's bounding sphere, spread evenly (12 in the pipeline).
    image_size : int
        Width and height of each grey image, in pixels.

    Returns
    -------
    float
        In [0, 2]; 0 = the same images.

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> reference = trimesh.creation.icosphere(subdivisions=2)
    >>> noise = np.random.default_rng(0).normal(0, 0.01, reference.vertices.shape)
    >>> test = trimesh.Trimesh(reference.vertices + noise, reference.faces)
    >>> from metrics.rendered import render_ssim
    >>> round(render_ssim(test, reference, views=4, image_size=64), 4)
    0.0551
    """
    return float(1.0 - np.mean(ssim_per_view(*_pair(test_mesh, reference_mesh, views,
                                                     image_size))))


def render_psnr(test_mesh, reference_mesh, views=DEFAULT_VIEWS,
                image_size=DEFAULT_IMAGE_SIZE) -> float:
    """PSNR of the test renders against the reference renders, all views pooled, in dB.

    ``10 · log10(1 / MSE)``, the MSE over every pixel of every view of ``render_ssim``'s
    images (grey levels in [0, 1], peak 1).

    Parameters
    ----------
    test_mesh, reference_mesh : trimesh.Trimesh
        The mesh to score and its reference, validated (``metrics.get(name)`` also takes paths
        and ``(vertices, faces)`` pairs).
    views : int
        Cameras on the reference's bounding sphere, spread evenly (12 in the pipeline).
    image_size : int
        Width and height of each grey image, in pixels.

    Returns
    -------
    float
        In dB, higher is better; ``inf`` when the images are identical.

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> reference = trimesh.creation.icosphere(subdivisions=2)
    >>> noise = np.random.default_rng(0).normal(0, 0.01, reference.vertices.shape)
    >>> test = trimesh.Trimesh(reference.vertices + noise, reference.faces)
    >>> from metrics.rendered import render_psnr
    >>> round(render_psnr(test, reference, views=4, image_size=64), 2)
    28.57
    >>> render_psnr(reference, reference, views=4, image_size=64)
    inf
    """
    return psnr(*_pair(test_mesh, reference_mesh, views, image_size))


def write_view_pairs(test_mesh, reference_mesh, folder, views=DEFAULT_VIEWS,
                     image_size=DEFAULT_IMAGE_SIZE) -> list[Path]:
    """Write ``view_NN.png`` per view (test on the left, reference on the right, a grey bar
    between) and ``views.json`` (each view's direction, SSIM and PSNR) into ``folder``; return
    the PNG paths. Meshes are paths, ``Trimesh`` or ``(V, F)`` pairs."""
    import json

    from matplotlib.image import imsave

    from meshinput import as_mesh

    test_mesh, reference_mesh = as_mesh(test_mesh, "test mesh"), as_mesh(reference_mesh,
                                                                          "reference mesh")
    test, reference = _pair(test_mesh, reference_mesh, views, image_size)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    gap = np.full((image_size, max(2, image_size // 64)), 0.5)
    paths, rows = [], []
    ssim = ssim_per_view(test, reference)
    for k, (direction, t, r) in enumerate(zip(view_directions(views), test, reference)):
        path = folder / f"view_{k:02d}.png"
        imsave(path, np.hstack([t, gap, r]), cmap="gray", vmin=0.0, vmax=1.0)
        paths.append(path)
        value = psnr(t, r)
        rows.append({"view": k, "png": path.name, "direction": [float(x) for x in direction],
                     "ssim": float(ssim[k]), "psnr": value if np.isfinite(value) else None})
    (folder / "views.json").write_text(json.dumps(
        {"left": "test", "right": "reference", "image_size": int(image_size), "views": rows},
        indent=1) + "\n")
    return paths
