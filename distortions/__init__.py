"""Distortions of the Shape Grading dataset (docs/distortions.md): mesh in, mesh out.

``apply(mesh, kind, level, seed, params)`` makes one distorted mesh. The numbers of each level
(seed Table 1) live in ``data_manifest.yaml``, not here: ``params`` is required and holds exactly
the names listed in ``PARAMETERS[kind]``. Magnitudes are relative to the mesh scale ``A``
(``mesh_scale``, docs/compare.md (Mesh input)) of the input mesh. All randomness comes from
``numpy.random.default_rng(seed)``, so the same mesh, parameters and seed give the same bytes.

A result that equals its input (``lowerResolution`` on a mesh already at or below the target)
carries ``result.metadata["noop"] = True``.
"""
from __future__ import annotations

from typing import Any, Mapping, NamedTuple

import numpy as np
import trimesh

from meshinput import as_mesh

from .common import mesh_scale
from .noise import impulse, white_noise
from .outliers import outlying_spheres
from .resample import decimate, poisson_reconstruction
from .scaling import unproportional_scaling
from .smoothing import taubin

KINDS = (
    "impulse",
    "lowerResolution",
    "outlyingReconNoise",
    "poissonReconNoise",
    "smoothness",
    "unproportionalScaling",
    "whiteNoise",
)
LEVELS = (1, 2, 3, 4)


class Param(NamedTuple):
    """One distortion parameter: its type, allowed sign, and meaning (units)."""

    type: type
    domain: str  # "positive", "nonnegative", "negative" or "percent" (0 < x ≤ 100)
    meaning: str


# kind -> {parameter: Param}; the values per level are in data_manifest.yaml
PARAMETERS: dict[str, dict[str, Param]] = {
    "impulse": {
        "r": Param(float, "percent", "percent of the vertices displaced"),
        "sigma": Param(float, "nonnegative", "noise standard deviation, percent of A"),
    },
    "lowerResolution": {"faces": Param(int, "positive", "target face count")},
    "outlyingReconNoise": {
        "n": Param(int, "nonnegative", "number of spheres"),
        "r": Param(float, "positive", "sphere radius as a fraction of A"),
        "subdivisions": Param(int, "nonnegative", "icosphere subdivisions of each sphere"),
    },
    "poissonReconNoise": {
        "s": Param(float, "positive", "Poisson-disk samples per reference vertex"),
        "depth": Param(int, "positive", "screened Poisson octree depth"),
        "cap": Param(float, "nonnegative",
                     "at most cap × the reference's vertices, by decimation (0 = no cap)"),
    },
    "smoothness": {
        "iterations": Param(int, "nonnegative", "Taubin iterations (one λ and one μ step each)"),
        "lambda": Param(float, "positive", "Taubin shrinking factor λ"),
        "mu": Param(float, "negative", "Taubin inflating factor μ"),
    },
    "unproportionalScaling": {
        "s_x": Param(float, "positive", "new x extent, percent of the old"),
        "s_z": Param(float, "positive", "new z extent, percent of the old"),
    },
    "whiteNoise": {"sigma": Param(float, "nonnegative", "noise standard deviation, percent of A")},
}

__all__ = ["KINDS", "LEVELS", "PARAMETERS", "Param", "apply", "mesh_scale"]


def apply(
    mesh,
    kind: str,
    level: int,
    seed: Any,
    params: Mapping[str, float] | None = None,
) -> trimesh.Trimesh:
    """Return the ``kind`` distortion of ``mesh`` at ``level`` with the level's ``params``.

    ``mesh`` is a path, a ``trimesh.Trimesh`` or a ``(vertices, faces)`` pair, read and validated
    by :func:`meshinput.as_mesh` (vertices merged by position, bad input raises ``MeshError``).

    ``seed`` is anything ``numpy.random.default_rng`` accepts (int, sequence of ints,
    ``SeedSequence``). ``params`` is required (``None`` raises ``ValueError``): it is the
    level's entry of the manifest, e.g. ``{"r": 1, "sigma": 0.5}`` for impulse level 1.
    The input mesh is never modified.
    """
    if kind not in PARAMETERS:
        raise ValueError(f"unknown distortion kind {kind!r}; expected one of {', '.join(KINDS)}")
    if level not in LEVELS:
        raise ValueError(f"{kind}: level must be one of {LEVELS}, got {level!r}")
    if params is None:
        raise ValueError(
            f"{kind} level {level}: params are required (the level's entry of data_manifest.yaml)"
        )
    expected = PARAMETERS[kind]
    if set(params) != set(expected):
        raise ValueError(
            f"{kind} level {level}: expected parameters {sorted(expected)}, got {sorted(params)}"
        )
    p = {name: expected[name].type(params[name]) for name in expected}
    mesh = as_mesh(mesh)
    rng = np.random.default_rng(seed)
    if kind == "impulse":
        return impulse(mesh, p["r"], p["sigma"], rng)
    if kind == "whiteNoise":
        return white_noise(mesh, p["sigma"], rng)
    if kind == "lowerResolution":
        return decimate(mesh, p["faces"])
    if kind == "outlyingReconNoise":
        return outlying_spheres(mesh, p["n"], p["r"], p["subdivisions"], rng)
    if kind == "poissonReconNoise":
        return poisson_reconstruction(mesh, p["s"], p["depth"], rng, p["cap"])
    if kind == "smoothness":
        return taubin(mesh, p["iterations"], p["lambda"], p["mu"])
    return unproportional_scaling(mesh, p["s_x"], p["s_z"])
