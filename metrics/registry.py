"""The metric registry: ``METRICS`` (name → :class:`Metric`), :func:`get` and :func:`register`.

Every metric is called as ``metric(test_mesh, reference_mesh, **options) -> float``. Each mesh is
a path, a ``trimesh.Trimesh`` or a ``(vertices, faces)`` pair, read and validated by
:func:`meshinput.as_mesh` (so every form of one mesh gives the same value). Options are
keyword arguments with the defaults of docs/metrics.md (``samples=30000``, ``seed=0``, ``tau=0.01``,
``resolution=128``, ``weights=None``, ``cache_dir=None``, ``max_vertices=None``). A metric rejects options it does not
take; :meth:`Metric.accepted` picks a metric's own options out of a shared dict.

The built-in metrics are listed below; :func:`register` adds an external one (docs/your-metric.md),
after the built-ins, in the order of registration.
"""
from __future__ import annotations

import difflib
import math
import re
from dataclasses import dataclass
from typing import Callable

import numpy as np

from meshinput import as_mesh

from . import distance, rendered, volume
from .dihedral import dihedral_error
from .fmpd import fmpd
from .msdm2 import msdm2 as _msdm2
from .saucd import saucd_from_spectra
from .sources import PluginError, Source, current, loading_source
from .spectrum_cache import SpectrumCache, spectrum
from .ssfid import ssfid
from .weights import load_weights
from .errors import MetricNotApplicable, MetricUnavailable, UnknownMetric  # noqa: F401

INVARIANCES = ("permutation", "rigid")
NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
RESERVED = ("default", "all")   # the words --metrics gives a meaning of its own


@dataclass(frozen=True)
class Metric:
    """A registered metric, called as ``metric(test, reference, **options) -> float``.

    Each mesh is a path, a ``trimesh.Trimesh`` or a ``(vertices, faces)`` pair, read and
    validated by ``meshinput.as_mesh`` before ``function`` sees it; an option the metric does
    not take raises ``TypeError``.

    Attributes
    ----------
    name : str
        The registry name.
    lower_is_better : bool
        Direction of the value; the correlations use −value when True.
    summary : str
        Its one-phrase meaning for people (tables, ``compare``).
    units : str
        The unit of its value (``"D"``, ``"D²"``, ``"[0, 1]"``, ``"dB"``, ...).
    description : str
        The exact definition (formula, sampling).
    function : callable
        ``function(test, reference, **options) -> float`` on validated meshes.
    options : tuple of str
        The keyword options it takes (``samples``, ``seed``, ``weights``, ...).
    spectrum : tuple of str or None
        For SAUCD: the (operator, convention) of its spectra.
    opt_in : bool
        Measured only when asked for by name (or ``all``), not by default.
    revision : int
        Raised when the definition's values change; recorded for resume.
    best : float or None
        The value of a mesh against itself (None: 0 when lower is better, else 1).
    invariant : tuple of str
        The changes the value does not depend on, among ``"permutation"`` (of the vertex and
        face order) and ``"rigid"`` (a rotation and translation of both meshes), to within the
        relative ``tolerance`` (``shape-grading check-metric`` checks both).
    tolerance : float
        The relative tolerance of those invariances.
    source : metrics.sources.Source or None
        None for a built-in, else where the external metric came from.

    Examples
    --------
    >>> import trimesh, metrics
    >>> iou = metrics.get("iou")
    >>> iou.lower_is_better, iou.units, iou.best_value
    (False, '[0, 1]', 1.0)
    >>> sphere = trimesh.creation.icosphere(subdivisions=2)
    >>> iou(sphere, (sphere.vertices * 0.9, sphere.faces), resolution=32) < 1
    True
    """
    name: str
    lower_is_better: bool
    summary: str
    units: str
    description: str
    function: Callable[..., float]
    options: tuple[str, ...]
    spectrum: tuple[str, str] | None = None   # SAUCD: the (operator, convention) of its spectra
    opt_in: bool = False   # slow: measured only when asked for by name (or "all"), not by default
    revision: int = 0      # raised when the definition's values change; recorded for resume
    best: float | None = None
    invariant: tuple[str, ...] = ()
    tolerance: float = 0.0
    source: Source | None = None

    def __call__(self, test_mesh, reference_mesh, **options) -> float:
        unknown = sorted(set(options) - set(self.options))
        if unknown:
            raise TypeError(f"metric {self.name!r} takes no option(s) {unknown}; "
                            f"its options are {list(self.options)}")
        return float(self.function(as_mesh(test_mesh, "test mesh"),
                                   as_mesh(reference_mesh, "reference mesh"), **options))

    def accepted(self, options: dict) -> dict:
        """The entries of ``options`` this metric takes."""
        return {k: v for k, v in options.items() if k in self.options}

    @property
    def external(self) -> bool:
        """True for a metric registered from outside this package."""
        return self.source is not None

    @property
    def best_value(self) -> float:
        """The declared value of a mesh against itself (``best``, else 0 or 1 by direction)."""
        if self.best is not None:
            return float(self.best)
        return 0.0 if self.lower_is_better else 1.0


def _saucd_weights(weights):
    """None → None (all ones); a path → the file's weights; else an array of 20 weights."""
    if weights is None:
        return None
    if isinstance(weights, (str, bytes)) or hasattr(weights, "__fspath__"):
        return load_weights(weights)
    return np.asarray(weights, dtype=np.float64)


def _saucd(operator: str, weighted: bool, convention: str = "saucd", prune: float = 0.001):
    def metric(test_mesh, reference_mesh, cache_dir=None, test_spectrum=None,
               reference_spectrum=None, weights=None, max_vertices=None, prune=prune,
               lowest=None):
        def spec(mesh, given):
            if given is not None:
                return given
            if cache_dir is not None:
                return SpectrumCache(cache_dir).get_or_compute(
                    mesh, operator, max_vertices=max_vertices, convention=convention)
            return spectrum(mesh, operator=operator, max_vertices=max_vertices,
                            convention=convention)

        w = _saucd_weights(weights) if weighted else None
        return saucd_from_spectra(spec(test_mesh, test_spectrum),
                                  spec(reference_mesh, reference_spectrum), weights=w,
                                  prune=prune, lowest=lowest)

    return metric


def _saucd_metric(name: str, summary: str, description: str, operator: str,
                  weighted: bool = False, convention: str = "saucd", prune: float = 0.001
                  ) -> Metric:
    options = _SAUCD + (("weights",) if weighted else ()) + (
        ("prune", "lowest") if convention == "saucd" else ())
    # the authors' code reads raw coordinates: a rigid motion changes its values
    invariant = ("permutation",) if convention == "authors" else ("permutation", "rigid")
    return Metric(name, True, summary, "[0, 2]", description, _saucd(operator, weighted, convention, prune), options,
                  spectrum=(operator, convention), invariant=invariant, tolerance=_EXACT)


_DISTANCE = ("samples", "seed")
_EXACT = 1e-9   # the relative tolerance of an invariance that holds up to rounding
_SURFACE = 2e-3   # the point-to-surface Hausdorff distances: each within 0.1 % of the supremum
_ORDER = ("permutation",)
_RIGID = ("permutation", "rigid")
_VIEWS = ("views", "image_size")
_SAUCD = ("cache_dir", "test_spectrum", "reference_spectrum", "max_vertices")
_AUTHORS = ("the authors' published code (tyluann/SAUCD metrics/SAUCD.py) in float64: raw "
            "coordinates, their cut, clamped to [0, 2]")
_AUTHORS_COTAN = "their operator is (|cot α| + |cot β|)/(2√(A_iA_j + 1e-10))"
_SAMPLING = "30k area-weighted seeded samples per mesh, D = reference bbox diagonal"

METRICS: dict[str, Metric] = {m.name: m for m in [
    Metric("chamfer", True, "mean squared distance between the surfaces", "D²",
           f"mean squared NN distance test→ref + mean squared ref→test (sum of both means), in "
           f"units of D²; {_SAMPLING}",
           distance.chamfer, _DISTANCE),
    Metric("fscore", False, "share of both surfaces within 1% of D of the other", "[0, 1]",
           "harmonic mean of precision (test samples within τ of ref samples) and recall (ref "
           f"within τ of test), τ = 0.01·D, in [0, 1]; {_SAMPLING}",
           distance.fscore, _DISTANCE + ("tau",)),
    Metric("iou", False, "overlap of the two solids (intersection / union)", "[0, 1]",
           "volumetric IoU of the two solids (surface voxels + interior by ray winding/parity) on "
           "one 128³ grid over the union of both bounding boxes, in [0, 1]",
           volume.iou, ("resolution",), invariant=_ORDER, tolerance=_EXACT),
    Metric("uhd", True, "farthest reference point from the test surface", "D",
           "unidirectional Hausdorff as Metro computes it: the largest exact distance from the "
           "reference surface to the test surface (point-to-triangle, refined to within 0.1 %), "
           "in units of D = reference bbox diagonal",
           distance.uhd, (), invariant=_ORDER, tolerance=_SURFACE,
           revision=1),       # 1: point-to-surface (was sample-to-sample, 30k samples)
    Metric("hausdorff", True, "farthest point of either surface from the other", "D",
           "symmetric Hausdorff as Metro computes it: the larger of both directed exact "
           "point-to-surface distances (refined to within 0.1 %), in units of D",
           distance.hausdorff, (), invariant=_ORDER, tolerance=_SURFACE,
           revision=1),       # 1: point-to-surface (was sample-to-sample, 30k samples)
    Metric("chamfer_l1", True, "mean distance between the surfaces (Chamfer-L1)", "D",
           f"mean of the two directed mean (unsquared) NN distances, test→ref and ref→test, in "
           f"units of D; {_SAMPLING}", distance.chamfer_l1, _DISTANCE),
    Metric("normal_consistency", False, "agreement of the surface normals (1 = same)", "[0, 1]",
           "mean |n·n'| of each sample's face normal and its nearest other-mesh sample's, both "
           f"directions averaged, in [0, 1]; {_SAMPLING}", distance.normal_consistency, _DISTANCE),
    Metric("fscore_05pct", False, "share of both surfaces within 0.5% of D of the other",
           "[0, 1]", "fscore (harmonic mean of precision and recall) at τ = 0.005·D, in [0, 1]; "
           f"{_SAMPLING}", distance.fscore_at(0.005), _DISTANCE),
    Metric("fscore_2pct", False, "share of both surfaces within 2% of D of the other",
           "[0, 1]", "fscore (harmonic mean of precision and recall) at τ = 0.02·D, in [0, 1]; "
           f"{_SAMPLING}", distance.fscore_at(0.02), _DISTANCE),
    Metric("emd", True, "mean distance of the best one-to-one matching of surface points", "D",
           "earth mover's distance: mean matched distance of the exact optimal assignment between "
           "2,048 area-weighted seeded samples per mesh (option points), in units of D",
           distance.emd, ("points", "seed"), opt_in=True),
    Metric("render_ssim", True, "how unlike the two shapes look in 12 rendered views (SSIM)",
           "[0, 2]", "1 − mean over views of the mean SSIM (Wang et al. 2004) of grey renders of "
           "test and reference, 12 views on the reference's bounding sphere, 256² px "
           "(docs/metrics.md)",
           rendered.render_ssim, _VIEWS, invariant=_ORDER, tolerance=_EXACT),
    Metric("render_psnr", False, "pixel agreement of 12 rendered views (PSNR)", "dB",
           "PSNR 10·log10(1/MSE) of the grey renders, MSE over all pixels of the 12 views of "
           "render_ssim (+inf when identical), in dB", rendered.render_psnr, _VIEWS,
           best=math.inf, invariant=_ORDER, tolerance=_EXACT),
    Metric("ssfid", True, "distance between deep voxel features of the two solids",
           "unitless",
           "single-shape FID (Wu & Zheng 2022) of layer-2 features of their ShapeNet classifier "
           "(Clsshapenet_128.pth, user-supplied) on one cubic 128³ grid; unitless",
           ssfid, ("weights", "resolution")),
    _saucd_metric("saucd",
                  "difference of the shape spectra (geometry detail per frequency)",
                  "SAUCD: area between the unit-area cotan-DLBO spectra (docs/saucd.md), scale-free, "
                  "in [0, 2]", "cotan"),
    _saucd_metric("saucd_topo",
                  "difference of the connectivity spectra",
                  "SAUCD with the graph (topology) Laplacian D − A (docs/saucd.md), in [0, 2]",
                  "topology"),
    _saucd_metric("saucd_weighted",
                  "SAUCD weighted by frequency weights learned from people (all ones without "
                  "--saucd-weights)",
                  "human-adjusted SAUCD: spectrum difference weighted by 20 learned knot weights "
                  "(docs/saucd.md; all ones = plain SAUCD)", "cotan", weighted=True),
    _saucd_metric("saucd_lowpass",
                  "SAUCD of the lower half of each spectrum (robust, not the paper's)",
                  "robust variant, not the paper's: saucd on the lower half of each spectrum "
                  "(prune=0.5 instead of 0.001)", "cotan", prune=0.5),
    _saucd_metric("saucd_authors", "SAUCD as the authors' published code computes it",
                  f"SAUCD as {_AUTHORS}; {_AUTHORS_COTAN}", "cotan",
                  convention="authors"),
    _saucd_metric("saucd_topo_authors",
                  "the authors' connectivity SAUCD (adjacency + identity)",
                  f"topology SAUCD as {_AUTHORS}; their operator is adjacency + identity",
                  "topology", convention="authors"),
    _saucd_metric("saucd_weighted_authors",
                  "the authors' weighted SAUCD, their 20 frequency bins (all ones without "
                  "--saucd-weights)",
                  f"weighted SAUCD as {_AUTHORS}; {_AUTHORS_COTAN}; their 20 piecewise-constant "
                  "bins over λ' ∈ [−0.05, 0], |w| (their .pth checkpoints or a weights JSON)",
                  "cotan", weighted=True, convention="authors"),
    Metric("msdm2", True, "difference of local curvature statistics, seen at 3 scales",
           "unitless",
           "MSDM2 (Lavoué 2011) as MEPP2 computes it: differences of curvature mean, std and "
           "covariance over spherical neighbourhoods at 3 scales (radii 0.01-0.02 × largest bbox "
           "side), test vertices matched by projection with MEPP2's curvature interpolation, "
           "Minkowski mean of order 3; mean of both directions",
           _msdm2, ("direction", "scales", "interpolation"),
           revision=1),       # 1: MEPP2's interpolation by default (was barycentric)
    Metric("fmpd", True, "difference of the two surfaces' perceived roughness",
           "[0, 1]",
           "FMPD (Wang, Torkhani & Montanvert 2012): 8·|difference of the global roughness|, the "
           "area-weighted power-modulated |Laplacian of the Gaussian curvature| (angle defect), "
           "clamped to [0, 1]; as the authors' code computes it (docs/metrics.md#fmpd); any "
           "connectivity, scale-free",
           fmpd, (), invariant=_RIGID, tolerance=_EXACT),
    Metric("dihedral_error", True,
           "mean change of the angles between neighbouring faces (needs shared connectivity)",
           "rad",
           "mean over interior edges of |Δ signed dihedral angle|, unweighted, in radians "
           "(docs/metrics.md#dihedral_error); not DAME (its masking and visibility weights are "
           "not implemented); n/a unless both meshes have the same vertices and faces",
           dihedral_error, (), invariant=_RIGID, tolerance=_EXACT),
]}


BUILTIN = tuple(METRICS)   # the names of the built-in metrics, in registry order


def get(name: str) -> Metric:
    """The registered metric ``name``.

    Parameters
    ----------
    name : str
        A built-in's name (docs/metrics.md) or one registered with ``register``.

    Returns
    -------
    Metric
        Callable as ``metric(test, reference, **options) -> float``, each mesh a path, a
        ``trimesh.Trimesh`` or a ``(vertices, faces)`` pair.

    Raises
    ------
    metrics.UnknownMetric
        No metric of that name; the message suggests the closest names ("did you mean").

    Examples
    --------
    >>> import numpy as np, trimesh, metrics
    >>> reference = trimesh.creation.icosphere(subdivisions=2)
    >>> noise = np.random.default_rng(0).normal(0, 0.01, reference.vertices.shape)
    >>> test = (reference.vertices + noise, reference.faces)
    >>> chamfer = metrics.get("chamfer")
    >>> chamfer.lower_is_better, chamfer.units
    (True, 'D²')
    >>> round(chamfer(test, reference, samples=2000), 6)
    0.00033
    >>> metrics.get("chamfr")
    Traceback (most recent call last):
    ...
    metrics.errors.UnknownMetric: unknown metric 'chamfr'; did you mean 'chamfer' or ...
    """
    try:
        return METRICS[name]
    except KeyError:
        close = difflib.get_close_matches(str(name), list(METRICS), n=3)
        hint = f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
        raise UnknownMetric(f"unknown metric {name!r}{hint} (known: {', '.join(METRICS)})") from None


def register(name: str, function: Callable[..., float] | None = None, *, lower_is_better: bool,
             summary: str, units: str, options=(), description: str | None = None,
             best: float | None = None, invariant=(), tolerance: float = 0.0,
             opt_in: bool = False, revision: int = 0):
    """Add an external metric to the registry (docs/your-metric.md).

    Parameters
    ----------
    name : str
        Registry name: a letter, then letters, digits and ``_``; not a built-in's name.
    function : callable, optional
        ``function(test, reference, **options) -> float``; each mesh arrives as a validated
        ``trimesh.Trimesh``. Without it, ``register`` is a decorator.
    lower_is_better : bool
        Direction of the value (True for a distance, False for a similarity).
    summary, units : str
        One phrase for tables and ``compare``, and the unit of the value.
    options : sequence of str
        The keyword options the function takes from the pipeline (``samples``, ``seed``, ...).
    description : str, optional
        The exact definition (default: ``summary``).
    best : float, optional
        The value of a mesh against itself (default 0 when lower is better, else 1).
    invariant : sequence of str
        Among ``"permutation"`` and ``"rigid"``: what the value does not depend on, within the
        relative ``tolerance``; ``shape-grading check-metric`` checks it.
    tolerance : float
        The relative tolerance of those invariances (0: exact).
    opt_in : bool
        Measured only when asked for by name, not by default.
    revision : int
        Raise it when the values change for the same inputs: results of another revision are
        computed again.

    Returns
    -------
    Metric or callable
        The registered ``Metric``; the decorator form returns the function unchanged.

    Raises
    ------
    metrics.sources.PluginError
        The name is taken (by a built-in or another plugin) or malformed, the function is not
        callable, or a declaration is invalid: one line naming the metric and its source.

    Examples
    --------
    >>> import metrics
    >>> @metrics.register("vertex_ratio", lower_is_better=True, units="unitless",
    ...                   summary="change of the vertex count", invariant=("permutation", "rigid"))
    ... def vertex_ratio(test, reference):
    ...     return abs(len(test.vertices) / len(reference.vertices) - 1)
    >>> metrics.get("vertex_ratio").external
    True
    >>> metrics.unregister("vertex_ratio")
    """
    if function is None:
        def decorator(f):
            register(name, f, lower_is_better=lower_is_better, summary=summary, units=units,
                     options=options, description=description, best=best,
                     invariant=invariant, tolerance=tolerance, opt_in=opt_in, revision=revision)
            return f
        return decorator
    if not callable(function):
        plugin = loading_source()
        raise PluginError(f"metric {name!r}" + (f" ({plugin.label()})" if plugin else "")
                          + f": {type(function).__name__} {function!r} is not callable")
    source = current(function)
    where = f"metric {name!r} ({source.label()})"
    if not isinstance(name, str) or not NAME.match(name) or name in RESERVED:
        raise PluginError(f"{where}: a name is a letter, then letters, digits and _, and not "
                          f"{' or '.join(RESERVED)}")
    if not isinstance(lower_is_better, bool):
        raise PluginError(f"{where}: lower_is_better must be True or False, got "
                          f"{lower_is_better!r}")
    for label, text in (("summary", summary), ("units", units)):
        if not isinstance(text, str) or not text.strip() or "\n" in text:
            raise PluginError(f"{where}: {label} must be one line of text, got {text!r}")
    options, invariant = tuple(options), tuple(invariant)
    if not all(isinstance(o, str) for o in options):
        raise PluginError(f"{where}: options must be names (str), got {options!r}")
    unknown = sorted(set(invariant) - set(INVARIANCES))
    if unknown:
        raise PluginError(f"{where}: invariant {unknown[0]!r} is not one of "
                          f"{', '.join(INVARIANCES)}")
    if not (isinstance(tolerance, (int, float)) and tolerance >= 0):
        raise PluginError(f"{where}: tolerance must be a number >= 0, got {tolerance!r}")
    if best is not None and not (isinstance(best, (int, float)) and not math.isnan(best)):
        raise PluginError(f"{where}: best must be a number, got {best!r}")
    metric = Metric(name, lower_is_better, summary.strip(), units.strip(),
                    (description or summary).strip(), function, options, opt_in=bool(opt_in),
                    revision=int(revision), best=best, invariant=invariant,
                    tolerance=float(tolerance), source=source)
    add(metric)
    return metric


def add(metric: Metric) -> None:
    """Put an external ``metric`` into the registry: the same source registering a name again
    replaces its metric (a module loaded again, a notebook cell run again); PluginError when a
    built-in or another source has the name."""
    existing = METRICS.get(metric.name)
    if existing is not None and existing.source != metric.source:
        owner = "a built-in metric" if existing.source is None else existing.source.label()
        raise PluginError(f"metric {metric.name!r} of {metric.source.label()}: the name is "
                          f"taken by {owner}")
    METRICS[metric.name] = metric


def unregister(name: str) -> None:
    """Remove the external metric ``name`` from the registry.

    Parameters
    ----------
    name : str
        A metric added by ``register`` or a plugin.

    Returns
    -------
    None

    Raises
    ------
    metrics.UnknownMetric
        No metric of that name.
    metrics.PluginError
        ``name`` is a built-in metric, which cannot be removed.

    Examples
    --------
    >>> import metrics
    >>> metrics.register("vertex_count_change", lambda test, reference: abs(
    ...     len(test.vertices) - len(reference.vertices)), lower_is_better=True,
    ...     summary="change of the vertex count", units="vertices").name
    'vertex_count_change'
    >>> metrics.unregister("vertex_count_change")
    >>> "vertex_count_change" in metrics.METRICS
    False
    """
    metric = get(name)
    if not metric.external:
        raise PluginError(f"metric {name!r} is built in and cannot be unregistered")
    del METRICS[name]
