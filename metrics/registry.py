"""The metric registry: ``METRICS`` (name → :class:`Metric`) and :func:`get`.

Every metric is called as ``metric(test_mesh, reference_mesh, **options) -> float``. Each mesh is
a path, a ``trimesh.Trimesh`` or a ``(vertices, faces)`` pair, read and validated by
:func:`meshinput.as_mesh` (so every form of one mesh gives the same value). Options are
keyword arguments with the defaults of docs/metrics.md (``samples=30000``, ``seed=0``, ``tau=0.01``,
``resolution=128``, ``weights=None``, ``cache_dir=None``, ``max_vertices=None``). A metric rejects options it does not
take; :meth:`Metric.accepted` picks a metric's own options out of a shared dict.
"""
from __future__ import annotations

import difflib
from dataclasses import dataclass
from typing import Callable

import numpy as np

from meshinput import as_mesh

from . import distance, rendered, volume
from .dihedral import dihedral_error
from .fmpd import fmpd
from .msdm2 import msdm2 as _msdm2
from .saucd import saucd_from_spectra
from .spectrum_cache import SpectrumCache, spectrum
from .ssfid import ssfid
from .weights import load_weights
from .errors import MetricNotApplicable, MetricUnavailable, UnknownMetric  # noqa: F401


@dataclass(frozen=True)
class Metric:
    """A registered metric: ``summary`` is its one-phrase meaning for people (tables, ``compare``),
    ``units`` the unit of its value, ``description`` the exact definition (formula, sampling)."""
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
    return Metric(name, True, summary, "[0, 2]", description, _saucd(operator, weighted, convention, prune), options,
                  spectrum=(operator, convention))


_DISTANCE = ("samples", "seed")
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
           volume.iou, ("resolution",)),
    Metric("uhd", True, "farthest reference point from the test surface", "D",
           f"unidirectional Hausdorff: max over reference samples of the NN distance to the test "
           f"samples, in units of D; {_SAMPLING}",
           distance.uhd, _DISTANCE),
    Metric("hausdorff", True, "farthest point of either surface from the other", "D",
           f"symmetric Hausdorff: max of both directed sample Hausdorff distances, in units of D; "
           f"{_SAMPLING}",
           distance.hausdorff, _DISTANCE),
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
           rendered.render_ssim, _VIEWS),
    Metric("render_psnr", False, "pixel agreement of 12 rendered views (PSNR)", "dB",
           "PSNR 10·log10(1/MSE) of the grey renders, MSE over all pixels of the 12 views of "
           "render_ssim (+inf when identical), in dB", rendered.render_psnr, _VIEWS),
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
           fmpd, ()),
    Metric("dihedral_error", True,
           "mean change of the angles between neighbouring faces (needs shared connectivity)",
           "rad",
           "mean over interior edges of |Δ signed dihedral angle|, unweighted, in radians "
           "(docs/metrics.md#dihedral_error); not DAME (its masking and visibility weights are "
           "not implemented); n/a unless both meshes have the same vertices and faces",
           dihedral_error, ()),
]}


def get(name: str) -> Metric:
    """The registered metric ``name``; an unknown name gets a "did you mean" error."""
    try:
        return METRICS[name]
    except KeyError:
        close = difflib.get_close_matches(str(name), list(METRICS), n=3)
        hint = f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
        raise UnknownMetric(f"unknown metric {name!r}{hint} (known: {', '.join(METRICS)})") from None
