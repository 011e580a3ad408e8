"""shape-grading build: layout, determinism, resume, user meshes, bad input."""
import hashlib
import json
import shutil

import numpy as np
import pytest
import trimesh
import yaml

import distortions
from helpers.pools import CountingPool
from shape_grading.dataset import build as build_module
from shape_grading.dataset.build import JOURNAL, build_dataset, prepare_reference, stream_seed
from shape_grading.cli import main as cli_main
from shape_grading.dataset.reader import Dataset, mesh_name
from shape_grading.fileio import sha256_file
from shape_grading.dataset.manifest import ObjectSpec, default_manifest_path
from shape_grading.meshio import MeshError, load_mesh


def test_quick_dataset_layout(quick_dataset):
    ds = Dataset(quick_dataset)
    info = ds.info
    assert info["format"] == "shape-grading-dataset/1" and info["profile"] == "quick"
    assert sorted(ds.objects) == ["airplane", "bone"]
    for obj in ds.objects:
        names = sorted(m.name for m in ds.meshes_of(obj))
        assert names == sorted(mesh_name(obj, k, lv) for k in distortions.KINDS for lv in distortions.LEVELS)
        assert len(names) == 28
        assert ds.reference_path(obj) == quick_dataset / "reference" / f"{obj}.ply"
        assert info["objects"][obj]["sha256"] == sha256_file(ds.reference_path(obj))
        assert info["objects"][obj]["faces"] == 800
    for rec in info["meshes"]:
        path = quick_dataset / rec["path"]
        assert rec["path"] == f"distorted/{rec['name']}.ply"
        assert rec["sha256"] == sha256_file(path)
        mesh = load_mesh(path)
        assert (len(mesh.vertices), len(mesh.faces)) == (rec["vertices"], rec["faces"])
        assert rec["params"] == info["manifest"]["kinds"][rec["kind"]][str(rec["level"])]
        assert rec["noop"] is False
    assert sorted(p.name for p in (quick_dataset / "distorted").iterdir()) == sorted(
        f"{m['name']}.ply" for m in info["meshes"])
    assert info["manifest"]["overrides"]["kinds"]["lowerResolution"]["4"] == {"faces": 70}
    assert info["seed"] == info["manifest"]["seed"] and set(info["software"]) >= {"numpy", "pymeshlab"}
    text = (quick_dataset / "dataset.json").read_text()
    assert str(quick_dataset) not in text and "/work" not in text  # no absolute paths
    assert not (quick_dataset / JOURNAL).exists()


def test_stream_seed_is_the_name_hash_not_python_hash():
    digest = hashlib.sha256(b"bone_impulse_1").digest()
    words = [int.from_bytes(digest[i:i + 4], "little") for i in range(0, 32, 4)]
    assert stream_seed(7, "bone_impulse_1") == [7] + words


@pytest.mark.slow
def test_the_installed_runs_build_is_byte_identical_to_this_checkouts(quick_dataset,
                                                                      installed_quick_run):
    """The session's installed ``run --profile quick`` built its dataset in another folder with
    a worker per core; quick_dataset was built here in one process: the same bytes, file for file."""
    out = installed_quick_run.out / "dataset"
    assert installed_quick_run.log["returncode"] == 0, installed_quick_run.log["stderr"]
    assert (out / "dataset.json").read_bytes() == (quick_dataset / "dataset.json").read_bytes()
    info = json.loads((out / "dataset.json").read_text())
    paths = [o["path"] for o in info["objects"].values()] + [m["path"] for m in info["meshes"]]
    assert len(paths) == 2 + 56
    for rel in paths:
        assert (out / rel).read_bytes() == (quick_dataset / rel).read_bytes(), rel


def _spy(monkeypatch, stop_after=None):
    """Count calls of the per-mesh worker; raise KeyboardInterrupt on call ``stop_after + 1``."""
    calls = []
    real = build_module.make_distorted

    def wrapper(task):
        if stop_after is not None and len(calls) == stop_after:
            raise KeyboardInterrupt
        calls.append(task["name"])
        return real(task)

    monkeypatch.setattr(build_module, "make_distorted", wrapper)
    return calls


def _records(path, obj=None):
    info = json.loads((path / "dataset.json").read_text())
    return {m["name"]: m for m in info["meshes"] if obj is None or m["object"] == obj}


@pytest.mark.slow
def test_resume_after_interrupted_build(quick_dataset, tmp_path, monkeypatch):
    out = tmp_path / "bone"
    calls = _spy(monkeypatch, stop_after=10)
    with pytest.raises(KeyboardInterrupt):
        build_dataset(out, profile="quick", objects=["bone"], progress=False)
    assert len(calls) == 10 and not (out / "dataset.json").exists()
    journal = json.loads((out / JOURNAL).read_text())
    assert len(journal["meshes"]) == 11  # the reference and the 10 finished meshes
    monkeypatch.undo()
    calls = _spy(monkeypatch)
    build_dataset(out, profile="quick", objects=["bone"], progress=False)
    assert len(calls) == 28 - 10
    # streams depend only on (seed, mesh name): same bytes as the bone meshes of the full build
    mine, full = _records(out), _records(quick_dataset, "bone")
    assert {n: r["sha256"] for n, r in mine.items()} == {n: r["sha256"] for n, r in full.items()}
    for rec in mine.values():
        assert (out / rec["path"]).read_bytes() == (quick_dataset / rec["path"]).read_bytes()
    assert not (out / JOURNAL).exists()


def test_rerun_redoes_only_changed_or_damaged_meshes(quick_dataset, tmp_path, monkeypatch):
    out = tmp_path / "copy"
    shutil.copytree(quick_dataset, out)
    damaged = out / "distorted" / "airplane_impulse_2.ply"
    damaged.write_bytes(damaged.read_bytes() + b"x")
    doc = yaml.safe_load(default_manifest_path().read_text())
    doc["kinds"]["whiteNoise"]["levels"][3]["sigma"] = 0.35
    manifest = tmp_path / "changed.yaml"
    manifest.write_text(yaml.safe_dump(doc))
    calls = _spy(monkeypatch)
    build_dataset(out, manifest=manifest, profile="quick", progress=False)
    assert sorted(calls) == sorted(["airplane_impulse_2", "airplane_whiteNoise_3", "bone_whiteNoise_3"])
    assert damaged.read_bytes() == (quick_dataset / "distorted" / damaged.name).read_bytes()
    new = _records(out)
    assert new["bone_whiteNoise_3"]["params"] == {"sigma": 0.35}
    assert new["bone_whiteNoise_3"]["sha256"] != _records(quick_dataset)["bone_whiteNoise_3"]["sha256"]


@pytest.mark.slow
def test_mesh_option_adds_a_user_object_used_as_is(tmp_path, counted_pools):
    ball = trimesh.creation.icosphere(subdivisions=3)  # 1280 faces
    src = tmp_path / "ball.obj"
    ball.export(src)
    out = tmp_path / "user"
    given = CountingPool(max_workers=2)  # as ``run`` passes its one pool
    build_dataset(out, profile="default", objects=[], extra_meshes={"ball": src}, progress=False,
                  jobs=2, pool=given)
    assert counted_pools == [] and given.tasks == ["labelled_call"] * 29  # no pool of its own
    ds = Dataset(out)
    assert ds.objects == ["ball"] and len(ds.meshes) == 28
    ref = ds.reference("ball")
    assert len(ref.faces) == 1280 and ref.vertices.shape == load_mesh(src).vertices.shape
    recs = _records(out)
    # Table 1 targets 5000 and 2000 are above 1280 faces: unchanged copies, flagged and warned
    assert [recs[f"ball_lowerResolution_{lv}"]["noop"] for lv in (1, 2, 3, 4)] == [True, True, False, False]
    assert recs["ball_lowerResolution_1"]["sha256"] == ds.info["objects"]["ball"]["sha256"]
    assert len(ds.info["warnings"]) == 2 and "noop" in ds.info["warnings"][0]
    assert ds.info["objects"]["ball"]["source"] == str(src)


def test_cli_mesh_option_and_errors(tmp_path, capsys):
    bad = tmp_path / "broken.obj"
    bad.write_text("this is not a mesh\n")
    out = tmp_path / "out"
    code = cli_main(["build", "--profile", "quick", "--objects", "bone", "--mesh", f"junk={bad}",
                     "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    errors = [line for line in err.splitlines() if "error:" in line]
    assert len(errors) == 1 and "broken.obj" in errors[0]  # one line naming the file
    assert not out.exists()  # a failed build leaves no (empty) output folder
    with pytest.raises(SystemExit):
        cli_main(["build", "--mesh", "no-equals-sign"])
    code = cli_main(["build", "--profile", "huge", "--out", str(tmp_path / "x")])
    assert code == 2 and "unknown profile 'huge'" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_bad_mesh_file_raises_mesh_error(tmp_path):
    bad = tmp_path / "nan.obj"
    bad.write_text("v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(MeshError, match="nan.obj.*non-finite"):
        build_dataset(tmp_path / "out", profile="quick", objects=[], extra_meshes={"nan": bad},
                      progress=False)


def test_reference_preparation_component_subdivide_decimate(tmp_path):
    big = trimesh.creation.icosphere(subdivisions=2, radius=2.0)  # 320 faces
    small = trimesh.creation.icosphere(subdivisions=1, radius=0.5)  # 80 faces
    small.vertices += [10.0, 0, 0]
    src = tmp_path / "two.obj"
    trimesh.util.concatenate([small, big]).export(src)
    spec = ObjectSpec("two", "two.obj", src, faces=1000, subdivide=1, component="largest")
    mesh, prep = prepare_reference(spec)
    # largest component (320 faces) -> one midpoint subdivision (1280) -> decimated to 1000
    assert prep == {"decimated": True, "remesh": None} and len(mesh.faces) == 1000 and mesh.is_watertight
    assert np.linalg.norm(mesh.vertices, axis=1).max() < 2.1  # the small sphere (at x=10) is gone
    as_is = prepare_reference(ObjectSpec("two", "two.obj", src, faces=None))
    assert as_is[1]["decimated"] is False and len(as_is[0].faces) == 400


@pytest.mark.slow
def test_a_distortion_kind_of_ones_own_is_a_registration_and_a_manifest_entry(tmp_path):
    """distortions.register + a `kinds:` entry: the kind is built beside the seven, by two
    worker processes (the registered function reaches them by value), its parameters checked
    like the others'."""
    lift = 1.0   # a closure: only pickling by value brings it to a worker

    def inflate(mesh, rng, percent):
        """Every vertex moved along its normal by percent % of the mesh scale."""
        scale = distortions.mesh_scale(mesh) * percent / 100 * lift
        return trimesh.Trimesh(mesh.vertices + scale * mesh.vertex_normals, mesh.faces,
                               process=False)

    saved = dict(distortions.DISTORTIONS)
    try:
        distortions.register("inflate", inflate, summary="moved along the normals", parameters={
            "percent": distortions.Param(float, "positive", "offset, percent of A")})
        with pytest.raises(ValueError, match="'impulse' is already registered"):
            distortions.register("impulse", inflate, summary="x", parameters={})
        doc = yaml.safe_load(default_manifest_path().read_text())
        doc["kinds"]["inflate"] = {"levels": {lv: {"percent": 0.5 * lv} for lv in (1, 2, 3, 4)}}
        doc["profiles"]["quick"]["objects"] = ["airplane"]
        manifest = tmp_path / "manifest.yaml"
        manifest.write_text(yaml.safe_dump(doc))
        out = build_dataset(tmp_path / "ds", manifest=manifest, profile="quick", jobs=2,
                            progress=False)
        ds = Dataset(out)
        kinds = list(dict.fromkeys(m.kind for m in ds.meshes))
        assert kinds == list(distortions.KINDS) + ["inflate"] and len(ds.meshes) == 32
        reference = load_mesh(ds.reference_path("airplane"))
        for level in (1, 4):
            made = load_mesh(out / "distorted" / f"airplane_inflate_{level}.ply")
            expected = inflate(reference, None, 0.5 * level)
            np.testing.assert_allclose(made.vertices, expected.vertices, rtol=0, atol=1e-12)
        doc["kinds"]["inflate"]["levels"][2] = {"percent": -1}
        manifest.write_text(yaml.safe_dump(doc))
        with pytest.raises(Exception, match=r"kinds\.inflate\.levels\.2\.percent: expected a "
                                            r"number > 0"):
            build_dataset(tmp_path / "ds2", manifest=manifest, profile="quick", jobs=1,
                          progress=False)
    finally:
        distortions.DISTORTIONS.clear()
        distortions.DISTORTIONS.update(saved)
