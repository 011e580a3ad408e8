"""shape-grading distort: one distortion of any mesh, byte-identical to what build makes."""
import json

import pytest

from shape_grading.cli import main as cli_main
from shape_grading.fileio import sha256_file


@pytest.mark.parametrize("kind, level", [("whiteNoise", 2), ("impulse", 3),
                                         ("outlyingReconNoise", 1), ("lowerResolution", 4)])
def test_distort_equals_build(quick_dataset, tmp_path, capsys, kind, level):
    reference = quick_dataset / "reference" / "airplane.ply"
    out = tmp_path / "x.ply"
    assert cli_main(["distort", str(reference), "--kind", kind, "--level", str(level),
                     "--profile", "quick", "--out", str(out)]) == 0
    built = quick_dataset / "distorted" / f"airplane_{kind}_{level}.ply"
    assert sha256_file(out) == sha256_file(built)
    record = json.loads(capsys.readouterr().out)
    assert record["name"] == f"airplane_{kind}_{level}" and record["seed"] == 20240617
    assert record["sha256"] == sha256_file(built)


def test_seed_name_and_param_change_the_output(quick_dataset, tmp_path, capsys):
    reference = quick_dataset / "reference" / "airplane.ply"
    built = sha256_file(quick_dataset / "distorted" / "airplane_whiteNoise_1.ply")
    digests = {}
    for label, extra in [("seed", ["--seed", "1"]), ("name", ["--name", "plane"]),
                         ("param", ["--param", "sigma=0.2"]), ("same", ["--name", "airplane"])]:
        out = tmp_path / f"{label}.ply"
        assert cli_main(["distort", str(reference), "--kind", "whiteNoise", "--level", "1",
                         "--out", str(out), *extra]) == 0
        digests[label] = sha256_file(out)
    assert digests["same"] == built
    assert len({digests["seed"], digests["name"], digests["param"], built}) == 4
    assert json.loads(capsys.readouterr().out.splitlines()[2])["params"] == {"sigma": 0.2}


@pytest.mark.parametrize("args, message", [
    (["--kind", "blur", "--level", "1"], "unknown distortion 'blur'"),
    (["--kind", "whiteNoise", "--level", "7"], "--level must be one of 1, 2, 3, 4"),
    (["--kind", "whiteNoise", "--level", "1", "--param", "sigma=-1"], "sigma: expected a number >= 0"),
    (["--kind", "whiteNoise", "--level", "1", "--param", "r=1"], "unknown parameter of whiteNoise"),
])
def test_bad_arguments_exit_2_and_write_nothing(tiny_mesh, tmp_path, capsys, args, message):
    mesh = tmp_path / "m.ply"
    tiny_mesh.export(mesh)
    out = tmp_path / "out.ply"
    assert cli_main(["distort", str(mesh), *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not out.exists()


def test_bad_mesh_exit_2(tmp_path, capsys):
    bad = tmp_path / "nan.obj"
    bad.write_text("v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n")
    out = tmp_path / "out.ply"
    assert cli_main(["distort", str(bad), "--kind", "smoothness", "--level", "1",
                     "--out", str(out)]) == 2
    assert "nan.obj: 1 vertices have non-finite" in capsys.readouterr().err
    assert not out.exists()
