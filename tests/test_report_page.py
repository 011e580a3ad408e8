"""The report page: its first screen in a real Chromium, the groups the paired tests cannot
separate, the dataset's levels that are not nested, and the templates (escaping, per-metric
records, missing context)."""
from __future__ import annotations

import itertools
from pathlib import Path

import jinja2
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shape_grading.benchmark import levels, ranking
from shape_grading.benchmark.report import observers_line
from shape_grading.benchmark.report_metrics import MetricRecord
from shape_grading.benchmark.report_page import render, render_section
from shape_grading.benchmark.report_sections import Section
from shape_grading.dataset.manifest import resolve

CHROMIUM = Path("/usr/bin/chromium")
SCREEN = {"width": 1366, "height": 768}


@pytest.mark.browser
@pytest.mark.skipif(not CHROMIUM.exists(),
                    reason="no browser: /usr/bin/chromium is absent (Debian package 'chromium')")
def test_the_ranking_figure_is_on_the_first_screen(installed_quick_run):
    """The quick run's report at 1366×768: the ranking figure, loaded, lies within the first
    768 px, below the provenance line, beside the sentence that says what defines a group."""
    sync_api = pytest.importorskip("playwright.sync_api")
    index = installed_quick_run.out / "report" / "index.html"
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM),
                                    args=["--no-sandbox", "--disable-gpu"])
        page = browser.new_page(viewport=SCREEN)
        page.goto(index.as_uri())
        page.wait_for_load_state("load")
        figure = page.locator("#overview img[src='figures/average_srocc.png']")
        box = figure.bounding_box()
        loaded = figure.evaluate("img => img.complete && img.naturalWidth > 0")
        line = page.locator("#overview .provenance").bounding_box()
        groups = page.locator("#overview aside").inner_text()
        browser.close()
    assert loaded
    assert 0 <= box["y"] and box["y"] + box["height"] <= SCREEN["height"], box
    assert box["x"] + box["width"] <= SCREEN["width"] and box["height"] > 300, box
    assert line["y"] + line["height"] <= box["y"]
    assert "two-sided 5 % level" in groups and "paired bootstrap test" in groups


def _brute_groups(order, separated):
    """Every run of consecutive metrics with no separated pair, not inside a longer one."""
    n = len(order)
    cliques = [(i, j) for i in range(n) for j in range(i, n)
               if not any(frozenset(p) in separated
                          for p in itertools.combinations(order[i:j + 1], 2))]
    return sorted(c for c in cliques if not any(o != c and o[0] <= c[0] and c[1] <= o[1]
                                                for o in cliques))


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 9).flatmap(lambda n: st.tuples(
    st.just(n), st.sets(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1))))))
def test_groups_are_the_maximal_runs_without_a_separated_pair(case):
    n, pairs = case
    order = [f"m{i}" for i in range(n)]
    separated = {frozenset((order[a], order[b])) for a, b in pairs if a != b}
    assert ranking.groups(order, separated) == _brute_groups(order, separated)
    peers = ranking.not_separated_from(order[0], order, separated)
    assert peers == [m for m in order[1:] if frozenset((m, order[0])) not in separated]


def test_a_pair_is_separated_when_either_one_sided_p_value_is_below_half_the_level():
    paired = pd.DataFrame([["a", "b", 0.01], ["b", "a", 0.99],    # a beats b
                           ["a", "c", 0.03], ["c", "a", 0.97],    # not at 5 %, at 10 %
                           ["b", "c", 0.60], ["c", "b", 0.40]],
                          columns=["a", "b", "p_value"])
    assert ranking.separated_pairs(paired) == {frozenset("ab")}
    assert ranking.separated_pairs(paired, level=0.1) == {frozenset("ab"), frozenset("ac")}


def _params(recipe) -> dict:
    """A dataset.json's meshes for one object with the parameters of ``recipe``."""
    return {"meshes": [{"object": "o", "kind": kind, "level": level, "params": params}
                       for kind, by_level in recipe.params.items()
                       for level, params in by_level.items()]}


def test_only_table_1s_impulse_has_levels_that_are_not_nested():
    info = _params(resolve(profile="default"))
    flagged = levels.not_nested(info)
    assert list(flagged) == ["impulse"]
    assert flagged["impulse"].startswith("r 1, 5, 8, 1 (not monotone); sigma 0.5, 2, 3, 5 ")
    assert levels.unrecorded(info) == []
    # constant and falling parameters are monotone; a kind without parameters is unrecorded
    info = {"meshes": [{"object": "o", "kind": "k", "level": lv, "params": {"a": 1, "b": -lv}}
                       for lv in (1, 2, 3)]
            + [{"object": "o", "kind": "unknown", "level": 1, "params": {}}]}
    assert levels.not_nested(info) == {} and levels.unrecorded(info) == ["unknown"]


def test_a_kind_not_nested_on_one_object_only_names_it():
    meshes = [{"object": obj, "kind": "k", "level": lv, "params": {"r": r}}
              for obj, values in (("a", (1, 2, 3)), ("b", (1, 3, 2)))
              for lv, r in zip((1, 2, 3), values)]
    assert levels.not_nested({"meshes": meshes}) == {
        "k": "r 1, 3, 2 (not monotone) over levels 1-3 (on b)"}


def _criterion_section(record: MetricRecord) -> Section:
    table = {"columns": ["o1", "average"], "footer": "footer",
             "rows": [{"metric": record.name,
                       "cells": [{"text": "0.500", "bold": True, "note": ""},
                                 {"text": "0.500", "bold": False, "note": ""}]}]}
    return Section("srocc", "SROCC", "criterion.html",
                   {"records": {record.name: record}, "table": table, "files": [],
                    "note": None})


def test_the_templates_escape_values_and_mark_external_metrics():
    record = MetricRecord("mine", "<mine & co>", values="imported from my.csv", external=True,
                          notes=("2 meshes left out",))
    html = render_section(_criterion_section(record), {"note": None, "contents": []})
    assert "&lt;mine &amp; co&gt;" in html and "<mine" not in html
    assert '<span class="external">external</span>' in html
    assert 'title="2 meshes left out"' in html and "<b>0.500</b>" in html
    own = render_section(_criterion_section(MetricRecord("saucd", "saucd")),
                         {"note": None, "contents": []})
    assert "external" not in own and "title=" not in own.split("<tbody>")[1].split("<td")[0]


def test_a_partial_reading_a_key_its_builder_did_not_give_fails():
    section = _criterion_section(MetricRecord("a", "a"))
    del section.context["table"]
    with pytest.raises(jinja2.UndefinedError, match="table"):
        render([section])


def test_the_provenance_line_says_who_scored_and_how_many():
    human = pd.DataFrame({"object": ["a", "a", "b"], "kind": "noise", "level": [1, 2, 1]})
    scored = "3 meshes of 2 objects scored"
    imported = {"observers": "human", "source": "import-scores",
                "tables": [{"name": "mos.csv", "sha256": "0" * 64}]}
    assert observers_line(imported, human) == {
        "kind": "imported MOS", "line": f"imported MOS — 1 table (mos.csv), {scored}"}
    official = {"observers": "human", "source": "official", "n_subjects": None}
    assert observers_line(official, human)["line"].startswith("people — the published Shape ")
    study = {"observers": "human", "n_subjects": 12, "n_subjects_simulated": 0,
             "n_sessions": {"counted": 20, "complete": 22}}
    assert observers_line(study, human) == {
        "kind": "people", "line": f"people — 12 subjects, 20 of 22 complete sessions counted, "
                                  f"{scored}"}
    mixed = dict(study, observers="simulated observers", n_subjects_simulated=4)
    assert observers_line(mixed, human)["line"].startswith(
        "simulated and people — 4 simulated and 8 human subjects, 20 of 22")
    bare = {"observers": "simulated observers"}      # a scores table without its sidecar
    assert observers_line(bare, human) == {"kind": "simulated", "line": f"simulated — {scored}"}
    # a mesh scored in two viewing conditions counts once; reference stimuli (level 0) apart
    conditions = pd.concat([human.assign(condition=c) for c in ("near", "far")]
                           + [pd.DataFrame({"object": ["a"], "kind": "noise", "level": 0,
                                            "condition": "near"})])
    assert observers_line(bare, conditions)["line"] == (
        "simulated — 3 meshes and 1 reference stimulus of 2 objects scored, in 2 viewing "
        "conditions")
