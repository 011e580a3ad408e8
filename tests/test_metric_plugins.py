"""Metrics of one's own (docs/your-metric.md): ``metrics.register`` and its decorator, plugin
modules and ``.py`` files (``--metric-module``), the refusals (one line, exit status 2), workers
that know the metrics (a spawned pool), provenance and resume."""
import json
import re
import textwrap

import numpy as np
import pandas as pd
import pytest
import trimesh

from helpers.dataset_copies import small_copy
from shape_grading import cli
from shape_grading.benchmark.measure import measure
from shape_grading.errors import ShapeGradingError

VCOUNT = '''
import metrics


@metrics.register("vcount", lower_is_better=True, units="unitless",
                  summary="relative change of the vertex count")
def vcount(test, reference):
    return abs(len(test.vertices) - len(reference.vertices)) / len(reference.vertices) + {extra}
'''


def _module(folder, name="vcount_metric", extra="0.0", text=VCOUNT):
    path = folder / f"{name}.py"
    path.write_text(textwrap.dedent(text.format(extra=extra)))
    return path


def test_register_and_the_decorator_add_external_metrics(clean_registry):
    metrics = clean_registry
    mesh = trimesh.creation.icosphere(subdivisions=1)

    def faces(test, reference):
        return float(len(test.faces) - len(reference.faces))

    got = metrics.register("faces_delta", faces, lower_is_better=True, summary="face count "
                           "change", units="faces", invariant=("permutation",))
    assert metrics.get("faces_delta") is got and got.external and got.best_value == 0.0
    assert got.source.kind == "python" and got.source.target.endswith("faces")
    assert got(mesh, mesh) == 0.0

    @metrics.register("likeness", lower_is_better=False, summary="one", units="unitless",
                      options=("samples",))
    def likeness(test, reference, samples=10):
        return 1.0

    assert likeness(None, None) == 1.0      # the decorator gives the function back
    assert metrics.get("likeness").options == ("samples",)
    assert list(metrics.METRICS)[-2:] == ["faces_delta", "likeness"]
    # the same function registered again (a notebook cell run twice) replaces its entry
    metrics.register("faces_delta", faces, lower_is_better=True, summary="again", units="faces")
    assert metrics.get("faces_delta").summary == "again"


@pytest.mark.parametrize("call, message", [
    (lambda m, f: m.register("chamfer", f, lower_is_better=True, summary="s", units="u"),
     r"metric 'chamfer' of Python function .*: the name is taken by a built-in metric"),
    (lambda m, f: m.register("mine", 42, lower_is_better=True, summary="s", units="u"),
     r"metric 'mine': int 42 is not callable"),
    (lambda m, f: m.register("two words", f, lower_is_better=True, summary="s", units="u"),
     r"a name is a letter"),
    (lambda m, f: m.register("mine", f, lower_is_better="yes", summary="s", units="u"),
     r"lower_is_better must be True or False"),
    (lambda m, f: m.register("mine", f, lower_is_better=True, summary="s", units="u",
                             invariant=("scale",)), r"invariant 'scale' is not one of"),
])
def test_bad_registrations_are_refused_in_one_line(clean_registry, call, message):
    def f(test, reference):
        return 0.0

    with pytest.raises(clean_registry.PluginError, match=message) as caught:
        call(clean_registry, f)
    assert "\n" not in str(caught.value)


def test_bad_plugins_end_measure_with_one_line_and_exit_2(clean_registry, quick_dataset,
                                                           tmp_path, capsys):
    """A file that fails to import, registers nothing, or takes a built-in's or another
    plugin's name; a module that is not there: one line naming it, exit 2, nothing measured."""
    broken = tmp_path / "broken.py"
    broken.write_text("import metrics\nraise RuntimeError('no licence server')\n")
    empty = tmp_path / "empty.py"
    empty.write_text("x = 1\n")
    taken = _module(tmp_path, "taken", text=VCOUNT.replace('"vcount"', '"chamfer"'))
    first = _module(tmp_path, "first")
    second = _module(tmp_path, "second")
    cases = [([broken], re.escape(f"file {broken}: fails to import (RuntimeError: no licence "
                                  "server)")),
             ([empty], re.escape(f"file {empty}: registers no metric")),
             ([taken], "metric 'chamfer' of file .*taken.py: the name is taken by a built-in"),
             ([first, second], "metric 'vcount' of file .*second.py: the name is taken by file "
                               ".*first.py"),
             (["no_such_plugin_module"], "module no_such_plugin_module: not found")]
    for modules, message in cases:
        out = tmp_path / "out" / "metrics.csv"
        argv = ["measure", "--dataset", str(quick_dataset), "--out", str(out), "--jobs", "1"]
        for m in modules:
            argv += ["--metric-module", str(m)]
        assert cli.main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and err.startswith("shape-grading measure: error: ")
        assert re.search(message, err), err
        assert not out.exists()
    assert "vcount" not in clean_registry.METRICS or clean_registry.get("vcount").source.target \
        == str(first.resolve())


@pytest.mark.slow
def test_a_module_file_and_a_notebook_function_reach_the_workers(clean_registry, quick_dataset,
                                                                tmp_path):
    """``--metric-module FILE`` and a function registered in the calling process (a closure, as
    in a notebook or a script's main()): two spawned workers give the table one process gives,
    and measure.json records each one's provenance."""
    metrics = clean_registry
    data = small_copy(quick_dataset, tmp_path / "data", one_per_kind=True)
    plugin = _module(tmp_path)
    scale = 2.0

    def spread(test, reference):        # a closure: only cloudpickle can send it to a worker
        v = np.asarray(test.vertices)
        return scale * float(np.ptp(v, axis=0).max() / np.ptp(reference.vertices, axis=0).max())

    metrics.register("spread", spread, lower_is_better=False, summary="extent ratio",
                     units="unitless")
    tables = {}
    for jobs in (1, 2):
        csv = measure(data, metrics="vcount,spread,chamfer", out=tmp_path / f"j{jobs}" / "m.csv",
                      jobs=jobs, samples=500, progress=False, metric_modules=[str(plugin)])
        tables[jobs] = pd.read_parquet(csv.with_suffix(".parquet"))
    columns = ["object", "kind", "level", "metric", "value", "error"]
    assert tables[2][columns].equals(tables[1][columns])
    assert (tables[2]["error"] == "").all() and len(tables[2]) == 7 * 3
    info = json.loads((csv.parent / "measure.json").read_text())
    source = info["metrics"]["vcount"]["source"]
    assert info["metrics"]["vcount"]["external"] is True and source["kind"] == "file"
    assert source["file"] == str(plugin.resolve()) and len(source["sha256"]) == 64
    assert info["metrics"]["spread"]["source"]["function"].endswith("spread")
    assert "external" not in info["metrics"]["chamfer"]


def test_a_changed_plugin_recomputes_only_its_own_cells(clean_registry, quick_dataset, tmp_path):
    data = small_copy(quick_dataset, tmp_path / "data", meshes=2)
    plugin = _module(tmp_path)
    out = tmp_path / "m" / "metrics.csv"
    first = pd.read_parquet(measure(data, metrics="vcount,chamfer", out=out, jobs=1, samples=500,
                                    progress=False, metric_modules=[str(plugin)])
                            .with_suffix(".parquet"))
    clean_registry.unregister("vcount")
    from metrics import plugins
    plugins._LOADED.clear()         # a new process: the edited file is read again
    _module(tmp_path, extra="1.0")
    again = pd.read_parquet(measure(data, metrics="vcount,chamfer", out=out, jobs=1,
                                    samples=500, progress=False, metric_modules=[str(plugin)])
                            .with_suffix(".parquet"))
    vc = again["metric"] == "vcount"
    np.testing.assert_allclose(again.loc[vc, "value"], first.loc[vc, "value"] + 1.0)
    assert again.loc[~vc, ["value", "seconds"]].equals(first.loc[~vc, ["value", "seconds"]])


def test_compare_names_the_source_of_an_external_metric(clean_registry, sphere_pair, tmp_path,
                                                       capsys):
    plugin = _module(tmp_path)
    argv = ["compare", sphere_pair["test"]["path"], sphere_pair["reference"]["path"],
            "--metrics", "vcount,chamfer", "--metric-module", str(plugin)]
    assert cli.main(argv + ["--format", "json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["values"]["vcount"] == 0.0
    assert result["external"]["vcount"]["kind"] == "file" and "chamfer" not in result["external"]
    assert cli.main(argv) == 0
    row = next(line for line in capsys.readouterr().out.splitlines() if "vcount" in line)
    assert f"external: file {plugin.resolve()}" in row


def test_the_python_api_loads_modules_too(clean_registry, sphere_pair, tmp_path):
    from shape_grading import compare

    plugin = _module(tmp_path)
    result = compare(sphere_pair["test"]["trimesh"], sphere_pair["reference"]["trimesh"],
                     metrics="vcount", metric_modules=[plugin])
    assert result["values"] == {"vcount": 0.0}
    with pytest.raises(ShapeGradingError, match="metric plugin: module nowhere_to_be_found"):
        compare(sphere_pair["test"]["trimesh"], sphere_pair["reference"]["trimesh"],
                metric_modules=["nowhere_to_be_found"])
