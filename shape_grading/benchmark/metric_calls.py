"""How the pipeline calls metrics (``measure`` and ``compare`` alike): which ones a ``--metrics``
value names, the keyword options each gets and the settings its values depend on (what a resumed
table compares), the text of a failed call, and the reference spectra the SAUCD metrics share.

A cell's ``error`` is ``""`` when the value is fine, ``"unavailable: ..."`` for a metric that
cannot run here (``metrics.MetricUnavailable``), ``"n/a: ..."`` for one not defined for the pair
(``metrics.MetricNotApplicable``), else the failure (``"ExceptionType: message"``).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

import metrics

from ..errors import ShapeGradingError
from ..fileio import sha256_file
from ..meshio import load_mesh

UNAVAILABLE = "unavailable:"
NOT_APPLICABLE = "n/a:"
DEFAULT_SAMPLES = 30_000
DEFAULT_SEED = 0
CACHE_ENV = "SHAPE_GRADING_CACHE"


def load_plugins(modules=()) -> list[str]:
    """Bring in the external metrics: the installed ``shape_grading.metrics`` entry points, then
    each of ``modules`` (``--metric-module``: module names or ``.py`` paths); their names.
    A plugin that cannot be used is a ShapeGradingError naming it (exit status 2)."""
    try:
        return metrics.load_plugins(list(modules or ()))
    except metrics.PluginError as exc:
        raise ShapeGradingError(f"metric plugin: {exc}") from None


def add_plugin_argument(parser) -> None:
    """``--metric-module MODULE_OR_PATH`` (repeatable) on every command that computes metrics."""
    parser.add_argument("--metric-module", action="append", default=[],
                        metavar="MODULE_OR_PATH",
                        help="a module name or .py file that registers metrics of your own "
                             "(metrics.register; repeatable); installed plugins (entry points "
                             "'shape_grading.metrics') are loaded without it")


def parse_metrics(spec) -> list[str]:
    """``"default"`` (every metric but the opt-in ones, such as ``emd``), ``"all"`` or ``"a,b"``
    (or a list) → registry names in registry order, validated."""
    if spec is None or spec == "default":
        return [name for name, metric in metrics.METRICS.items() if not metric.opt_in]
    if spec == "all":
        return list(metrics.METRICS)
    names = [n.strip() for n in spec.split(",")] if isinstance(spec, str) else list(spec)
    for name in names:
        try:
            metrics.get(name)
        except metrics.UnknownMetric as exc:
            raise ShapeGradingError(f"--metrics: {exc}; a metric of your own comes in with "
                                    "--metric-module (docs/your-metric.md)") from None
    return [n for n in metrics.METRICS if n in names]


def failure_text(exc: BaseException) -> str:
    """The text a failed metric call leaves in the error column: ``unavailable: ...``, ``n/a:
    ...``, or the exception's type and message."""
    if isinstance(exc, metrics.MetricUnavailable):
        return f"{UNAVAILABLE} {exc}"
    if isinstance(exc, metrics.MetricNotApplicable):
        return f"{NOT_APPLICABLE} {exc}"
    return f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__


def saucd_spectrum(name: str) -> tuple[str, str] | None:
    """The (operator, convention) of a SAUCD metric's spectra, None for other metrics."""
    return metrics.get(name).spectrum


def reference_spectra(path: Path, operators: list, cache_dir: Path, prepare=None,
                      max_vertices: int | None = None) -> dict:
    """Worker task: the reference's spectrum for each (operator, convention) (an error string
    where it failed), of ``prepare(mesh)`` when given (a picklable mesh → mesh function)."""

    try:
        mesh = load_mesh(path)
        mesh = prepare(mesh) if prepare is not None else mesh
    except Exception as exc:
        return {op: f"reference {path.name}: {failure_text(exc)}" for op in operators}
    cache = metrics.SpectrumCache(cache_dir)
    out = {}
    for operator, convention in operators:
        try:
            out[operator, convention] = cache.get_or_compute(
                mesh, operator, max_vertices=max_vertices, convention=convention)
        except Exception as exc:
            out[operator, convention] = (f"reference {operator} ({convention}) spectrum: "
                                         f"{failure_text(exc)}")
    return out


def spectra_warning(test, reference) -> str:
    """The cell's ``warning``: the conditioning warnings of its test and reference spectra."""
    parts = [f"{role}: {spec.conditioning.warning}" for role, spec in
             (("test", test), ("reference", reference))
             if spec.conditioning is not None and spec.conditioning.warning]
    return " | ".join(parts)


def file_fingerprint(path) -> str | None:
    """``"sha256:..."`` of a file's bytes (how settings name a weights file), None for None."""
    return None if path is None else f"sha256:{sha256_file(path)}"


def metric_options(names, samples, seed, saucd_weights, ssfid_weights,
                   profile=None, source="") -> tuple[dict, dict]:
    """Per-metric keyword options, and the settings each metric's values depend on (for resume;
    weights files are identified by their sha256). ``profile``: metric name → options set by the
    dataset's profile (the ``measure`` entry of its manifest, read from ``source``), over the
    metrics' defaults."""
    weights = None
    if saucd_weights is not None:
        if not Path(saucd_weights).is_file():
            raise ShapeGradingError(f"{saucd_weights}: SAUCD weights file not found")
        try:
            weights = np.asarray(metrics.load_weights(saucd_weights), dtype=np.float64)
        except Exception as exc:
            raise ShapeGradingError(f"{saucd_weights}: not a weights file ({exc})") from None
    sampling = {"samples": int(samples), "seed": int(seed)}
    options = {n: {} for n in names}
    settings = {n: {} for n in names}
    for name in names:    # the sampled metrics take samples and seed
        options[name] = settings[name] = metrics.get(name).accepted(sampling)
    for name, chosen in (profile or {}).items():
        if name not in metrics.METRICS:
            raise ShapeGradingError(f"{source}: measure.{name}: unknown metric")
        known = metrics.METRICS[name].options
        unknown = sorted(set(chosen) - set(known))
        if unknown:
            raise ShapeGradingError(f"{source}: measure.{name}.{unknown[0]}: not an option of "
                                    f"{name} (its options: {', '.join(known)})")
        if name in options:
            options[name] = settings[name] = {**options[name], **chosen}
    for name in names:
        metric = metrics.get(name)
        if metric.revision:          # values of an earlier definition are not resumed
            settings[name] = {**settings[name], "revision": metric.revision}
        if metric.external:          # nor those of another version of a plugin
            settings[name] = {**settings[name], "source": metric.source.record()}
    if "ssfid" in names:
        if ssfid_weights is not None and not Path(ssfid_weights).is_file():
            raise ShapeGradingError(f"{ssfid_weights}: SSFID weights file not found "
                                    "(--ssfid-weights or SHAPE_GRADING_SSFID_WEIGHTS)")
        options["ssfid"] = {} if ssfid_weights is None else {"weights": str(ssfid_weights)}
        settings["ssfid"] = {"weights": file_fingerprint(ssfid_weights)}
    for name in set(names) & {"saucd_weighted", "saucd_weighted_authors"}:
        options[name] = {} if weights is None else {"weights": weights}
        settings[name] = {"weights": file_fingerprint(saucd_weights)}
    return options, settings


METRICS_HELP = ("'default' (every metric but the slow opt-in ones: "
                + ", ".join(n for n, m in metrics.METRICS.items() if m.opt_in)
                + "), 'all', or a comma-separated list")
