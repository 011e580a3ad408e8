"""Distortions of the Shape Grading dataset (docs/distortions.md): mesh in, mesh out.

``apply(mesh, kind, level, seed, params)`` makes one distorted mesh. The numbers of each level
(seed Table 1) live in ``data_manifest.yaml``, not here: ``params`` is required and holds exactly
the names listed in ``PARAMETERS[kind]``. ``DISTORTIONS`` is the table of kinds (parameters and
function); :func:`register` adds one, which a manifest entry then builds. Magnitudes are
relative to the mesh scale ``A`` (``mesh_scale``, docs/compare.md (Mesh input)) of the input
mesh. All randomness comes from
``numpy.random.default_rng(seed)``, so the same mesh, parameters and seed give the same bytes.

A result that equals its input (``lowerResolution`` on a mesh already at or below the target)
carries ``result.metadata["noop"] = True``.
"""
from __future__ import annotations

import pickle
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Callable, NamedTuple

import cloudpickle
import numpy as np
import trimesh

from meshinput import as_mesh

from .common import mesh_scale
from .noise import impulse, white_noise
from .outliers import outlying_spheres
from .resample import decimate, poisson_reconstruction
from .scaling import unproportional_scaling
from .smoothing import taubin

LEVELS = (1, 2, 3, 4)
NAME = re.compile(r"^[A-Za-z][A-Za-z0-9]*$")   # a kind's name is part of every mesh file name
DOMAINS = ("positive", "nonnegative", "negative", "percent")


class Param(NamedTuple):
    """One distortion parameter: its type, allowed sign, and meaning (units)."""

    type: type
    domain: str  # "positive", "nonnegative", "negative" or "percent" (0 < x ≤ 100)
    meaning: str


@dataclass(frozen=True)
class Distortion:
    """A distortion kind: its parameters (name → :class:`Param`, the values per level are in the
    manifest) and ``function(mesh, rng, **params) -> Trimesh``; ``builtin`` for the seven kinds
    of the Shape Grading dataset."""

    kind: str
    parameters: dict
    function: Callable[..., trimesh.Trimesh]
    summary: str
    builtin: bool = False


def _impulse(mesh, rng, r, sigma):
    return impulse(mesh, r, sigma, rng)


def _lower_resolution(mesh, rng, faces):
    return decimate(mesh, faces)


def _outlying(mesh, rng, n, r, subdivisions):
    return outlying_spheres(mesh, n, r, subdivisions, rng)


def _poisson(mesh, rng, s, depth, cap):
    return poisson_reconstruction(mesh, s, depth, rng, cap)


def _smoothness(mesh, rng, iterations, mu, **step):
    return taubin(mesh, iterations, step["lambda"], mu)


def _scaling(mesh, rng, s_x, s_z):
    return unproportional_scaling(mesh, s_x, s_z)


def _white_noise(mesh, rng, sigma):
    return white_noise(mesh, sigma, rng)


# kind -> Distortion, the built-in kinds in the dataset's order; register() adds more
DISTORTIONS: dict[str, Distortion] = {d.kind: d for d in [
    Distortion("impulse", {
        "r": Param(float, "percent", "percent of the vertices displaced"),
        "sigma": Param(float, "nonnegative", "noise standard deviation, percent of A"),
    }, _impulse, "Gaussian noise on a share of the vertices", True),
    Distortion("lowerResolution", {"faces": Param(int, "positive", "target face count")},
               _lower_resolution, "quadric edge-collapse decimation", True),
    Distortion("outlyingReconNoise", {
        "n": Param(int, "nonnegative", "number of spheres"),
        "r": Param(float, "positive", "sphere radius as a fraction of A"),
        "subdivisions": Param(int, "nonnegative", "icosphere subdivisions of each sphere"),
    }, _outlying, "floating spheres around the mesh", True),
    Distortion("poissonReconNoise", {
        "s": Param(float, "positive", "Poisson-disk samples per reference vertex"),
        "depth": Param(int, "positive", "screened Poisson octree depth"),
        "cap": Param(float, "nonnegative",
                     "at most cap × the reference's vertices, by decimation (0 = no cap)"),
    }, _poisson, "screened Poisson reconstruction of surface samples", True),
    Distortion("smoothness", {
        "iterations": Param(int, "nonnegative", "Taubin iterations (one λ and one μ step each)"),
        "lambda": Param(float, "positive", "Taubin shrinking factor λ"),
        "mu": Param(float, "negative", "Taubin inflating factor μ"),
    }, _smoothness, "Taubin smoothing", True),
    Distortion("unproportionalScaling", {
        "s_x": Param(float, "positive", "new x extent, percent of the old"),
        "s_z": Param(float, "positive", "new z extent, percent of the old"),
    }, _scaling, "x and z scaled differently about the bounding-box centre", True),
    Distortion("whiteNoise", {"sigma": Param(float, "nonnegative",
                                             "noise standard deviation, percent of A")},
               _white_noise, "Gaussian noise on every vertex", True),
]}
KINDS = tuple(DISTORTIONS)   # the seven kinds of the Shape Grading dataset


class _Parameters(Mapping):
    """kind → {parameter: Param} of every registered kind (a live view of DISTORTIONS)."""

    def __getitem__(self, kind):
        return DISTORTIONS[kind].parameters

    def __iter__(self):
        return iter(DISTORTIONS)

    def __len__(self):
        return len(DISTORTIONS)


PARAMETERS: Mapping[str, dict[str, Param]] = _Parameters()

__all__ = ["DISTORTIONS", "Distortion", "KINDS", "LEVELS", "PARAMETERS", "Param", "apply",
           "bundle", "mesh_scale", "register", "restore"]


def register(kind: str, function: Callable | None = None, *, parameters: dict, summary: str):
    """Add a distortion kind (docs/distortions.md, "A kind of your own").

    Parameters
    ----------
    kind : str
        Its name: a letter, then letters and digits (it is part of the mesh file names).
    function : callable, optional
        ``function(mesh, rng, **params) -> trimesh.Trimesh``: ``mesh`` a validated ``Trimesh``
        (never modify it), ``rng`` a seeded ``numpy.random.Generator``, ``params`` one level's
        values. Without it, ``register`` is a decorator.
    parameters : dict
        Parameter name → ``Param`` (type, domain, meaning); a manifest entry gives each
        level's values.
    summary : str
        What the distortion does, in a few words.

    Returns
    -------
    Distortion or callable
        The registered ``Distortion``; the decorator form returns the function unchanged.

    Raises
    ------
    ValueError
        A name taken by another kind or malformed, a function that is not callable, a parameter
        that is not a ``Param`` of a known domain.

    Examples
    --------
    >>> import trimesh, distortions
    >>> from distortions import Param
    >>> @distortions.register("shrink", parameters={
    ...     "percent": Param(float, "percent", "new size, percent of the old")},
    ...     summary="uniform scaling about the origin")
    ... def shrink(mesh, rng, percent):
    ...     return trimesh.Trimesh(mesh.vertices * percent / 100, mesh.faces, process=False)
    >>> sphere = trimesh.creation.icosphere(subdivisions=2)
    >>> distortions.apply(sphere, "shrink", 1, seed=0, params={"percent": 50}).extents.round(3)
    array([1., 1., 1.])
    >>> del distortions.DISTORTIONS["shrink"]       # as it was
    """
    if function is None:
        def decorator(f):
            register(kind, f, parameters=parameters, summary=summary)
            return f
        return decorator
    if not isinstance(kind, str) or not NAME.match(kind):
        raise ValueError(f"distortion kind {kind!r}: a name is a letter, then letters and digits")
    if not callable(function):
        raise ValueError(f"distortion kind {kind!r}: {function!r} is not callable")
    existing = DISTORTIONS.get(kind)
    if existing is not None and (existing.builtin or _origin(existing.function)
                                 != _origin(function)):
        raise ValueError(f"distortion kind {kind!r} is already registered "
                         f"({'built in' if existing.builtin else _origin(existing.function)})")
    for name, param in parameters.items():
        if not isinstance(param, Param) or param.domain not in DOMAINS \
                or param.type not in (int, float):
            raise ValueError(f"distortion kind {kind!r}: parameter {name!r} must be a "
                             f"Param(int or float, one of {', '.join(DOMAINS)}, meaning)")
    DISTORTIONS[kind] = Distortion(kind, dict(parameters), function, summary)
    return DISTORTIONS[kind]


def _origin(function) -> str:
    return f"{getattr(function, '__module__', '?')}.{getattr(function, '__qualname__', '?')}"


def bundle(kind: str) -> bytes | None:
    """A registered (not built-in) kind pickled by value, for a worker process that does not know
    it; None for a built-in kind."""
    distortion = DISTORTIONS[kind]
    return None if distortion.builtin else cloudpickle.dumps(distortion)


def restore(data: bytes | None) -> None:
    """Register the kind of :func:`bundle` in this process (a no-op where it is known)."""
    if data is not None:
        distortion = pickle.loads(data)
        DISTORTIONS.setdefault(distortion.kind, distortion)


def apply(
    mesh,
    kind: str,
    level: int,
    seed: Any,
    params: Mapping[str, float] | None = None,
) -> trimesh.Trimesh:
    """The ``kind`` distortion of ``mesh`` at ``level`` with the level's ``params``.

    Parameters
    ----------
    mesh : str, path, trimesh.Trimesh or (vertices, faces)
        Read and validated by ``meshinput.as_mesh`` (vertices merged by position); never
        modified.
    kind : str
        A kind of ``DISTORTIONS``: the seven of the dataset (``impulse``, ``lowerResolution``,
        ``outlyingReconNoise``, ``poissonReconNoise``, ``smoothness``,
        ``unproportionalScaling``, ``whiteNoise``) or one added by ``register``.
    level : int
        1 to 4.
    seed : int, sequence of int or numpy.random.SeedSequence
        Anything ``numpy.random.default_rng`` accepts: the same mesh, parameters and seed give
        the same bytes.
    params : mapping
        Required: the level's entry of the manifest, exactly the names of
        ``PARAMETERS[kind]``, e.g. ``{"r": 1, "sigma": 0.5}`` for impulse level 1.

    Returns
    -------
    trimesh.Trimesh
        The distorted mesh; ``metadata["noop"] = True`` where it equals its input
        (``lowerResolution`` on a mesh already at or below the target).

    Raises
    ------
    ValueError
        An unknown kind, a level outside 1-4, missing ``params`` or other parameter names.
    meshinput.MeshError
        A mesh that cannot be read or has no valid faces (a ``ValueError`` too).

    Examples
    --------
    >>> import numpy as np, trimesh, distortions
    >>> sphere = trimesh.creation.icosphere(subdivisions=2)
    >>> noisy = distortions.apply(sphere, "whiteNoise", 4, seed=0, params={"sigma": 0.5})
    >>> noisy.faces.shape == sphere.faces.shape, bool((noisy.vertices != sphere.vertices).all())
    (True, True)
    >>> same = distortions.apply(sphere, "whiteNoise", 4, seed=0, params={"sigma": 0.5})
    >>> np.array_equal(noisy.vertices, same.vertices)
    True
    >>> distortions.apply(sphere, "whiteNoise", 5, seed=0, params={"sigma": 0.5})
    Traceback (most recent call last):
    ...
    ValueError: whiteNoise: level must be one of (1, 2, 3, 4), got 5
    """
    if kind not in DISTORTIONS:
        raise ValueError(f"unknown distortion kind {kind!r}; expected one of "
                         f"{', '.join(DISTORTIONS)}")
    if level not in LEVELS:
        raise ValueError(f"{kind}: level must be one of {LEVELS}, got {level!r}")
    if params is None:
        raise ValueError(
            f"{kind} level {level}: params are required (the level's entry of data_manifest.yaml)"
        )
    distortion = DISTORTIONS[kind]
    expected = distortion.parameters
    if set(params) != set(expected):
        raise ValueError(
            f"{kind} level {level}: expected parameters {sorted(expected)}, got {sorted(params)}"
        )
    p = {name: expected[name].type(params[name]) for name in expected}
    return distortion.function(as_mesh(mesh), np.random.default_rng(seed), **p)
