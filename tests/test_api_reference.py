"""The API reference (docs/api/): every object its pages document has a numpydoc docstring
(Parameters, Returns, Examples) whose examples run as doctests, and the documentation site
(mkdocs.yml: docs/ and those docstrings) builds in strict mode."""
from __future__ import annotations

import doctest
import importlib
import inspect
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
API = ROOT / "docs" / "api"
DIRECTIVE = re.compile(r"^::: ([\w.]+)\s*$", re.M)   # mkdocstrings' "render this object here"


def documented() -> list[str]:
    """The dotted names the API reference pages render, page by page."""
    return [name for page in sorted(API.glob("*.md"))
            for name in DIRECTIVE.findall(page.read_text())]


def resolve(name: str):
    """The object of a dotted name: the longest importable module prefix, then attributes
    (``metrics.saucd.saucd``: the function of the module, which the package's own ``saucd``
    attribute hides)."""
    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ModuleNotFoundError:
            continue
        for attr in parts[i:]:
            obj = getattr(obj, attr)
        return obj
    raise ImportError(name)


def _section(doc: str, title: str) -> bool:
    return re.search(rf"^{title}\n-{{{len(title)}}}$", doc, re.M) is not None


def test_the_reference_documents_the_public_surface():
    names = set(documented())
    import shape_grading
    from shape_grading.comparison import api

    assert shape_grading.compare is api.compare
    assert {"shape_grading.comparison.api.compare", "metrics.get", "metrics.register", "distortions.apply",
            "shape_grading.study.jod.jod_scale",
            "shape_grading.benchmark.correlation.correlate",
            "shape_grading.benchmark.pooled.pooled"} <= names
    import metrics
    from metrics.distance import fscore_at

    # every built-in metric's function (the SAUCD family: metrics.saucd.saucd with its options;
    # the F-scores at fixed thresholds: fscore_at)
    functions = {f"{m.function.__module__}.{m.function.__name__}"
                 for m in map(metrics.get, metrics.BUILTIN) if m.spectrum is None}
    functions = {n for n in functions if not n.startswith(f"{fscore_at.__module__}.fscore_at_")}
    assert functions <= names, sorted(functions - names)
    assert "metrics.saucd.saucd" in names and "metrics.distance.fscore_at" in names
    # the functions behind the seven distortion kinds (the table's entries adapt their
    # arguments to them)
    assert {"distortions.noise.impulse", "distortions.noise.white_noise",
            "distortions.outliers.outlying_spheres", "distortions.resample.decimate",
            "distortions.resample.poisson_reconstruction",
            "distortions.scaling.unproportional_scaling", "distortions.smoothing.taubin"} <= names


@pytest.mark.parametrize("name", documented())
def test_a_documented_object_has_numpydoc_sections_and_examples_that_run(name):
    obj = resolve(name)
    doc = inspect.getdoc(obj)
    assert doc, f"{name} has no docstring"
    if inspect.isfunction(obj):
        if inspect.signature(obj).parameters:
            assert _section(doc, "Parameters"), f"{name}: no Parameters section"
        assert _section(doc, "Returns"), f"{name}: no Returns section"
    assert _section(doc, "Examples"), f"{name}: no Examples section"
    # the site renders Markdown: a Sphinx role would show as written
    assert not re.search(r":(func|class|mod|meth|data):`", doc), f"{name}: a Sphinx role"
    tests = doctest.DocTestFinder(recurse=False).find(obj, name, globs={})
    assert sum(len(t.examples) for t in tests) > 0, f"{name}: no doctest example"
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    report: list[str] = []
    for test in tests:
        runner.run(test, out=report.append)
    assert runner.failures == 0, "".join(report)


def test_the_documentation_site_builds_strictly(tmp_path):
    site = tmp_path / "site"
    # not --quiet: it hides the warnings that --strict turns into a failure
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict",
                           "--config-file", str(ROOT / "mkdocs.yml"), "--site-dir", str(site)],
                          cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    for page in ("index.html", "metrics/index.html", "pipeline/index.html",
                 "api/index.html", "api/metrics/index.html", "api/compare/index.html"):
        assert (site / page).is_file(), page
    # the docstrings are rendered into the pages, sections and all
    api = (site / "api" / "metrics" / "index.html").read_text()
    assert "metrics.distance.chamfer" in api and "Chamfer distance" in api
    assert "Parameters" in api and "Returns" in api
