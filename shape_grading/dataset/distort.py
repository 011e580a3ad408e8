"""``shape-grading distort MESH --kind K --level L --out FILE``: one seed Table 1 distortion of
any mesh, made exactly as ``build`` makes the dataset's distorted meshes.

Parameters: the level's entry of ``data_manifest.yaml`` (``--manifest``, ``--profile`` with its
overrides), each one replaceable with ``--param name=value``.

Seed: ``build`` draws the mesh ``{object}_{kind}_{level}`` from the stream
``stream_seed(manifest seed, mesh name)``. Here ``--seed S`` plays the manifest seed (default:
the manifest's ``seed``) and the object name is ``--name`` (default: MESH's file stem). So
``distort DATASET/reference/bunny.ply --kind whiteNoise --level 2 --out x.ply`` writes the same
bytes as ``DATASET/distorted/bunny_whiteNoise_2.ply`` of a build of the same manifest and profile.
(``build`` distorts the *prepared* reference, so give it ``reference/{object}.ply``, not the source.)
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import yaml

import distortions

from .build import labelled_call, make_distorted, name_value, stream_seed
from .reader import mesh_name
from ..errors import ShapeGradingError
from .manifest import Recipe, Checker, resolve


def level_params(recipe: Recipe, kind: str, level: int, overrides: dict | None = None) -> dict:
    """The parameters of ``kind`` at ``level`` in a resolved profile, with ``overrides`` checked
    as the manifest's entries are (names and domains) and applied over them."""
    if kind not in distortions.PARAMETERS:
        raise ShapeGradingError(f"--kind: unknown distortion {kind!r} "
                                f"(expected one of {', '.join(distortions.KINDS)})")
    if level not in distortions.LEVELS:
        raise ShapeGradingError(f"--level must be one of {', '.join(map(str, distortions.LEVELS))}")
    params = dict(recipe.params[kind][level])
    params.update(Checker(Path("--param")).level_params(kind, level, overrides or {}, kind,
                                                         partial=True))
    return params


def distort(mesh, kind: str, level: int, out, seed: int | None = None, name: str | None = None,
            params: dict | None = None, manifest=None, profile: str = "default") -> dict:
    """Write the distortion of the mesh file ``mesh`` to ``out`` (binary PLY, atomically) and
    return its record: name, kind, level, params, seed, vertices, faces, noop, sha256."""
    out = Path(out)
    if out.suffix.lower() != ".ply":
        raise ShapeGradingError(f"--out {out}: must be a .ply file (binary PLY, as build writes)")
    recipe = resolve(manifest, profile)
    resolved = level_params(recipe, kind, level, params)
    base_seed = recipe.seed if seed is None else int(seed)
    full = mesh_name(name or Path(mesh).stem, kind, level)
    task = {"reference": str(mesh), "out": str(out), "name": full, "kind": kind, "level": level,
            "params": resolved, "seed": stream_seed(base_seed, full)}
    record = labelled_call(full, make_distorted, (task,))  # build's own worker and error wrapping
    return {"name": full, "kind": kind, "level": level, "params": resolved, "seed": base_seed,
            **record}


def _param(text: str) -> tuple[str, object]:
    key, value = name_value(text)
    return key, yaml.safe_load(value)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``shape-grading distort``, added to ``parser``."""
    parser.add_argument("mesh", help="mesh file (for build's bytes: DATASET/reference/OBJECT.ply)")
    parser.add_argument("--kind", required=True, help=f"one of {', '.join(distortions.KINDS)}")
    parser.add_argument("--level", required=True, type=int, help="1..4")
    parser.add_argument("--out", required=True, help="output .ply file")
    parser.add_argument("--seed", type=int,
                        help="dataset seed (default: the manifest's); the mesh's stream is derived "
                             "from it and NAME_KIND_LEVEL as in build")
    parser.add_argument("--name", help="object name in the stream (default: the mesh file's stem)")
    parser.add_argument("--param", action="append", type=_param, default=[], metavar="NAME=VALUE",
                        help="replace one parameter of the level (repeatable)")
    parser.add_argument("--manifest", help="recipe file (default: the data_manifest.yaml shipped with the package)")
    parser.add_argument("--profile", default="default", help="profile whose overrides apply")


def main(args: argparse.Namespace) -> int:
    """``shape-grading distort`` with the parsed ``args``; returns the exit status."""
    record = distort(args.mesh, args.kind, args.level, args.out, seed=args.seed, name=args.name,
                     params=dict(args.param), manifest=args.manifest, profile=args.profile)
    if record["noop"]:
        print(f"warning: {args.mesh} has {record['faces']} faces, at or below the target; "
              "the output is an unchanged copy", file=sys.stderr)
    print(json.dumps(record, sort_keys=True))
    return 0
