"""``shape-grading build``: generate the dataset of docs/formats.md from a manifest profile.

Output: ``OUT/reference/{object}.ply``, ``OUT/distorted/{object}_{kind}_{level}.ply`` and
``OUT/dataset.json`` (format in :mod:`shape_grading.dataset.reader`). Every file is written atomically.

Determinism: the mesh ``{object}_{kind}_{level}`` draws from its own random stream, seeded with
the manifest seed and the sha256 of the mesh name (:func:`stream_seed`), so a mesh does not depend
on which other meshes are built, in which order, or by how many processes.

Quality (:mod:`shape_grading.dataset.quality`): every reference is prepared (optionally remeshed,
:mod:`shape_grading.dataset.remesh`) and checked by the quality gates before anything is written, so a
refused build leaves no folder; every mesh's quality record goes into ``dataset.json``.
A remeshed reference is prepared in a new process of its own with one BLAS/OpenMP thread
(:func:`shape_grading.executors.fresh_processes`), whatever ``jobs``, the caller's thread
settings or what the calling process did before; the remesher is given every one of its settings,
since pymeshlab would fill an omitted one from its state (docs/dataset-quality.md, "Same dataset
every time").

Resuming: each output carries a recipe key (sha256 of its inputs: parameters, reference hash,
seed, software versions). Finished outputs are journaled in ``OUT/.build-journal.json`` as they
complete; a rerun skips every output whose key and file hash still match and redoes the rest.
``dataset.json`` is written at the end, and the journal removed.
"""
from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import sys
from concurrent.futures import Executor, as_completed
from pathlib import Path
from typing import Iterable, Mapping

import numpy as np
import trimesh
from tqdm import tqdm

import distortions
from distortions.resample import decimate

from .reader import FORMAT, mesh_name
from ..errors import ShapeGradingError
from ..executors import fresh_processes, local_executor
from ..fileio import sha256_file, write_json
from .manifest import ManifestError, ObjectSpec, Recipe, resolve
from ..meshio import load_mesh, save_ply, validate
from ..versions import versions
from .quality import QualityError, failed_gates, mesh_quality
from .remesh import remesh

JOURNAL = ".build-journal.json"
_VERSIONED = ("shape-grading", "numpy", "scipy", "trimesh", "pymeshlab", "fast-simplification")


def software_versions() -> dict[str, str]:
    """Versions that can change the output bytes (part of every recipe key)."""
    return versions(_VERSIONED, missing="not installed")


def stream_seed(seed: int, name: str) -> list[int]:
    """Entropy of the random stream of mesh ``name``: the seed, then sha256(name) as 8 uint32."""
    words = np.frombuffer(hashlib.sha256(name.encode("utf-8")).digest(), dtype="<u4")
    return [int(seed)] + [int(w) for w in words]


def content_key(value) -> str:
    """sha256 of a JSON-ready value in canonical form (sorted keys, no spaces)."""
    return hashlib.sha256(json.dumps(value, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


# --- the two kinds of work, run in the main process or in pool workers -------------------------

def prepare_reference(spec: ObjectSpec) -> tuple[trimesh.Trimesh, dict]:
    """Load an object's source and prepare it (component, subdivide, remesh, faces); return
    (mesh, {"decimated": bool, "remesh": search record or None})."""
    mesh = load_mesh(spec.path)
    if spec.component == "largest":
        parts = mesh.split(only_watertight=False)
        biggest = max(range(len(parts)), key=lambda i: (len(parts[i].faces), -i))
        mesh = validate(parts[biggest].vertices, parts[biggest].faces, source=str(spec.path))
    for _ in range(spec.subdivide):
        v, f = trimesh.remesh.subdivide(mesh.vertices, mesh.faces)
        mesh = validate(v, f, source=str(spec.path))
    searched = None
    if spec.remesh is not None:
        remeshed, searched = remesh(mesh, name=spec.name, **spec.remesh)
        mesh = validate(remeshed.vertices, remeshed.faces, source=str(spec.path))
    decimated = spec.faces is not None and len(mesh.faces) > spec.faces
    if decimated:
        small = decimate(mesh, spec.faces)
        mesh = validate(small.vertices, small.faces, source=str(spec.path))
    return mesh, {"decimated": decimated, "remesh": searched}


def _prepare(spec: ObjectSpec) -> dict:
    """A prepared reference, not yet written: its arrays, preparation record and quality."""
    mesh, record = prepare_reference(spec)
    return {"arrays": (mesh.vertices, mesh.faces), "vertices": len(mesh.vertices),
            "faces": len(mesh.faces), **record, "quality": mesh_quality(mesh)}


def reference_executor(specs: list[ObjectSpec], jobs: int, pool=None):
    """Where references are prepared: a remeshed one in a new process of its own with one thread
    (module docstring), others in ``pool`` (None: in this process)."""
    if any(spec.remesh for spec in specs):
        return fresh_processes(min(jobs, len(specs)))
    return contextlib.nullcontext(pool)


def prepare_references(profile: str = "default", objects: Iterable[str] | None = None,
                       jobs: int = 1, manifest: str | Path | None = None) -> dict[str, dict]:
    """The references of a profile as ``build`` prepares them, without writing anything: object
    name → {"arrays": (vertices, faces), "vertices", "faces", "decimated", "remesh", "quality"}."""
    specs = resolve(manifest, profile, objects).objects
    with reference_executor(specs, jobs) as pool:
        if pool is None:
            return {spec.name: _prepare(spec) for spec in specs}
        futures = {spec.name: pool.submit(_prepare, spec) for spec in specs}
        return {name: future.result() for name, future in futures.items()}


def _check_gates(recipe: Recipe, refs: dict[str, dict]) -> list[str]:
    """Warnings for the accepted failed gates; raise QualityError (one line per refused gate)."""
    refused, warnings = [], []
    for spec in recipe.objects:
        for gate, problem in failed_gates(refs[spec.name]["quality"]).items():
            if gate in spec.accept:
                warnings.append(f"{spec.name}: quality gate '{gate}' failed (accepted): {problem}")
            elif spec.user:
                refused.append(f"--mesh {spec.name}: quality gate '{gate}' failed: {problem}")
            else:
                refused.append(f"{spec.name}: quality gate '{gate}' failed: {problem}; fix the "
                               f"source or add {gate} to objects.{spec.name}.accept in "
                               f"{recipe.manifest_name}")
    if refused:
        raise QualityError("\n".join(refused))
    return warnings


def make_distorted(task: dict) -> dict:
    """Worker task: write one distorted mesh; ``task`` has ``reference`` (path), ``kind``,
    ``level``, ``seed``, ``params``, ``name``, ``out`` (path) and ``distortion`` (a registered
    kind pickled by value, None for a built-in one). Returns its dataset record
    fields (vertices, faces, noop, sha256, quality)."""
    distortions.restore(task.get("distortion"))
    reference = load_mesh(task["reference"])
    result = distortions.apply(reference, task["kind"], task["level"], task["seed"], task["params"])
    noop = bool(result.metadata.get("noop", False))
    mesh = validate(result.vertices, result.faces, source=task["name"])
    save_ply(mesh, task["out"])
    return {"vertices": len(mesh.vertices), "faces": len(mesh.faces), "noop": noop,
            "sha256": sha256_file(task["out"]), "quality": mesh_quality(mesh)}


# --- bookkeeping ---------------------------------------------------------------------------

def _previous_records(out: Path) -> dict[str, dict]:
    """Records of earlier runs (dataset.json, then the journal), by output path."""
    records: dict[str, dict] = {}
    for file in (out / "dataset.json", out / JOURNAL):
        try:
            info = json.loads(file.read_text())
        except (OSError, ValueError):
            continue
        for rec in list(info.get("objects", {}).values()) + list(info.get("meshes", [])):
            if isinstance(rec, dict) and "path" in rec and "key" in rec:
                records[rec["path"]] = rec
    return records


def _still_valid(out: Path, rec: dict | None, key: str) -> bool:
    if rec is None or rec.get("key") != key or "quality" not in rec:
        return False
    path = out / rec["path"]
    return path.is_file() and sha256_file(path) == rec.get("sha256")


def _run(pool: Executor | None, calls: list[tuple], on_done, desc: str, progress: bool) -> None:
    """Run ``fn(*args)`` for each ``(label, fn, args)``; ``on_done(label, result)`` as each ends."""
    bar = tqdm(total=len(calls), desc=desc, unit="mesh", file=sys.stderr, disable=not progress)
    try:
        if pool is None:
            for label, fn, args in calls:
                on_done(label, labelled_call(label, fn, args))
                bar.update()
            return
        futures = {pool.submit(labelled_call, label, fn, args): label for label, fn, args in calls}
        try:
            for future in as_completed(futures):
                on_done(futures[future], future.result())
                bar.update()
        except BaseException:
            for future in futures:
                future.cancel()  # finished work stays journaled
            raise
    finally:
        bar.close()


def labelled_call(label: str, fn, args):
    """``fn(*args)``; an error from deep inside a mesh library becomes a ShapeGradingError naming
    ``label`` (the output it was making)."""
    try:
        return fn(*args)
    except ShapeGradingError:
        raise
    except Exception as exc:  # a failure deep inside a mesh library: say which output it was
        raise ShapeGradingError(f"{label}: failed ({type(exc).__name__}: {exc})") from exc


# --- the build -----------------------------------------------------------------------------

def build_dataset(
    out: str | Path,
    manifest: str | Path | None = None,
    profile: str = "default",
    objects: Iterable[str] | None = None,
    extra_meshes: Mapping[str, str | Path] | Iterable[tuple[str, str | Path]] | None = None,
    jobs: int = 1,
    progress: bool = True,
    pool: Executor | None = None,
) -> Path:
    """Build (or finish building) the dataset of ``profile`` into ``out``; return ``out``.

    The manifest and every input file are checked first (``ManifestError``); then every reference
    is prepared and must pass the quality gates (``QualityError``) before anything is written;
    then the 28 distorted meshes per object. ``jobs > 1`` uses a process pool (or ``pool``, a
    running executor of ``jobs`` workers) with the same result.
    """
    recipe = resolve(manifest, profile, objects, extra_meshes)
    if jobs < 1:
        raise ManifestError(f"--jobs must be at least 1, got {jobs}")
    out = Path(out)
    for stale in [*out.glob("reference/.*.tmp"), *out.glob("distorted/.*.tmp"), *out.glob(".*.tmp")]:
        stale.unlink()  # temporaries of a killed run (files are renamed into place when complete)
    software = software_versions()
    previous = _previous_records(out)
    done: dict[str, dict] = {}  # output path -> record, for everything finished
    journal_base = {"format": FORMAT, "complete": False}

    def finish(record: dict) -> None:
        done[record["path"]] = record
        write_json(out / JOURNAL, {**journal_base, "meshes": sorted(done.values(), key=lambda r: r["path"])})

    def run(stage: str, todo: dict[str, tuple[dict, tuple]], on_done, pool) -> None:
        calls = [(rel, fn_args[0], fn_args[1:]) for rel, (_, fn_args) in todo.items()]
        _run(pool, calls, lambda rel, res: on_done({**todo[rel][0], **res}), stage, progress)

    with contextlib.ExitStack() as stack:
        if pool is None and jobs > 1:
            pool = stack.enter_context(local_executor(jobs))
        prepared: dict[str, dict] = {}
        references = _reference_work(out, recipe, software, previous, done)
        specs = [spec for record, (_, spec) in references.values()]
        with reference_executor(specs, jobs, pool) as reference_pool:
            run("references", references, lambda rec: prepared.__setitem__(rec["path"], rec),
                reference_pool)
        gate_warnings = _check_gates(recipe, {r["object"]: r for r in [*done.values(), *prepared.values()]})
        out.mkdir(parents=True, exist_ok=True)  # only now: a refused build leaves no folder
        for rel, record in prepared.items():
            vertices, faces = record.pop("arrays")
            save_ply(trimesh.Trimesh(vertices, faces, process=False), out / rel)
            finish({**record, "sha256": sha256_file(out / rel)})
        run("distorted", _distorted_work(out, recipe, software, previous, done), finish, pool)

    info = _dataset_info(recipe, software, done, gate_warnings)
    for warning in info["warnings"]:
        tqdm.write(f"warning: {warning}", file=sys.stderr)
    write_json(out / "dataset.json", info)
    (out / JOURNAL).unlink(missing_ok=True)
    return out


def _reference_work(out, recipe, software, previous, done) -> dict[str, tuple[dict, tuple]]:
    """References still to make: output path -> (record so far, (function, *args)).

    Up-to-date ones from an earlier run go straight into ``done``."""
    todo = {}
    for spec in recipe.objects:
        rel = f"reference/{spec.name}.ply"
        key = content_key({"source_sha256": sha256_file(spec.path), "prepare": spec.to_json(),
                           "software": software})
        if _still_valid(out, previous.get(rel), key):
            done[rel] = previous[rel]
            continue
        record = {"object": spec.name, "path": rel, "key": key, "source": spec.source,
                  "prepare": spec.to_json()}
        todo[rel] = (record, (_prepare, spec))
    return todo


def _distorted_work(out, recipe, software, previous, done) -> dict[str, tuple[dict, tuple]]:
    """Distorted meshes still to make, as :func:`_reference_work` (needs the references done)."""
    todo = {}
    for spec in recipe.objects:
        ref = done[f"reference/{spec.name}.ply"]
        for kind in recipe.params:
            for level in distortions.LEVELS:
                name = mesh_name(spec.name, kind, level)
                rel = f"distorted/{name}.ply"
                params = recipe.params[kind][level]
                key = content_key({"name": name, "params": params, "seed": recipe.seed,
                                   "reference_sha256": ref["sha256"], "software": software})
                if _still_valid(out, previous.get(rel), key):
                    done[rel] = previous[rel]
                    continue
                record = {"name": name, "object": spec.name, "kind": kind, "level": level,
                          "params": params, "path": rel, "key": key}
                task = {"reference": str(out / ref["path"]), "out": str(out / rel), "name": name,
                        "kind": kind, "level": level, "params": params,
                        "seed": stream_seed(recipe.seed, name),
                        "distortion": distortions.bundle(kind)}  # a registered kind, by value
                todo[rel] = (record, (make_distorted, task))
    return todo


def _dataset_info(recipe: Recipe, software: dict, done: dict[str, dict],
                  gate_warnings: list[str]) -> dict:
    objects = {s.name: done[f"reference/{s.name}.ply"] for s in recipe.objects}
    meshes = [done[f"distorted/{mesh_name(s.name, k, lv)}.ply"]
              for s in recipe.objects for k in recipe.params for lv in distortions.LEVELS]
    warnings = gate_warnings + [
        f"{m['name']}: reference has {objects[m['object']]['faces']} faces, at or below the "
        f"target {m['params']['faces']}; the mesh is an unchanged copy (noop)"
        for m in meshes if m["noop"]]
    warnings += [f"{m['name']}: {problem}; the spectral metrics will refuse it"
                 for m in meshes for gate, problem in failed_gates(m["quality"]).items()
                 if gate == "vertices"]
    return {"format": FORMAT, "source": "build", "profile": recipe.profile, "seed": recipe.seed,
            "manifest": recipe.to_json(), "software": software, "objects": objects,
            "meshes": meshes, "warnings": warnings}


# --- command line ----------------------------------------------------------------------------

def name_value(text: str, what: str = "VALUE") -> tuple[str, str]:
    """``NAME=VALUE`` of an option (``what`` names the value in the error) → (name, value)."""
    name, sep, value = text.partition("=")
    if not sep or not name or not value:
        raise argparse.ArgumentTypeError(f"expected NAME={what}, got {text!r}")
    return name, value


def _mesh_option(text: str) -> tuple[str, str]:
    return name_value(text, "PATH")


def add_selection_arguments(parser: argparse.ArgumentParser) -> None:
    """``--objects`` and ``--mesh`` (shared by ``build`` and ``run``); see :func:`selection`."""
    parser.add_argument("--objects", default=None,
                        help="comma-separated subset of the profile's objects and --mesh names "
                        "(default: all; --mesh objects are always built)")
    parser.add_argument("--mesh", action="append", type=_mesh_option, default=[], metavar="NAME=PATH",
                        help="add your own reference mesh as object NAME (repeatable; used as is, "
                        "checked by the quality gates)")


def selection(args: argparse.Namespace) -> dict:
    """The ``objects`` and ``extra_meshes`` arguments of :func:`build_dataset` from the options."""
    objects = [o.strip() for o in args.objects.split(",") if o.strip()] if args.objects else None
    return {"objects": objects, "extra_meshes": args.mesh}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``shape-grading build``, added to ``parser``."""
    parser.add_argument("--manifest", type=Path, default=None,
                        help="recipe file (default: the data_manifest.yaml shipped with the package)")
    parser.add_argument("--profile", default="default",
                        help="profile of the manifest (default, quick, paper, ...)")
    parser.add_argument("--out", type=Path, default=None, help="dataset folder (default: out/PROFILE)")
    add_selection_arguments(parser)
    parser.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")


def main(args: argparse.Namespace) -> int:
    """``shape-grading build`` with the parsed ``args``; returns the exit status."""
    out = args.out if args.out is not None else Path("out") / args.profile
    build_dataset(out, manifest=args.manifest, profile=args.profile, jobs=args.jobs,
                  **selection(args))
    print(out / "dataset.json")
    return 0
