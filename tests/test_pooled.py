"""Pooled correlations (shape_grading.benchmark.pooled) against scipy.stats, both bootstraps (of
objects, of stimuli within objects) against re-implementations here, Kendall's tau-b for large
n, the groups of a published table (conditions, sets of kinds, a metric left out of a kind), the
distinct-geometry collapse and the direction warning."""
import zlib

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from shape_grading.benchmark.correlation import (DENSE_KENDALL_MAX, NA_CONSTANT, NA_FEW,
                                                 Benchmark, counts, kendall_rows, plcc_logistic,
                                                 resampled_kendall, resampled_ranks)
from shape_grading.benchmark.distinct_geometry import collapse, geometry_counts
from shape_grading.benchmark.imported_scores import direction_warning, missing_design
from shape_grading.benchmark.pooled import (ALL, Group, KindSet, kind_groups,
                                            not_applicable_kinds, pooled, stimulus_table,
                                            stratified_indices, table_groups)
from shape_grading.errors import ShapeGradingError

IMPORTED = {"source": "import-scores", "higher_is_better": True}


def _stimuli(n_objects=4, per_object=(9, 6, 12, 5), seed=0):
    """A stimulus table of two metrics over objects with unequal counts, two kinds, ties."""
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(n_objects):
        for j in range(per_object[i]):
            human = float(rng.integers(1, 6))           # a 1..5 MOS: many ties
            kind = "a" if j % 2 else "b"
            for metric, noise in (("m1", 0.5), ("m2", 2.0)):
                rows.append({"metric": metric, "object": f"o{i}", "kind": kind, "level": j + 1,
                             "condition": "", "goodness": human + rng.normal(0, noise),
                             "human": human})
    return pd.DataFrame(rows)


def test_large_n_kendall_is_scipys_tau_b_with_ties_and_constant_rows():
    rng = np.random.default_rng(1)
    n = DENSE_KENDALL_MAX + 50
    x = rng.integers(0, 7, (5, n)).astype(float)
    y = x + rng.integers(0, 4, (5, n))
    x[3] = 2.0                                            # a constant row: n/a
    got = kendall_rows(x, y)
    expected = [stats.kendalltau(a, b).statistic if np.ptp(a) else np.nan for a, b in zip(x, y)]
    np.testing.assert_allclose(got, expected, atol=1e-12)
    assert np.isnan(got[3])
    # the dense path gives the same numbers on the same data
    dense = kendall_rows(x[:, :DENSE_KENDALL_MAX], y[:, :DENSE_KENDALL_MAX])
    expected = [stats.kendalltau(a, b).statistic if np.ptp(a) else np.nan
                for a, b in zip(x[:, :DENSE_KENDALL_MAX], y[:, :DENSE_KENDALL_MAX])]
    np.testing.assert_allclose(dense, expected, atol=1e-12)


def test_resampled_ranks_and_kendall_are_scipys_on_each_resample():
    rng = np.random.default_rng(3)
    x = np.round(rng.normal(size=40), 1)                  # ties
    y = np.round(x + rng.normal(size=40), 0)
    idx = rng.integers(0, 40, (50, 40))
    idx[0] = 7                                            # one stimulus 40 times: constant
    w = counts(idx, 40)
    assert (w.sum(axis=1) == 40).all() and w[0, 7] == 40
    tau = resampled_kendall(x, y, w)
    expected = [stats.kendalltau(x[r], y[r]).statistic if np.ptp(x[r]) else np.nan for r in idx]
    np.testing.assert_allclose(tau, expected, atol=1e-12)
    assert np.isnan(tau[0])
    # each row's rank in its resample: the rank scipy gives its copies in the resample
    ranks = resampled_ranks(x, w)
    for row, r in zip(idx, ranks):
        np.testing.assert_array_equal(r[row], stats.rankdata(x[row]))


def test_pooled_values_are_scipys_over_every_stimulus_of_a_group():
    stimuli = _stimuli()
    groups = kind_groups(stimuli)
    assert [g.name for g in groups] == [ALL, "b", "a"]
    tidy = pooled(stimuli, groups, n_boot=0).set_index(["group", "metric", "criterion"])
    for group in (ALL, "a", "b"):
        for metric in ("m1", "m2"):
            part = stimuli[(stimuli.metric == metric)
                           & ((stimuli.kind == group) | (group == ALL))]
            x, y = part["goodness"].to_numpy(), part["human"].to_numpy()
            expected = {"plcc": stats.pearsonr(x, y)[0], "srocc": stats.spearmanr(x, y)[0],
                        "krocc": stats.kendalltau(x, y)[0]}
            for criterion, value in expected.items():
                assert tidy.at[(group, metric, criterion), "value"] == pytest.approx(value,
                                                                                     abs=1e-12)
            assert tidy.at[(group, metric, "plcc_logistic"), "value"] == plcc_logistic(x, y)
            assert tidy.at[(group, metric, "srocc"), "n"] == len(part)
            assert tidy.at[(group, metric, "srocc"), "n_objects"] == 4
    assert tidy["ci_low"].isna().all()


def test_the_bootstrap_resamples_stimuli_within_objects():
    stimuli = _stimuli()
    part = stimuli[stimuli.metric == "m1"]
    objects = part["object"].to_numpy()
    idx = stratified_indices(objects, 200, seed=7)
    assert idx.shape == (200, len(part))
    # every resample keeps each object's count and draws only from its own rows
    for obj in set(objects):
        columns = np.flatnonzero(objects == obj)
        assert np.isin(idx[:, columns], columns).all()
    # the interval is the percentile interval of scipy's Spearman on those resamples, drawn
    # here the documented way: per object, default_rng([seed, crc32(object), count])
    x, y = part["goodness"].to_numpy(), part["human"].to_numpy()
    draws = []
    for obj in dict.fromkeys(objects):
        rows = np.flatnonzero(objects == obj)
        rng = np.random.default_rng([7, zlib.crc32(obj.encode()), rows.size])
        draws.append(rows[rng.integers(0, rows.size, size=(200, rows.size))])
    resampled = np.concatenate(draws, axis=1)
    rho = np.array([stats.spearmanr(x[r], y[r])[0] for r in resampled])
    tidy = pooled(part, [Group(ALL, lambda t: np.ones(len(t), bool))], n_boot=200, seed=7,
                  unit="stimuli")
    row = tidy[tidy.criterion == "srocc"].iloc[0]
    lo, hi = np.nanpercentile(rho, [2.5, 97.5])
    assert (row.ci_low, row.ci_high) == pytest.approx((lo, hi), abs=1e-12)
    assert row.ci_low < row.value < row.ci_high
    again = pooled(part, [Group(ALL, lambda t: np.ones(len(t), bool))], n_boot=200, seed=7,
                   unit="stimuli")
    pd.testing.assert_frame_equal(tidy, again)
    assert tidy[tidy.criterion == "plcc_logistic"]["ci_low"].isna().all()


def test_the_bootstrap_of_objects_draws_whole_objects_as_documented():
    stimuli = _stimuli()
    part = stimuli[stimuli.metric == "m1"]
    objects = part["object"].to_numpy()
    x, y = part["goodness"].to_numpy(), part["human"].to_numpy()
    # drawn here the documented way: k objects with replacement, default_rng([seed,
    # crc32(b"objects"), k]), each drawn object's rows all in the resample, written out
    names = list(dict.fromkeys(objects))
    rng = np.random.default_rng([7, zlib.crc32(b"objects"), len(names)])
    expected = {c: [] for c in ("plcc", "srocc", "krocc")}
    for draw in rng.integers(0, len(names), size=(300, len(names))):
        rows = np.concatenate([np.flatnonzero(objects == names[i]) for i in draw])
        expected["plcc"].append(stats.pearsonr(x[rows], y[rows])[0])
        expected["srocc"].append(stats.spearmanr(x[rows], y[rows])[0])
        expected["krocc"].append(stats.kendalltau(x[rows], y[rows])[0])
    tidy = pooled(part, [Group(ALL, lambda t: np.ones(len(t), bool))], n_boot=300, seed=7,
                  unit="objects")
    for criterion, values in expected.items():
        row = tidy[tidy.criterion == criterion].iloc[0]
        lo, hi = np.nanpercentile(values, [2.5, 97.5])
        assert (row.ci_low, row.ci_high) == pytest.approx((lo, hi), abs=1e-12), criterion
    # wider than the interval of the stimuli within objects here: the objects differ
    within = pooled(part, [Group(ALL, lambda t: np.ones(len(t), bool))], n_boot=300, seed=7)
    assert not np.allclose(within[["ci_low", "ci_high"]].fillna(0),
                           tidy[["ci_low", "ci_high"]].fillna(0))
    with pytest.raises(ShapeGradingError, match="one of objects, stimuli"):
        pooled(part, [Group(ALL, lambda t: np.ones(len(t), bool))], unit="meshes")


def test_a_group_can_leave_a_metric_out_and_tiny_or_constant_groups_are_na():
    stimuli = _stimuli()
    stimuli.loc[(stimuli.metric == "m2") & (stimuli.kind == "a"), "goodness"] = 0.0
    groups = [Group("no m2 on a", lambda t: ~((t["metric"] == "m2") & (t["kind"] == "a"))
                    .to_numpy()),
              Group("two", lambda t: (t["level"] <= 1).to_numpy() & (t["object"] != "o3")
                    .to_numpy() & (t["object"] != "o2").to_numpy()),
              Group("a", lambda t: (t["kind"] == "a").to_numpy())]
    tidy = pooled(stimuli, groups, n_boot=20).set_index(["group", "metric", "criterion"])
    n_m2 = int(((stimuli.metric == "m2") & (stimuli.kind == "b")).sum())
    assert tidy.at[("no m2 on a", "m2", "srocc"), "n"] == n_m2
    assert np.isnan(tidy.at[("two", "m1", "srocc"), "value"])
    assert tidy.at[("two", "m1", "srocc"), "note"] == NA_FEW
    assert np.isnan(tidy.at[("a", "m2", "plcc"), "value"])
    assert tidy.at[("a", "m2", "plcc"), "note"] == NA_CONSTANT


def test_the_stimulus_table_is_the_benchmarks_cells():
    measure = pd.DataFrame([{"object": o, "kind": k, "level": lv, "metric": "chamfer",
                             "value": v, "error": ""}
                            for o, k, lv, v in [("x", "n", 1, 0.1), ("x", "n", 2, 0.2),
                                                ("x", "s", 1, 0.3), ("y", "n", 1, 0.5),
                                                ("y", "n", 2, float("nan")),
                                                ("y", "s", 1, 0.4)]])
    human = measure[["object", "kind", "level"]].assign(miu=[3.0, 2.0, 1.0, 4.0, 2.0, 3.5])
    table = stimulus_table(Benchmark(measure, human, {"chamfer": True}, n_boot=0))
    assert list(table.columns) == ["metric", "object", "kind", "level", "condition", "goodness",
                                   "human"]
    assert table[["object", "kind", "level"]].values.tolist() == [
        ["x", "n", 1], ["x", "n", 2], ["x", "s", 1], ["y", "n", 1], ["y", "s", 1]]
    np.testing.assert_allclose(table["goodness"], [-0.1, -0.2, -0.3, -0.5, -0.4])
    np.testing.assert_allclose(table["human"], [3.0, 2.0, 1.0, 4.0, 3.5])


def _info(groups):
    """dataset.json with meshes (object, kind, level, geometry) and references' geometry."""
    meshes = [{"name": f"{o}_{k}_{lv}", "object": o, "kind": k, "level": lv,
               "geometry_sha256": g} for o, k, lv, g in groups]
    objects = {o: {"geometry_sha256": f"ref-{o}"} for o in dict.fromkeys(g[0] for g in groups)}
    return {"objects": objects, "meshes": meshes}


def test_distinct_geometry_keeps_one_row_per_geometry_with_the_mean_score():
    info = _info([("x", "col", 1, "ref-x"), ("x", "col", 2, "ref-x"), ("x", "geo", 1, "g1"),
                  ("x", "geo", 2, "g2"), ("x", "tex", 1, "g1"), ("y", "geo", 1, "g1")])
    counts = geometry_counts(info).set_index("object")
    assert counts.loc["x"].tolist() == [5, 3, 2, 2]
    assert counts.loc["y"].tolist() == [1, 1, 0, 1]
    keys = [(m["object"], m["kind"], m["level"]) for m in info["meshes"]]
    human = pd.DataFrame(keys, columns=["object", "kind", "level"]).assign(
        miu=[4.0, 3.0, 2.0, 1.0, 5.0, 2.5])
    values = {"d": [0.0, 0.0, 0.3, 0.6, 0.3, 0.2], "img": [0.1, 0.2, 0.3, 0.6, 0.5, 0.2]}
    measure = pd.concat([pd.DataFrame(keys, columns=["object", "kind", "level"]).assign(
        metric=m, value=v, error="") for m, v in values.items()], ignore_index=True)
    table, scores, record = collapse(measure, human, info)
    assert record == {"stimuli": 6, "distinct": 4, "varying": ["img"]}
    assert scores[["object", "kind", "level", "miu"]].values.tolist() == [
        ["x", "col", 1, 3.5], ["x", "geo", 1, 3.5], ["x", "geo", 2, 1.0], ["y", "geo", 1, 2.5]]
    d = table[table.metric == "d"]["value"].tolist()
    img = table[table.metric == "img"]["value"].tolist()
    assert d == pytest.approx([0.0, 0.3, 0.6, 0.2]) and img == pytest.approx([0.15, 0.4, 0.6, 0.2])


def test_the_direction_warning_names_the_flag_when_most_metrics_are_negative():
    values = pd.Series({"a": -0.6, "b": -0.2, "c": 0.1, "d": float("nan")})
    line = direction_warning(values, IMPORTED, "pooled SROCC over all stimuli")
    assert line.startswith("2 of 3 metrics correlate negatively with the human scores (pooled "
                           "SROCC over all stimuli)") and "--lower-is-better" in line
    flipped = direction_warning(values, dict(IMPORTED, higher_is_better=False), "x")
    assert "without that flag" in flipped
    assert direction_warning(values.abs(), IMPORTED, "x") is None
    assert direction_warning(pd.Series({"a": -0.5, "b": 0.5}), IMPORTED, "x") is None
    assert direction_warning(values, {"observers": "human"}, "x") is None


def test_tables_that_need_levels_are_left_out_only_when_the_import_had_none():
    unknown = dict(IMPORTED, levels={"known": False, "source": "none in the table"})
    assert "monotonicity and per-kind tables are left out" in missing_design(unknown)
    assert missing_design(dict(IMPORTED, levels={"known": True, "source": "column 'L'"})) is None
    assert missing_design({"observers": "simulated observers"}) is None


def _conditions_study(seed=4):
    """A measure table (one value per mesh, DAME-like 'd' n/a on kind 's') and scores in two
    conditions, the reference rated once per kind at level 0 (value 0, score 0)."""
    rng = np.random.default_rng(seed)
    measure, human = [], []
    for o in ("A", "B", "C"):
        for kind in ("n", "s", "m"):
            for level in range(0, 4):
                for metric in ("r", "d"):
                    na = metric == "d" and kind == "s"
                    measure.append({"object": o, "kind": kind, "level": level, "metric": metric,
                                    "value": np.nan if na else level * rng.uniform(0.5, 1.5),
                                    "error": "n/a: not applicable" if na else ""})
                for condition in ("near", "far"):
                    human.append({"object": o, "kind": kind, "level": level,
                                  "condition": condition,
                                  "miu": 0.0 if level == 0 else -level + rng.normal(0, 0.8)})
    return pd.DataFrame(measure), pd.DataFrame(human)


def test_conditions_kind_sets_and_a_metric_left_out_are_a_published_tables_groups():
    measure, human = _conditions_study()
    bench = Benchmark(measure, human, {"r": True, "d": True}, n_boot=0)
    stimuli = stimulus_table(bench)
    assert set(stimuli["condition"]) == {"near", "far"}
    groups = table_groups(stimuli, (KindSet.parse("noS=-s"),))
    assert [(g.condition, g.name) for g in groups] == [
        (c, g) for c in ("near", "far", ALL) for g in (ALL, "n", "s", "m", "noS")]
    tidy = pooled(stimuli, groups, n_boot=0,
                  not_applicable=not_applicable_kinds(measure)).set_index(
        ["condition", "group", "metric", "criterion"])
    kinds = {ALL: ["n", "s", "m"], "n": ["n"], "s": ["s"], "m": ["m"], "noS": ["n", "m"]}
    merged = human.merge(measure, on=["object", "kind", "level"])
    for condition in ("near", "far", ALL):
        for group, members in kinds.items():
            for metric in ("r", "d"):
                part = merged[(merged.metric == metric) & merged.kind.isin(members)
                              & ((merged.condition == condition) | (condition == ALL))]
                value = tidy.loc[(condition, group, metric, "srocc"), "value"]
                if metric == "d" and "s" in members:      # not applicable on a kind of it
                    assert np.isnan(value)
                    assert tidy.loc[(condition, group, metric, "srocc"), "note"] == (
                        "not applicable on s: not applicable")
                    continue
                expected = stats.spearmanr(-part["value"], part["miu"])[0]
                assert value == pytest.approx(expected, abs=1e-12), (condition, group, metric)
                assert tidy.loc[(condition, group, metric, "krocc"), "value"] == pytest.approx(
                    stats.kendalltau(-part["value"], part["miu"])[0], abs=1e-12)
                assert tidy.loc[(condition, group, metric, "srocc"), "n"] == len(part)
    # per object, every (mesh, condition) is a row, the mesh's value serving both conditions
    per_object = bench.table().set_index(["metric", "object", "criterion"])
    part = merged[(merged.metric == "r") & (merged.object == "B")]
    assert per_object.loc[("r", "B", "plcc"), "value"] == pytest.approx(
        stats.pearsonr(-part["value"], part["miu"])[0], abs=1e-12)
    assert per_object.loc[("r", "B", "plcc"), "n"] == 24
    assert per_object.loc[("d", "B", "plcc"), "note"].startswith("defined on 16 of 24 meshes")


def test_a_set_of_kinds_names_kinds_the_scores_have():
    stimuli = _stimuli()
    assert KindSet.parse("ab=a,b") == KindSet("ab", ("a", "b"))
    assert KindSet.parse(" noB = -b ") == KindSet("noB", (), ("b",))
    for bad, message in (("ab", "expected NAME=KIND"), ("x=a,-b", "not both"),
                         ("x=", "expected NAME=KIND")):
        with pytest.raises(ShapeGradingError, match=message):
            KindSet.parse(bad)
    with pytest.raises(ShapeGradingError, match=r"no kind 'c' \(the kinds: b, a\)"):
        kind_groups(stimuli, (KindSet.parse("x=-c"),))
    with pytest.raises(ShapeGradingError, match="'a' already names a group"):
        kind_groups(stimuli, (KindSet.parse("a=-b"),))
    only_a = kind_groups(stimuli, (KindSet.parse("noB=-b"),))[-1]
    assert set(stimuli[only_a.select(stimuli)]["kind"]) == {"a"}
