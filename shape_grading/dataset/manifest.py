"""``data_manifest.yaml``: load, validate and resolve a profile into a plain build recipe.

Everything is checked before any mesh is touched; a problem raises :class:`ManifestError`
naming the file and the entry, e.g.
``data_manifest.yaml: kinds.impulse.levels.3.sigma: expected a number, got 'abc'``.
The layout of the file is documented in its own header comment.
"""
from __future__ import annotations

import copy
import importlib.util
import re
from importlib import resources
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping

import yaml

from distortions import KINDS, LEVELS, PARAMETERS

from ..errors import ShapeGradingError
from ..fileio import sha256_file
from .quality import GATES

FORMAT = "shape-grading-manifest/1"
PYMESHLAB_PREFIX = "pymeshlab:"
OBJECT_KEYS = {"source", "faces", "subdivide", "component", "remesh", "accept"}
REMESH_KEYS = {"vertices", "feature_angle", "passes"}
# Own meshes (--mesh) are used as they are: a failed gate is a warning, except the vertex limit
# (the spectral metrics would fail on every mesh of the object).
USER_ACCEPT = ("closed", "manifold", "components", "degenerate")
NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9-]*$")


class ManifestError(ShapeGradingError, ValueError):
    """An invalid manifest or build selection; the message names the file and the entry."""


DEFAULT_MANIFEST = "data_manifest.yaml"


def default_manifest_path() -> Path:
    """The ``data_manifest.yaml`` shipped inside this package (package data of
    ``shape_grading.dataset``), found through the package, not the checkout: the same file in an
    installed wheel and in an editable checkout, where the repository's top-level
    ``data_manifest.yaml`` is a symbolic link to it."""
    return Path(str(resources.files(__package__).joinpath(DEFAULT_MANIFEST)))


def pymeshlab_samples() -> Path:
    """Folder of the sample meshes shipped inside the installed pymeshlab wheel."""
    spec = importlib.util.find_spec("pymeshlab")
    if spec is None or spec.origin is None:
        raise ManifestError("pymeshlab is not installed, so 'pymeshlab:' sources are unavailable")
    return Path(spec.origin).parent / "tests" / "sample_meshes"


@dataclass(frozen=True)
class ObjectSpec:
    """One reference object: where it comes from and how it is prepared."""

    name: str
    source: str  # as written: "pymeshlab:FILE", a path relative to the manifest, or a --mesh path
    path: Path  # resolved file
    faces: int | None = None  # decimation target; None = as is
    subdivide: int = 0  # midpoint subdivisions before decimation
    component: str | None = None  # "largest" or None
    remesh: dict | None = None  # {"vertices", "feature_angle", "passes"} or None
    accept: tuple[str, ...] = ()  # quality gates whose failure is only a warning
    user: bool = False  # a --mesh object

    def to_json(self) -> dict:
        """The object's entry as recorded in dataset.json."""
        return {"source": self.source, "faces": self.faces, "subdivide": self.subdivide,
                "component": self.component, "remesh": self.remesh, "accept": list(self.accept)}


@dataclass(frozen=True)
class Recipe:
    """A resolved profile: what ``build`` makes. ``params[kind][level]`` is a plain dict."""

    manifest_name: str
    manifest_sha256: str
    profile: str
    seed: int
    objects: tuple[ObjectSpec, ...]
    params: dict[str, dict[int, dict[str, float]]]
    overrides: dict  # the profile's overrides as written (recorded in dataset.json)
    measure: dict = field(default_factory=dict)  # the profile's metric settings (``measure``)

    def to_json(self) -> dict:
        """JSON-ready form without absolute paths (for ``dataset.json``)."""
        return {
            "file": self.manifest_name,
            "sha256": self.manifest_sha256,
            "profile": self.profile,
            "seed": self.seed,
            "objects": {o.name: o.to_json() for o in self.objects},
            "kinds": {k: {str(lv): p for lv, p in levels.items()} for k, levels in self.params.items()},
            "overrides": self.overrides,
            "measure": self.measure,
        }


class Checker:
    """Validation helpers that prefix every message with the file and the entry path."""

    def __init__(self, file: Path):
        self.file = file

    def fail(self, where: str, problem: str):
        """Raise a ManifestError naming the file, the place in it and the problem."""
        raise ManifestError(f"{self.file.name}: {where}: {problem}" if where else f"{self.file.name}: {problem}")

    def mapping(self, value, where: str) -> Mapping:
        """``value`` if it is a mapping, else a ManifestError."""
        if not isinstance(value, Mapping):
            self.fail(where, f"expected a mapping, got {_show(value)}")
        return value

    def number(self, value, where: str, kind: type, domain: str):
        """``value`` as a finite number of ``kind`` in ``domain``, else a ManifestError."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(where, f"expected a number, got {_show(value)}")
        if value != value or value in (float("inf"), float("-inf")):
            self.fail(where, f"expected a finite number, got {value!r}")
        if kind is int and value != int(value):
            self.fail(where, f"expected a whole number, got {value!r}")
        ok = {"positive": value > 0, "nonnegative": value >= 0, "negative": value < 0,
              "percent": 0 < value <= 100}[domain]
        if not ok:
            wanted = {"positive": "> 0", "nonnegative": ">= 0", "negative": "< 0",
                      "percent": "in (0, 100]"}[domain]
            self.fail(where, f"expected a number {wanted}, got {value!r}")
        return int(value) if kind is int else value

    def measure(self, value, where: str) -> dict:
        """A profile's metric settings: ``samples`` (surface samples of the sampled metrics)
        and metric name → {option: whole number > 0}; the names are checked by ``measure``."""
        value = self.mapping(value, where)
        out: dict[str, Any] = {}
        for key, entry in value.items():
            if key == "samples":
                out["samples"] = self.number(entry, f"{where}.samples", int, "positive")
                continue
            options = self.mapping(entry, f"{where}.{key}")
            out[str(key)] = {str(k): self.number(v, f"{where}.{key}.{k}", int, "positive")
                             for k, v in options.items()}
        return out

    def level_params(self, kind: str, level: int, value, where: str, partial: bool) -> dict:
        """One level's parameters of ``kind``, checked against the kind's table (all of them unless
        ``partial``, a profile's override)."""
        value = self.mapping(value, where)
        expected = PARAMETERS[kind]
        unknown = sorted(set(map(str, value)) - set(expected))
        if unknown:
            self.fail(f"{where}.{unknown[0]}", f"unknown parameter of {kind} (expected {', '.join(expected)})")
        missing = [] if partial else [n for n in expected if n not in value]
        if missing:
            self.fail(where, f"missing parameter {missing[0]!r} of {kind}")
        return {n: self.number(value[n], f"{where}.{n}", expected[n].type, expected[n].domain)
                for n in expected if n in value}

    def kinds(self, value, where: str, partial: bool) -> dict[str, dict[int, dict]]:
        """The distortions section: kind → level → parameters, every kind registered and every
        level checked."""
        value = self.mapping(value, where)
        for kind in value:
            if kind not in PARAMETERS:
                self.fail(f"{where}.{kind}", "unknown distortion kind (expected one of "
                          f"{', '.join(PARAMETERS)}; a kind of your own needs "
                          "distortions.register first)")
        if not partial:
            for kind in KINDS:
                if kind not in value:
                    self.fail(where, f"missing distortion kind {kind!r}")
        out: dict[str, dict[int, dict]] = {}
        for kind, entry in value.items():
            entry = self.mapping(entry, f"{where}.{kind}")
            extra = sorted(set(map(str, entry)) - {"levels"})
            if extra:
                self.fail(f"{where}.{kind}.{extra[0]}", "unknown key (expected 'levels')")
            if "levels" not in entry:
                self.fail(f"{where}.{kind}", "missing 'levels'")
            levels = self.mapping(entry["levels"], f"{where}.{kind}.levels")
            parsed: dict[int, dict] = {}
            for key, params in levels.items():
                level = _level(key)
                if level not in LEVELS:
                    self.fail(f"{where}.{kind}.levels.{key}", f"unknown level (expected {', '.join(map(str, LEVELS))})")
                parsed[level] = self.level_params(kind, level, params, f"{where}.{kind}.levels.{key}", partial)
            if not partial:
                for level in LEVELS:
                    if level not in parsed:
                        self.fail(f"{where}.{kind}.levels", f"missing level {level}")
            out[kind] = dict(sorted(parsed.items()))
        return out

    def object_entry(self, value, where: str, partial: bool) -> dict:
        """One object's entry (source and preparation steps), its keys and values checked."""
        value = self.mapping(value, where)
        unknown = sorted(set(map(str, value)) - OBJECT_KEYS)
        if unknown:
            self.fail(f"{where}.{unknown[0]}", f"unknown key (expected {', '.join(sorted(OBJECT_KEYS))})")
        out: dict[str, Any] = {}
        if "source" in value:
            if not isinstance(value["source"], str) or not value["source"]:
                self.fail(f"{where}.source", f"expected a file name, got {_show(value['source'])}")
            out["source"] = value["source"]
        elif not partial:
            self.fail(where, "missing 'source'")
        if value.get("faces") is not None:
            out["faces"] = self.number(value["faces"], f"{where}.faces", int, "positive")
        if "subdivide" in value:
            out["subdivide"] = self.number(value["subdivide"], f"{where}.subdivide", int, "nonnegative")
        if value.get("component") is not None:
            if value["component"] != "largest":
                self.fail(f"{where}.component", f"expected 'largest', got {_show(value['component'])}")
            out["component"] = "largest"
        if "remesh" in value:
            out["remesh"] = self.remesh(value["remesh"], f"{where}.remesh", partial)
        if "accept" in value:
            accept = value["accept"]
            if not isinstance(accept, list) or any(g not in GATES for g in accept):
                self.fail(f"{where}.accept", f"expected a list of gates ({', '.join(GATES)}), "
                                             f"got {_show(accept)}")
            out["accept"] = tuple(g for g in GATES if g in accept)
        return out

    def remesh(self, value, where: str, partial: bool) -> dict | None:
        """``null`` (no remeshing, e.g. in a profile override) or the remeshing parameters."""
        if value is None:
            return None
        value = self.mapping(value, where)
        unknown = sorted(set(map(str, value)) - REMESH_KEYS)
        if unknown:
            self.fail(f"{where}.{unknown[0]}", f"unknown key (expected {', '.join(sorted(REMESH_KEYS))})")
        if "vertices" not in value and not partial:
            self.fail(where, "missing 'vertices'")
        out = {}
        if "vertices" in value:
            out["vertices"] = self.number(value["vertices"], f"{where}.vertices", int, "positive")
        if "feature_angle" in value:
            out["feature_angle"] = self.number(value["feature_angle"], f"{where}.feature_angle",
                                               float, "positive")
        if "passes" in value:
            out["passes"] = self.number(value["passes"], f"{where}.passes", int, "positive")
        return out


def kind_order(kinds) -> list[str]:
    """The built-in kinds in the dataset's order, then registered ones in the manifest's."""
    return [k for k in KINDS if k in kinds] + [k for k in kinds if k not in KINDS]


def _show(value) -> str:
    return f"{value!r}" if isinstance(value, str) else f"{type(value).__name__} {value!r}"


def _level(key) -> int | None:
    if isinstance(key, bool):
        return None
    if isinstance(key, int):
        return key
    if isinstance(key, str) and key.isdigit():
        return int(key)
    return None


def _check_object_name(name: str, where: str, check: Checker) -> None:
    if not isinstance(name, str) or not NAME_PATTERN.match(name):
        check.fail(where, f"object name {name!r} must be letters, digits and '-' (no '_', it separates name parts)")


def load_manifest(path: str | Path | None = None) -> tuple[Path, dict]:
    """Read and fully validate a manifest; return its path and the parsed document."""
    path = Path(path) if path is not None else default_manifest_path()
    if not path.is_file():
        raise ManifestError(f"{path}: manifest not found")
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise ManifestError(f"{path.name}: not valid YAML ({exc})".replace("\n", " ")) from None
    check = Checker(path)
    doc = check.mapping(doc, "")
    unknown = sorted(set(map(str, doc)) - {"format", "seed", "kinds", "objects", "profiles"})
    if unknown:
        check.fail(unknown[0], "unknown top-level key (expected format, seed, kinds, objects, profiles)")
    if doc.get("format", FORMAT) != FORMAT:
        check.fail("format", f"expected {FORMAT!r}, got {_show(doc['format'])}")
    for key in ("seed", "kinds", "objects", "profiles"):
        if key not in doc:
            check.fail("", f"missing top-level key {key!r}")
    seed = check.number(doc["seed"], "seed", int, "nonnegative")
    kinds = check.kinds(doc["kinds"], "kinds", partial=False)
    objects = {}
    for name, entry in check.mapping(doc["objects"], "objects").items():
        _check_object_name(name, f"objects.{name}", check)
        objects[name] = check.object_entry(entry, f"objects.{name}", partial=False)
    profiles = {}
    for name, entry in check.mapping(doc["profiles"], "profiles").items():
        where = f"profiles.{name}"
        entry = check.mapping(entry, where)
        extra = sorted(set(map(str, entry)) - {"objects", "overrides", "measure"})
        if extra:
            check.fail(f"{where}.{extra[0]}", "unknown key (expected objects, overrides, measure)")
        names = entry.get("objects")
        if not isinstance(names, list) or not names:
            check.fail(f"{where}.objects", f"expected a non-empty list of object names, got {_show(names)}")
        for obj in names:
            if obj not in objects:
                check.fail(f"{where}.objects", f"unknown object {obj!r} (defined: {', '.join(objects)})")
        if len(set(names)) != len(names):
            check.fail(f"{where}.objects", "an object is listed twice")
        overrides = check.mapping(entry.get("overrides") or {}, f"{where}.overrides")
        extra = sorted(set(map(str, overrides)) - {"objects", "kinds"})
        if extra:
            check.fail(f"{where}.overrides.{extra[0]}", "unknown key (expected objects, kinds)")
        o_objects = {}
        for obj, o_entry in check.mapping(overrides.get("objects") or {}, f"{where}.overrides.objects").items():
            if obj not in objects:
                check.fail(f"{where}.overrides.objects.{obj}", "unknown object")
            o_objects[obj] = check.object_entry(o_entry, f"{where}.overrides.objects.{obj}", partial=True)
        o_kinds = check.kinds(overrides.get("kinds") or {}, f"{where}.overrides.kinds", partial=True)
        profiles[name] = {"objects": list(names), "overrides": {"objects": o_objects, "kinds": o_kinds},
                          "measure": check.measure(entry.get("measure") or {}, f"{where}.measure")}
    return path, {"seed": seed, "kinds": kinds, "objects": objects, "profiles": profiles}


def _resolve_source(source: str, manifest_dir: Path, where: str, file: Path) -> Path:
    if source.startswith(PYMESHLAB_PREFIX):
        path = pymeshlab_samples() / source[len(PYMESHLAB_PREFIX):]
    else:
        path = Path(source)
        path = path if path.is_absolute() else manifest_dir / path
    if not path.is_file():
        raise ManifestError(f"{file.name}: {where}: file not found: {path}")
    return path


def resolve(
    manifest: str | Path | None = None,
    profile: str = "default",
    objects: Iterable[str] | None = None,
    extra_meshes: Mapping[str, str | Path] | Iterable[tuple[str, str | Path]] | None = None,
) -> Recipe:
    """Resolve ``profile`` of ``manifest`` into a :class:`Recipe`, checking every input file.

    ``objects`` selects a subset of the profile's objects (``None`` = all; it may also name
    ``--mesh`` objects, which are always built). ``extra_meshes`` (name → path, the
    ``--mesh NAME=PATH`` option) adds user objects used as they are (gates: ``USER_ACCEPT``); a
    relative path is taken from the current folder.
    """
    path, doc = load_manifest(manifest)
    check = Checker(path)
    if profile not in doc["profiles"]:
        check.fail("profiles", f"unknown profile {profile!r} (defined: {', '.join(doc['profiles'])})")
    prof = doc["profiles"][profile]
    names = prof["objects"]
    pairs = list(extra_meshes.items() if isinstance(extra_meshes, Mapping) else (extra_meshes or []))
    if objects is not None:
        chosen = list(objects)
        own = [name for name, _ in pairs]
        for obj in chosen:
            if obj not in names and obj not in own:
                check.fail(f"profiles.{profile}.objects", f"--objects: {obj!r} is neither an object of this profile ({', '.join(names)}) nor a --mesh name")
        names = [n for n in names if n in chosen]
    specs = []
    for name in names:
        base, over = doc["objects"][name], prof["overrides"]["objects"].get(name, {})
        entry = {"subdivide": 0, **base, **over}
        if entry.get("remesh") is not None and over.get("remesh") is not None:
            entry["remesh"] = {**(base.get("remesh") or {}), **over["remesh"]}
        if entry.get("remesh") is not None and "vertices" not in entry["remesh"]:
            check.fail(f"profiles.{profile}.overrides.objects.{name}.remesh", "missing 'vertices'")
        where = f"objects.{name}.source"
        specs.append(ObjectSpec(name=name, source=entry["source"],
                                path=_resolve_source(entry["source"], path.parent, where, path),
                                faces=entry.get("faces"), subdivide=entry["subdivide"],
                                component=entry.get("component"), remesh=entry.get("remesh"),
                                accept=entry.get("accept", ())))
    for name, mesh_path in pairs:
        where = f"--mesh {name}={mesh_path}"
        if not isinstance(name, str) or not NAME_PATTERN.match(name):
            raise ManifestError(f"{where}: object name {name!r} must be letters, digits and '-'")
        if any(s.name == name for s in specs):
            raise ManifestError(f"{where}: object {name!r} already exists in profile {profile!r}")
        if not Path(mesh_path).is_file():
            raise ManifestError(f"{where}: file not found")
        specs.append(ObjectSpec(name=name, source=str(mesh_path), path=Path(mesh_path).resolve(),
                                accept=USER_ACCEPT, user=True))
    if not specs:
        raise ManifestError(f"{path.name}: profile {profile!r}: no objects selected and no --mesh given")
    params = copy.deepcopy(doc["kinds"])
    for kind, levels in prof["overrides"]["kinds"].items():
        for level, values in levels.items():
            params[kind][level].update(values)
    overrides = {
        "objects": prof["overrides"]["objects"],
        "kinds": {k: {str(lv): p for lv, p in ls.items()} for k, ls in prof["overrides"]["kinds"].items()},
    }
    return Recipe(manifest_name=path.name, manifest_sha256=sha256_file(path), profile=profile,
                  seed=doc["seed"], objects=tuple(specs),
                  params={k: params[k] for k in kind_order(params)}, overrides=overrides,
                  measure=prof["measure"])

