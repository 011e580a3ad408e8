"""The pieces of ``import-scores`` one at a time: stimulus IDs split by a template or a regular
expression, one table row parsed (levels as numbers, Windows paths, a row rating its reference,
a viewing condition), and the lookups of a mesh value under ``--meshes``."""
import pytest

from shape_grading.dataset.mesh_lookup import MeshLookup
from shape_grading.dataset.score_rows import (Mapping, MappingError, Row, RowParser,
                                              level_number)
from shape_grading.dataset.stimulus_ids import IdPattern, IdPatternError

COLUMNS = {"reference": "REF", "distorted": "SIG", "score": "SCORE", "id_column": "ID"}


def _row(line=2, **values):
    cells = {"REF": "Aix/Aix_Ref_0.obj", "SIG": "Aix/Aix_QuantGeom_1.obj", "SCORE": "4.1",
             "ID": "Aix_QuantGeom_1"}
    cells.update(values)
    return Row("t.csv", line, cells)


@pytest.mark.parametrize("template, text, fields", [
    ("{object}_{kind}_{level}", "Aix_QuantGeom_1", {"object": "Aix", "kind": "QuantGeom",
                                                    "level": "1"}),
    ("{object}_{kind}_L{level}", "airplane_ds_L01", {"object": "airplane", "kind": "ds",
                                                     "level": "01"}),
    ("{object}_dec{dec}_qp{qp}_qt{qt}_cqlevel_{cq}.obj",
     "police_station_dec0.10_qp9_qt8_cqlevel_63.obj",
     {"object": "police_station", "dec": "0.10", "qp": "9", "qt": "8", "cq": "63"}),
    ("{object}-{kind}_{level:[^_]+}", "BFA01-Noise_f0.01_a05.0000",
     {"object": "BFA01", "kind": "Noise_f0.01", "level": "a05.0000"}),
    ("{{{object}}}_{level}", "{Aix}_3", {"object": "Aix", "level": "3"}),
])
def test_a_template_splits_an_id_into_its_fields(template, text, fields):
    assert IdPattern(template).parse(text) == (fields, None)


def test_an_id_that_splits_two_ways_is_refused_and_one_that_does_not_match_too():
    ids = IdPattern("{object}_{kind}_{level}")
    fields, reason = ids.parse("big_house_QuantGeom_1")
    assert fields is None
    assert ("(object='big', kind='house', level='QuantGeom_1'; object='big_house', "
            "kind='QuantGeom', level='1')" in reason)
    assert "--id-regex" in reason
    assert ids.parse("Aix-QuantGeom-1") == (None, "does not match the template "
                                                  "'{object}_{kind}_{level}'")


def test_a_regex_with_named_groups_and_malformed_patterns():
    ids = IdPattern(regex=r"(?P<object>.+)_(?P<kind>[A-Za-z]+)_(?P<level>\d+)")
    assert ids.parse("big_house_QuantGeom_1")[0] == {"object": "big_house", "kind": "QuantGeom",
                                                     "level": "1"}
    assert ids.fields == ("object", "kind", "level")
    for bad in ({"template": "{object"}, {"template": "{obj ect}"}, {"template": "a}"},
                {"template": "plain"}, {"template": "{object}_{object}"},
                {"regex": "(?P<object>"}, {"regex": "(.+)_(.+)"}):
        with pytest.raises(IdPatternError):
            IdPattern(**bad)


def test_a_row_parsed_from_its_id():
    parser = RowParser(Mapping(**COLUMNS, id_template="{object}_{kind}_{level}"))
    parsed, problems = parser.parse(_row())
    assert problems == []
    assert (parsed.object, parsed.kind, parsed.level_value, parsed.level_text, parsed.score,
            parsed.stimulus) == ("Aix", "QuantGeom", 1.0, "1", 4.1, "Aix_QuantGeom_1")
    assert parser.source("level") == ("the ID column 'ID' (template "
                                      "'{object}_{kind}_{level}')")
    parsed, _ = RowParser(Mapping(**COLUMNS, id_template="{object}_{kind}_L{level}")).parse(
        _row(ID="airplane_ds_L01"))
    assert (parsed.level_value, parsed.level_text) == (1.0, "01")
    parsed, _ = RowParser(Mapping(**COLUMNS, id_template="{object}_dec{dec}_qp{qp}")).parse(
        _row(ID="police_station_dec0.10_qp9"))
    assert (parsed.object, parsed.kind, parsed.params) == ("police_station", "unknown",
                                                           {"dec": "0.10", "qp": "9"})
    assert RowParser(Mapping(**COLUMNS, id_template="{object}_{dec}")).source("level") is None


def test_every_problem_of_a_row_is_a_line_with_its_type():
    parser = RowParser(Mapping(**COLUMNS, id_template="{object}_{kind}_{level}",
                               scale=(1, 5)))
    _, problems = parser.parse(_row(SCORE="7", ID="A ix_Quant_Geom"))
    assert [(p.type, str(p)) for p in problems] == [
        ("score outside the scale", "t.csv: row 2: score 7 is outside the scale 1..5"),
        ("bad object name", "t.csv: row 2: object name 'A ix' must be letters, digits, '.', "
         "'_', '+' or '-' (choose another with --object-column or the ID's {object})"),
        ("level without a number", "t.csv: row 2: level 'Geom' of ID 'A ix_Quant_Geom' has no "
         "number: a level is a number or a text with one number in it (give the ID's {level} a "
         "pattern to pick it)")]
    _, problems = parser.parse(_row(line=9, ID="Aix_Quant_1_2", SCORE="n.a."))
    assert [p.type for p in problems] == ["score not a number", "ID does not parse"]


@pytest.mark.parametrize("text, value", [
    ("3", 3.0), ("03", 3.0), ("3.0", 3.0), ("0.10", 0.1), ("-2", -2.0), ("1e-3", 0.001),
    ("a05.0000", 5.0), ("p12.50", 12.5), ("Simp_p03.12", 3.12), ("L01", 1.0), ("i20", 20.0)])
def test_a_level_is_a_number_or_a_text_with_one_number(text, value):
    assert level_number(text) == (value, None)


@pytest.mark.parametrize("text, reason", [
    ("Geom", "has no number"), ("Noise_f0.01_a05.0000", "has 2 numbers (0.01, 05.0000)"),
    ("nan", "is not a finite number"), ("inf", "is not a finite number")])
def test_a_level_without_one_number_is_refused_with_the_reason(text, reason):
    assert level_number(text) == (None, reason)


GEO = {"reference": "stimuli\\{basemesh}\\{basemesh}-ref.obj",
       "distorted": "stimuli\\{basemesh}\\{basemesh}-{magnitude}.obj", "score": "JOD",
       "object": "basemesh", "kind": "dst_type", "condition": "setting",
       "id_column": "magnitude", "id_regex": r".+_(?P<level>[a-z][0-9.]+)"}


def _geo(magnitude, kind="Noise_f0.01", setting="close_normal", jod="-1.5"):
    return Row("JODPerMesh.csv", 3, {"basemesh": "BFA01", "dst_type": kind, "setting": setting,
                                     "magnitude": magnitude, "JOD": jod})


def test_a_geo_metric_row_windows_paths_a_magnitude_and_a_condition():
    parser = RowParser(Mapping(**GEO))
    parsed, problems = parser.parse(_geo("Noise_f0.01_a05.0000"))
    assert problems == []
    assert parsed.reference == "stimuli/BFA01/BFA01-ref.obj"
    assert parsed.distorted == "stimuli/BFA01/BFA01-Noise_f0.01_a05.0000.obj"
    assert (parsed.object, parsed.kind, parsed.level_value, parsed.level_text) == (
        "BFA01", "Noise_f0.01", 5.0, "a05.0000")
    assert (parsed.condition, parsed.score, parsed.names_reference) == ("close_normal", -1.5,
                                                                        False)
    # the reference, listed once per kind: its magnitude 'ref' need not parse
    parsed, problems = parser.parse(_geo("ref", kind="Simp", jod="0"))
    assert problems == [] and parsed.names_reference
    assert (parsed.kind, parsed.level_value, parsed.level_text) == ("Simp", None, None)
    # but a rated mesh's must, and a condition is named
    _, problems = parser.parse(_geo("Noise_f0.01_x", setting=""))
    assert [p.type for p in problems] == ["ID does not parse"]
    _, problems = parser.parse(_geo("Noise_f0.01_a1", setting="all"))
    assert [str(p) for p in problems] == [
        "JODPerMesh.csv: row 3: condition 'all' of column 'setting': 'all' names every "
        "condition pooled"]


def test_a_hidden_reference_whose_id_parses_keeps_its_kind():
    parser = RowParser(Mapping(**COLUMNS, id_template="{object}_{kind}_{level}"))
    parsed, problems = parser.parse(_row(SIG="Aix/Aix_Ref_0.obj", ID="Aix_Ref_0"))
    assert problems == [] and parsed.names_reference
    assert (parsed.object, parsed.kind, parsed.level_value) == ("Aix", "Ref", None)
    # an ID that gives the object must parse, even on a reference row
    _, problems = parser.parse(_row(SIG="Aix/Aix_Ref_0.obj", ID="Aix-Ref"))
    assert [p.type for p in problems] == ["ID does not parse"]


def test_mappings_that_contradict_themselves_are_refused():
    with pytest.raises(MappingError, match="need --id-column"):
        RowParser(Mapping(id_template="{object}_{level}"))
    with pytest.raises(MappingError, match="the kind is given twice"):
        RowParser(Mapping(**COLUMNS, kind="CLASS", id_template="{object}_{kind}_{level}"))
    with pytest.raises(MappingError, match="no named field"):
        RowParser(Mapping(**COLUMNS, id_regex="(.+)"))


def _files(root, *names):
    for name in names:
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("")


def test_a_lookup_takes_the_exact_path_and_names_any_other_match(tmp_path):
    _files(tmp_path, "a/Ref/Aix.ply", "a/b/Fish_1.obj", "c/Fish_1.obj", "d/Samurai.obj")
    index = MeshLookup(tmp_path)
    exact = index.find("a/b/Fish_1.obj")
    assert (exact.how, exact.path) == ("exact", tmp_path / "a/b/Fish_1.obj")
    other = index.find("a/Ref/Aix.obj")
    assert (other.how, other.path) == ("extension", tmp_path / "a/Ref/Aix.ply")
    case = index.find("A/ref/aix.PLY")
    assert (case.how, case.path) == ("case", tmp_path / "a/Ref/Aix.ply")
    bare = index.find("Samurai")
    assert (bare.how, bare.path) == ("name", tmp_path / "d/Samurai.obj")
    two = index.find("Fish_1")
    assert two.path is None and len(two.candidates) == 2 and "2 files match it" in two.reason
    # a path with a folder is never looked for by its file name elsewhere
    gone = index.find("x/Fish_1.obj")
    assert gone.path is None and gone.candidates == ()
    assert gone.reason == f"mesh 'x/Fish_1.obj' not found under {tmp_path}"


def test_a_lookup_says_which_meshes_folder_would_find_the_paths(tmp_path):
    _files(tmp_path, "SJTU-TMQA/reference_dataset/airplane/airplane.obj",
           "SJTU-TMQA/reference_dataset/vase/vase.obj")
    values = ["SJTU-TMQA/reference_dataset/airplane/airplane.obj",
              "SJTU-TMQA/reference_dataset/vase/vase.obj"]
    too_deep = MeshLookup(tmp_path / "SJTU-TMQA")
    assert too_deep.root_hint(values).endswith(f"pass --meshes {tmp_path}")
    (tmp_path / "downloads").mkdir()
    (tmp_path / "SJTU-TMQA").rename(tmp_path / "downloads" / "SJTU-TMQA")
    assert MeshLookup(tmp_path).root_hint(values).endswith(
        f"pass --meshes {tmp_path / 'downloads'}")
    assert MeshLookup(tmp_path / "downloads").root_hint(["x/y.obj"]) is None
