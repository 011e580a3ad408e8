"""``shape_grading.compare`` and ``shape-grading compare``: every metric for your own meshes.

``compare(test, reference)`` scores one test mesh (say a reconstruction) against its reference
(the ground truth) with every registry metric that can run. Each mesh is a path, a
``trimesh.Trimesh`` or a ``(vertices, faces)`` pair, read by the project's one loader
(:mod:`meshinput`). The result is a plain dict (see :func:`compare`); metrics that cannot run
here (ssfid without its weights) are reported as unavailable, and metrics not defined for the
pair (``dihedral_error`` on meshes of different connectivity) as n/a with the reason, never as a
number.

The spectral (SAUCD) metrics need a dense eigendecomposition, limited to ``max_vertices``
vertices (default 20,000, env ``SHAPE_GRADING_MAX_VERTICES``). ``saucd_resolution=N`` decimates
each mesh above N vertices to at most N (quadric edge collapse, the ``lowerResolution``
decimation) for the spectral metrics only; the distance metrics always see the full meshes.
Without it, a mesh above the limit is refused with a message naming the option.

Batches (``--pairs``) are in :mod:`shape_grading.comparison.pairs`; the command line in
:mod:`shape_grading.comparison.command`.
"""
from __future__ import annotations

import io
import math
import os
import sys
import time

import pandas as pd
from tqdm import tqdm

import metrics
from distortions.resample import decimate_vertices
from metrics.spectrum import max_vertices_limit

from ..benchmark.metric_calls import (NOT_APPLICABLE, UNAVAILABLE, failure_text, load_plugins,
                                      metric_options, parse_metrics, saucd_spectrum)
from ..errors import ShapeGradingError
from ..meshio import as_mesh

# One phrase per metric for the table (the registry's ``description`` has the full definition).
FORMATS = ("table", "json", "csv")


def strict_json(value):
    """``value`` with every non-finite float (an infinite eigenvalue ratio) as None, so that
    ``json.dumps`` writes standard JSON (null) rather than ``Infinity``."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: strict_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [strict_json(v) for v in value]
    return value


def summary(name: str) -> str:
    """The one-phrase meaning of a metric and its unit, from the registry; an external metric
    says where it came from."""
    metric = metrics.get(name)
    origin = f"; external: {metric.source.label()}" if metric.external else ""
    return f"{metric.summary} ({metric.units}{origin})"


def external(names) -> dict:
    """metric → the record of its source (kind, target, provenance), for the external ones."""
    return {n: metrics.get(n).source.record() for n in names if metrics.get(n).external}


def is_spectral(name: str) -> bool:
    """A registry metric computed from mesh spectra (it takes precomputed spectra)."""
    return "test_spectrum" in metrics.get(name).options


def spectral_mesh(mesh, resolution: int | None, max_vertices: int | None, label: str):
    """The mesh the spectral metrics use: decimated to ≤ ``resolution`` vertices when given, else
    the mesh itself if it is within the SAUCD vertex limit, else a refusal naming the option."""
    if resolution is not None:
        return decimate_vertices(mesh, int(resolution))
    limit = max_vertices_limit(max_vertices)
    if len(mesh.vertices) > limit:
        raise ShapeGradingError(
            f"{label} has {len(mesh.vertices)} vertices, above the SAUCD limit of {limit}: pass "
            f"--saucd-resolution N (API: saucd_resolution=N) to decimate both meshes for the "
            f"spectral metrics, or raise the limit with --max-vertices")
    return mesh


def _spectra(mesh, operators, given, cache_dir, max_vertices, bar) -> tuple[dict, dict]:
    """(operator, convention) → Spectrum, or an error string where it failed (``given`` ones are
    kept), and (operator, convention) → seconds it took here (0 for ``given`` ones)."""
    out, took = dict(given or {}), {}
    for op, convention in operators:
        took[op, convention] = 0.0
        if (op, convention) not in out:
            bar.set_postfix_str(f"{_spectrum_label((op, convention))} spectrum of "
                                f"{len(mesh.vertices)} vertices")
            start = time.perf_counter()
            try:
                out[op, convention] = metrics.spectrum(mesh, op, cache_dir=cache_dir,
                                                       max_vertices=max_vertices,
                                                       convention=convention)
            except Exception as exc:
                out[op, convention] = failure_text(exc)
            took[op, convention] = time.perf_counter() - start
        bar.update(1)
    return out, took


def _spectrum_label(kind: tuple[str, str]) -> str:
    """'cotan', 'topology', 'cotan (authors)', ...: an (operator, convention) for people."""
    operator, convention = kind
    return operator if convention == "saucd" else f"{operator} ({convention})"


def _diagnostics(mesh, spec_mesh, spectra: dict, took: dict) -> dict:
    vertices = {len(s.eigenvalues) for s in spectra.values() if not isinstance(s, str)}
    conditioning = {}
    for kind, s in spectra.items():
        if isinstance(s, str) or s.conditioning is None:
            continue
        c = s.conditioning
        conditioning[_spectrum_label(kind)] = {"faces_dropped": c.faces_dropped,
                            "min_face_area_ratio": c.min_face_area_ratio,
                            "eigenvalue_ratio": c.eigenvalue_ratio, "warning": c.warning}
    spectral = len(spec_mesh.vertices) if spec_mesh is not None else (
        vertices.pop() if len(vertices) == 1 else None)
    return {"vertices": len(mesh.vertices), "faces": len(mesh.faces),
            "spectral_vertices": spectral, "conditioning": conditioning,
            "spectrum_seconds": {_spectrum_label(k): t for k, t in took.items()}}


def score_pair(test, reference, names, options, resolution=None, max_vertices=None,
               cache_dir=None, reference_spectra=None, progress=False) -> dict:
    """The :func:`compare` result for two validated ``Trimesh`` meshes.

    ``options``: metric → keyword options; ``reference_spectra``: (operator, convention) →
    Spectrum (or error
    string) already computed for the reference at the spectral resolution. A metric that fails
    gets ``None`` and its error; nothing here raises for one metric's sake. ``progress``: a
    progress bar (spectra, then metrics) on stderr."""
    spectral = [n for n in names if is_spectral(n)]
    operators = sorted({saucd_spectrum(n) for n in spectral} - {None})
    bar = tqdm(total=2 * len(operators) + len(names), desc="compare", unit="step",
               disable=not progress, file=sys.stderr)
    meshes, spectra, failure = {}, {}, {}
    prepared, took = {}, {}  # seconds: the spectral mesh of each label, each of its spectra
    for label, mesh, given in (("test", test, None), ("reference", reference, reference_spectra)):
        meshes[label], prepared[label], took[label] = None, 0.0, {}
        if not spectral:
            spectra[label] = {}
            continue
        start = time.perf_counter()
        try:
            if given is None:
                meshes[label] = spectral_mesh(mesh, resolution, max_vertices, f"{label} mesh")
        except Exception as exc:
            failure[label] = failure_text(exc)
        prepared[label] = time.perf_counter() - start
        spectra[label], took[label] = ({}, {}) if label in failure else _spectra(
            meshes[label], operators, given, cache_dir, max_vertices, bar)
    values, errors, seconds = {}, {}, {}
    for name in names:
        metric = metrics.get(name)
        kwargs = dict(options.get(name, {}))
        pair = (test, reference)
        start = time.perf_counter()
        bar.set_postfix_str(name)
        try:
            if name in spectral:
                if failure:
                    raise RuntimeError("; ".join(failure.values()))
                pair = tuple(full if meshes[label] is None else meshes[label]
                             for label, full in (("test", test), ("reference", reference)))
                kwargs["max_vertices"] = max_vertices
                kind = saucd_spectrum(name)
                if kind is not None:
                    for key, label in (("test_spectrum", "test"), ("reference_spectrum", "reference")):
                        found = spectra[label][kind]
                        if isinstance(found, str):
                            raise RuntimeError(f"{label} {_spectrum_label(kind)} spectrum: {found}")
                        kwargs[key] = found
            values[name] = metric(*pair, **kwargs)
        except Exception as exc:
            values[name], errors[name] = None, failure_text(exc)
        seconds[name] = time.perf_counter() - start
        if name in spectral:  # what the metric costs on its own: its meshes' spectra included
            kind = saucd_spectrum(name)
            seconds[name] += sum(prepared[label] + took[label].get(kind, 0.0)
                                 for label in ("test", "reference"))
        bar.update(1)
    bar.close()
    return {
        "values": values,
        "lower_is_better": {n: metrics.get(n).lower_is_better for n in names},
        "external": external(names),
        "errors": errors,
        "seconds": seconds,
        "saucd": {
            "resolution": resolution,
            "test": _diagnostics(test, meshes["test"], spectra["test"], took["test"]),
            "reference": _diagnostics(reference, meshes["reference"], spectra["reference"],
                                      took["reference"]),
        },
    }


def compare(test, reference, metrics="default", *, samples=30_000, seed=0, saucd_weights=None,
            ssfid_weights=None, saucd_resolution=None, max_vertices=None, cache_dir=None,
            progress=False, metric_modules=()) -> dict:
    """Score ``test`` against ``reference`` with every metric that can run, or those named.

    Parameters
    ----------
    test, reference : str, path, trimesh.Trimesh or (vertices, faces)
        The mesh to score (say a reconstruction) and its reference (the ground truth), read by
        the one loader (``meshinput.as_mesh``).
    metrics : str or list of str
        ``"default"`` (every registered metric but the opt-in ones), ``"all"``, or names as a
        list or a comma-separated string (docs/metrics.md).
    samples, seed : int
        Surface samples per mesh and their seed, for the sampled distance metrics.
    saucd_weights : str or path, optional
        A weights file for ``saucd_weighted`` (default: all ones).
    ssfid_weights : str or path, optional
        ``Clsshapenet_128.pth`` for ``ssfid`` (default: ``SHAPE_GRADING_SSFID_WEIGHTS``; without
        it ssfid is unavailable).
    saucd_resolution : int, optional
        Decimate each mesh above this many vertices for the spectral metrics only.
    max_vertices : int, optional
        The SAUCD vertex limit (default 20,000, or ``SHAPE_GRADING_MAX_VERTICES``).
    cache_dir : str or path, optional
        A spectrum cache folder.
    progress : bool
        A progress bar on stderr.
    metric_modules : sequence of str
        Modules or ``.py`` files that register metrics of one's own; installed plugins and
        metrics registered with ``metrics.register`` need none.

    Returns
    -------
    dict
        ``"test"`` and ``"reference"`` (the paths, or the input's type); ``"values"``: metric →
        float, or None where it has no value; ``"lower_is_better"``: metric → bool;
        ``"external"``: for each metric registered from outside this package, where it came
        from (its distribution and version, or its file's sha256); ``"errors"``: metric →
        message for every metric without a value (``"unavailable: ..."`` when it cannot run
        here, ``"n/a: ..."`` when it is not defined for this pair, e.g. a connectivity-bound
        metric on meshes of different connectivity); ``"seconds"``: metric → seconds;
        ``"saucd"``: each mesh's vertex and face counts, the vertex count its spectrum used, and
        per operator the spectrum's conditioning (``faces_dropped``, ``min_face_area_ratio``,
        ``eigenvalue_ratio``, ``warning``).

    Raises
    ------
    shape_grading.errors.ShapeGradingError
        Bad input: a mesh that cannot be read, an unknown metric, a mesh above the SAUCD limit
        without ``saucd_resolution``, a metric module that cannot be loaded. A metric that
        fails on this pair does not raise: its error is in ``"errors"``.

    Examples
    --------
    >>> import numpy as np, trimesh, shape_grading
    >>> reference = trimesh.creation.icosphere(subdivisions=2)
    >>> noise = np.random.default_rng(0).normal(0, 0.01, reference.vertices.shape)
    >>> result = shape_grading.compare((reference.vertices + noise, reference.faces), reference,
    ...                                metrics="saucd,chamfer", samples=2000)
    >>> {name: round(value, 6) for name, value in result["values"].items()}
    {'chamfer': 0.00033, 'saucd': 0.145639}
    >>> result["lower_is_better"]
    {'chamfer': True, 'saucd': True}
    >>> coarse = trimesh.creation.icosphere(subdivisions=1)
    >>> shape_grading.compare(coarse, reference, metrics="dihedral_error")["errors"]
    {'dihedral_error': 'n/a: needs shared connectivity: the test mesh has 42 vertices, the reference 162'}
    """
    load_plugins(metric_modules)
    names = parse_metrics(metrics)
    options, _ = metric_options(names, samples, seed, saucd_weights, ssfid_weights)
    test_mesh, reference_mesh = as_mesh(test, "test mesh"), as_mesh(reference, "reference mesh")
    if saucd_resolution is None and any(is_spectral(n) for n in names):  # refuse before work
        for label, mesh in (("test mesh", test_mesh), ("reference mesh", reference_mesh)):
            spectral_mesh(mesh, None, max_vertices, label)
    result = score_pair(test_mesh, reference_mesh, names, options, saucd_resolution,
                        max_vertices, cache_dir, progress=progress)
    return {"test": _label(test), "reference": _label(reference), **result}


def _label(mesh) -> str:
    return os.fspath(mesh) if isinstance(mesh, (str, os.PathLike)) else f"<{type(mesh).__name__}>"


def failed(result: dict) -> list[str]:
    """Metrics of a compare result that failed (unavailable and n/a ones are not failures)."""
    return [n for n, e in result["errors"].items()
            if not e.startswith((UNAVAILABLE, NOT_APPLICABLE))]


def format_value(value) -> str:
    """A metric value for the table: 6 significant digits, n/a for None."""
    return "n/a" if value is None else f"{value:.6g}"


def spectral_note(result: dict) -> str:
    """One line on the meshes behind the spectral metrics: vertex counts, decimation, warnings."""
    parts = []
    for label in ("test", "reference"):
        d = result["saucd"][label]
        used = d["spectral_vertices"]
        size = f"{d['vertices']} vertices" if used in (None, d["vertices"]) else \
            f"{d['vertices']} → {used} vertices"
        warnings = sorted({c["warning"] for c in d["conditioning"].values() if c["warning"]})
        parts.append(f"{label} {size}" + (f" (warning: {'; '.join(warnings)})" if warnings else ""))
    resolution = result["saucd"]["resolution"]
    how = f"decimated to ≤ {resolution} vertices" if resolution else "full resolution"
    return f"SAUCD spectra ({how}): " + ", ".join(parts)


def table(result: dict) -> str:
    """The plain-text table: metric, ↓/↑ (which way is better), value, one-phrase meaning."""
    rows = []
    for name, value in result["values"].items():
        arrow = "↓" if result["lower_is_better"][name] else "↑"
        meaning = result["errors"].get(name) or summary(name)
        rows.append((name, arrow, format_value(value), meaning))
    width = max(len(r[0]) for r in rows)
    lines = [f"{result['test']} vs {result['reference']} (↓ lower is better, ↑ higher is better)"]
    lines += [f"  {n:<{width}}  {a}  {v:>11}  {m}" for n, a, v, m in rows]
    if any(is_spectral(n) for n in result["values"]):
        lines.append(spectral_note(result))
    return "\n".join(lines)


def csv_text(result: dict) -> str:
    """CSV with columns metric, lower_is_better, value, error, meaning."""

    frame = pd.DataFrame([{"metric": n, "lower_is_better": result["lower_is_better"][n],
                           "value": v, "error": result["errors"].get(n, ""), "meaning": summary(n)}
                          for n, v in result["values"].items()])
    buffer = io.StringIO()
    frame.to_csv(buffer, index=False)
    return buffer.getvalue()
