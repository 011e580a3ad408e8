"""Reference preparation and mesh quality: remesh step, quality record, gates, own meshes."""
import collections
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
import trimesh
import yaml

from shape_grading.dataset.build import build_dataset
from shape_grading.cli import main as cli_main
from shape_grading.dataset.manifest import ManifestError, default_manifest_path, pymeshlab_samples, resolve
from shape_grading.meshio import load_mesh
from shape_grading.dataset.quality import GATES, QualityError, failed_gates, mesh_quality, table
from shape_grading.dataset.remesh import remesh
from metrics.laplacian import laplacian
from metrics.spectrum import MAX_VERTICES_ENV

ROOT = Path(__file__).resolve().parents[1]


def _manifest(tmp_path, objects: dict) -> str:
    """A copy of the repository manifest whose only profile ``t`` builds ``objects``, with the
    Poisson reconstructions at depth 4 (these tests are about the references; depth 6 would
    be half of their time)."""
    doc = yaml.safe_load(default_manifest_path().read_text())
    doc["objects"] = objects
    for level in doc["kinds"]["poissonReconNoise"]["levels"].values():
        level["depth"] = 4
    doc["profiles"] = {"t": {"objects": list(objects)}}
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump(doc))
    return str(path)


def _sliver_sphere() -> trimesh.Trimesh:
    """Closed icosphere whose face (a, b, c) is split 1→3 at a point 1e-9 off the edge ab:
    face (a, b, m) is a sliver, the mesh stays closed, manifold and connected."""
    s = trimesh.creation.icosphere(subdivisions=3)
    a, b, c = s.faces[0]
    mid = (s.vertices[a] + s.vertices[b]) / 2
    m = mid + 1e-9 * (s.vertices[c] - mid)
    v = np.vstack([s.vertices, m])
    k = len(s.vertices)
    f = np.vstack([s.faces[1:], [[a, b, k], [b, c, k], [c, a, k]]])
    return trimesh.Trimesh(v, f, process=False)


def _two_spheres_on_one_edge() -> trimesh.Trimesh:
    """An icosphere and its copy turned 180° about one of its edges, sharing that edge's two
    vertices: the edge is used by four faces (closed, connected, not edge-manifold)."""
    a = trimesh.creation.icosphere(subdivisions=3)
    p, q = a.edges_unique[0]
    turn = trimesh.transformations.rotation_matrix(np.pi, a.vertices[q] - a.vertices[p], a.vertices[p])
    b = trimesh.transform_points(a.vertices, turn)
    index = np.arange(len(a.vertices)) + len(a.vertices)
    index[[p, q]] = [p, q]  # the copy's p and q are the original's
    return trimesh.Trimesh(np.vstack([a.vertices, b]), np.vstack([a.faces, index[a.faces]]),
                           process=False)


def _failing(gate: str) -> trimesh.Trimesh:
    ball = trimesh.creation.icosphere(subdivisions=3)  # 642 vertices
    if gate == "closed":
        return trimesh.Trimesh(ball.vertices, ball.faces[1:], process=False)
    if gate == "components":
        other = ball.copy()
        other.vertices += [5.0, 0, 0]
        return trimesh.util.concatenate([ball, other])
    if gate == "degenerate":
        return _sliver_sphere()
    if gate == "manifold":
        return _two_spheres_on_one_edge()
    return ball  # "vertices": fails with the limit set to 100


# --- the record ----------------------------------------------------------------------------

def test_quality_of_a_regular_octahedron_by_hand():
    v = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    f = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5],
                  [0, 3, 5]])
    q = mesh_quality(trimesh.Trimesh(v, f, process=False))
    # edge s = √2, all angles 60°: cot = 1/√3, w_ij = 1/√3, A_i = 4·(√3/4·s²)/3 = s²/√3, 4 neighbours
    # L_ii = 4·w/A = 4/s² = 2, so the bound 2·max L_ii = 4
    assert q["vertices"] == 6 and q["faces"] == 8 and q["components"] == 1
    assert q["closed"] and q["edge_manifold"] and q["boundary_edges"] == 0
    assert q["min_angle_deg"] == pytest.approx(60.0)
    assert q["min_area_ratio"] == pytest.approx(1.0)
    assert q["eigenvalue_bound"] == pytest.approx(4.0)


def _independent(mesh: trimesh.Trimesh) -> dict:
    """Law of cosines, Heron's formula, counted edges, trimesh's own component labelling."""
    tri = mesh.vertices[mesh.faces]
    la, lb, lc = (np.linalg.norm(tri[:, (i + 1) % 3] - tri[:, (i + 2) % 3], axis=1) for i in range(3))
    angles = [np.arccos(np.clip((y**2 + z**2 - x**2) / (2 * y * z), -1, 1))
              for x, y, z in ((la, lb, lc), (lb, lc, la), (lc, la, lb))]
    s = (la + lb + lc) / 2
    heron = np.sqrt(np.maximum(s * (s - la) * (s - lb) * (s - lc), 0))
    uses = collections.Counter(tuple(sorted(e)) for face in mesh.faces.tolist()
                               for e in ((face[0], face[1]), (face[1], face[2]), (face[2], face[0])))
    labels = trimesh.graph.connected_component_labels(mesh.edges_unique, node_count=len(mesh.vertices))
    return {"min_angle_deg": np.degrees(np.min(angles)), "min_area_ratio": heron.min() / heron.mean(),
            "boundary_edges": sum(n == 1 for n in uses.values()),
            "nonmanifold_edges": sum(n > 2 for n in uses.values()),
            "components": len(set(labels))}


def test_quality_record_of_every_quick_mesh_matches_independent_values(quick_dataset):
    info = json.loads((quick_dataset / "dataset.json").read_text())
    records = [(quick_dataset / r["path"], r) for r in [*info["objects"].values(), *info["meshes"]]]
    assert len(records) == 58
    for path, rec in records:
        mesh, q = load_mesh(path), rec["quality"]
        expected = _independent(mesh)
        assert (q["vertices"], q["faces"]) == (len(mesh.vertices), len(mesh.faces)), path.name
        for key in ("boundary_edges", "nonmanifold_edges", "components"):
            assert q[key] == expected[key], (path.name, key)
        assert q["closed"] == (expected["boundary_edges"] == 0)
        assert q["edge_manifold"] == (expected["nonmanifold_edges"] == 0)
        assert q["min_angle_deg"] == pytest.approx(expected["min_angle_deg"], abs=1e-5), path.name
        assert q["min_area_ratio"] == pytest.approx(expected["min_area_ratio"], rel=1e-4, abs=1e-12)
    # seed §2: the bound holds every eigenvalue (dense solve of the 402-vertex references)
    for obj, rec in info["objects"].items():
        mesh = load_mesh(quick_dataset / rec["path"])
        lam = np.linalg.eigvalsh(laplacian(mesh, "cotan").toarray())
        assert lam.max() <= rec["quality"]["eigenvalue_bound"] * (1 + 1e-12)
        assert rec["quality"]["eigenvalue_bound"] < 4 * lam.max()  # and is not far above it
    rows = table(info)
    assert list(rows["mesh"][:2]) == ["airplane", "bone"] and len(rows) == 2 + 7


# --- remeshing -----------------------------------------------------------------------------

def test_remesh_lands_within_three_percent_and_is_deterministic():
    bone = load_mesh(pymeshlab_samples() / "bone.ply")
    for target in (500, 1200):
        mesh, record = remesh(bone, target, name="bone")
        again, _ = remesh(bone, target, name="bone")
        assert abs(len(mesh.vertices) - target) <= 0.03 * target
        assert record["vertices"] == len(mesh.vertices) and record["target"] == target
        assert record["tries"][-1][1] == len(mesh.vertices) or len(record["tries"]) == 8
        assert np.array_equal(mesh.vertices, again.vertices) and np.array_equal(mesh.faces, again.faces)
        q = mesh_quality(mesh)
        assert q["closed"] and q["edge_manifold"] and q["components"] == 1 and q["min_angle_deg"] > 10


# One remeshing of the bone (one pass, ~300 vertices) in a new process: its sha256, then, after
# a call of the remesher with other settings in that process, the sha256 of the same remeshing.
_REMESH_TWICE = """
import hashlib, math
import numpy as np, pymeshlab
from shape_grading.dataset.manifest import pymeshlab_samples
from shape_grading.dataset.remesh import remesh_once
from shape_grading.meshio import load_mesh
bone = load_mesh(pymeshlab_samples() / "bone.ply")
length = math.sqrt(2 * bone.area / (math.sqrt(3) * 300))
def digest():
    m = remesh_once(bone, length, 90.0, 1)
    return hashlib.sha256(m.vertices.tobytes() + m.faces.astype("<i4").tobytes()).hexdigest()
first = digest()
ms = pymeshlab.MeshSet()
ms.add_mesh(pymeshlab.Mesh(np.asarray(bone.vertices), np.asarray(bone.faces, np.int32)))
ms.meshing_isotropic_explicit_remeshing(iterations=2, featuredeg=30.0, checksurfdist=False,
                                        smoothflag=False, targetlen=pymeshlab.PureValue(length))
print(first, digest())
"""


@pytest.mark.slow
def test_remesh_does_not_depend_on_pymeshlabs_remembered_or_uninitialised_settings():
    """pymeshlab fills an omitted remesher setting with its last value in the process and, before
    the first call, the surface-distance check with whatever the heap held. glibc's
    MALLOC_PERTURB_ sets those bytes: 255 fills new blocks with zeros, 1 with 0xfe."""
    def run(perturb: int) -> list[str]:
        env = {**os.environ, "MALLOC_PERTURB_": str(perturb), "OMP_NUM_THREADS": "1"}
        done = subprocess.run([sys.executable, "-c", _REMESH_TWICE], env=env, cwd=ROOT,
                              capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        return done.stdout.split()
    zeros, ones = run(255), run(1)
    assert len(zeros) == 2 and zeros == ones and len(set(zeros)) == 1


@pytest.mark.slow
def test_remeshed_build_is_byte_identical(tmp_path):
    manifest = _manifest(tmp_path, {"bone": {"source": "pymeshlab:bone.ply",
                                             "remesh": {"vertices": 400}}})
    first = build_dataset(tmp_path / "a", manifest=manifest, profile="t", progress=False)
    second = build_dataset(tmp_path / "b", manifest=manifest, profile="t", progress=False)
    info = json.loads((first / "dataset.json").read_text())
    rec = info["objects"]["bone"]
    assert abs(rec["vertices"] - 400) <= 12 and rec["remesh"]["vertices"] == rec["vertices"]
    assert rec["prepare"]["remesh"] == {"vertices": 400}
    for path in sorted(p.relative_to(first) for p in first.rglob("*") if p.is_file()):
        assert (first / path).read_bytes() == (second / path).read_bytes(), path


def test_remesh_settings_are_validated_and_merged_by_overrides(tmp_path):
    doc = yaml.safe_load(default_manifest_path().read_text())
    doc["objects"] = {"cow": {"source": "pymeshlab:cow.obj",
                              "remesh": {"vertices": 3000, "feature_angle": 60}}}
    doc["profiles"] = {"big": {"objects": ["cow"], "overrides": {"objects": {
        "cow": {"remesh": {"vertices": 9000}}}}},
        "off": {"objects": ["cow"], "overrides": {"objects": {"cow": {"remesh": None}}}}}
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump(doc))
    assert resolve(path, "big").objects[0].remesh == {"vertices": 9000, "feature_angle": 60}
    assert resolve(path, "off").objects[0].remesh is None
    paper = {s.name: s.remesh for s in resolve(profile="paper").objects}
    assert paper == {name: {"vertices": 9000} for name in ("airplane", "bunny", "cow", "bone")}
    doc["objects"]["cow"]["remesh"] = {"vertex": 3000}
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ManifestError, match=r"m.yaml: objects.cow.remesh.vertex: unknown key"):
        resolve(path, "big")
    doc["objects"]["cow"] = {"source": "pymeshlab:cow.obj", "accept": ["closed", "shiny"]}
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ManifestError, match=r"objects.cow.accept: expected a list of gates"):
        resolve(path, "off")


# --- gates ---------------------------------------------------------------------------------

@pytest.mark.parametrize("gate", GATES)
def test_each_gate_refuses_a_mesh_made_to_fail_it(gate, tmp_path, monkeypatch):
    monkeypatch.setenv(MAX_VERTICES_ENV, "100" if gate == "vertices" else "20000")
    _failing(gate).export(tmp_path / "x.ply")
    q = mesh_quality(load_mesh(tmp_path / "x.ply"))
    assert list(failed_gates(q)) == [gate]  # the mesh fails this gate only
    manifest = _manifest(tmp_path, {"x": {"source": "x.ply"}})
    out = tmp_path / "new" / "out"
    with pytest.raises(QualityError) as refused:
        build_dataset(out, manifest=manifest, profile="t", progress=False)
    message = str(refused.value)
    assert "\n" not in message and message.startswith(f"x: quality gate '{gate}' failed: ")
    assert "objects.x.accept" in message
    assert not (tmp_path / "new").exists()  # a refused build leaves no folder behind


@pytest.mark.slow
def test_accept_lets_the_failed_gates_through_with_warnings(tmp_path, monkeypatch):
    monkeypatch.setenv(MAX_VERTICES_ENV, "100")
    gates = ("closed", "manifold", "components", "degenerate")
    for gate in gates:
        _failing(gate).export(tmp_path / f"{gate}.ply")
    objects = {gate: {"source": f"{gate}.ply", "accept": [gate, "vertices"]} for gate in gates}
    out = build_dataset(tmp_path / "out", manifest=_manifest(tmp_path, objects), profile="t",
                        progress=False)
    warnings = json.loads((out / "dataset.json").read_text())["warnings"]
    for gate in gates:
        assert sum(w.startswith(f"{gate}: quality gate '{gate}' failed (accepted): ")
                   for w in warnings) == 1
        assert sum(w.startswith(f"{gate}: quality gate 'vertices' failed (accepted): ")
                   for w in warnings) == 1
    assert any("poissonReconNoise levels are meaningless" in w for w in warnings)


# --- own meshes (--mesh) -------------------------------------------------------------------

def test_own_mesh_above_the_vertex_limit_is_refused_at_build_time(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv(MAX_VERTICES_ENV, raising=False)
    trimesh.creation.icosphere(subdivisions=6).export(tmp_path / "big.ply")  # 40962 vertices
    out = tmp_path / "out"
    code = cli_main(["build", "--mesh", f"big={tmp_path / 'big.ply'}", "--objects", "big",
                     "--out", str(out)])
    err = [line for line in capsys.readouterr().err.splitlines() if "error" in line]
    assert code == 2 and len(err) == 1
    assert "--mesh big: quality gate 'vertices' failed: 40962 vertices" in err[0]
    assert "limit 20000" in err[0] and MAX_VERTICES_ENV in err[0]
    assert not out.exists()


@pytest.mark.slow
def test_only_an_own_mesh_with_objects_and_an_open_mesh_warning(tmp_path, capsys):
    _failing("closed").export(tmp_path / "open.ply")
    out = tmp_path / "out"
    code = cli_main(["build", "--profile", "quick", "--mesh", f"mine={tmp_path / 'open.ply'}",
                     "--objects", "mine", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 0
    info = json.loads((out / "dataset.json").read_text())
    assert list(info["objects"]) == ["mine"] and len(info["meshes"]) == 28
    warning = [w for w in info["warnings"] if w.startswith("mine: quality gate 'closed'")]
    assert len(warning) == 1 and "poissonReconNoise levels are meaningless" in warning[0]
    assert warning[0] in err


def test_run_passes_own_meshes_and_objects_to_build(tmp_path, monkeypatch, capsys):
    import shape_grading.dataset.build as build_module
    from shape_grading.errors import ShapeGradingError

    seen = {}

    def fake_build(out, **kwargs):
        seen.update(kwargs)
        raise ShapeGradingError("stopped after build")

    monkeypatch.setattr(build_module, "build_dataset", fake_build)
    # run binds build_dataset when it is imported: patch its name too, in case an earlier test
    # of this worker imported it already
    import shape_grading.run as run_module
    monkeypatch.setattr(run_module, "build_dataset", fake_build)
    ball = tmp_path / "ball.ply"
    code = cli_main(["run", "--profile", "quick", "--mesh", f"ball={ball}", "--objects", "ball",
                     "--out", str(tmp_path / "run")])
    assert code == 2 and "stopped after build" in capsys.readouterr().err
    assert seen["extra_meshes"] == [("ball", str(ball))] and seen["objects"] == ["ball"]

