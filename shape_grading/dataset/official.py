"""The published Shape Grading release (docs/formats.md): load it, or import it into our dataset layout.

Release layout (downloaded by hand; never fetched here)::

    ROOT/user_study_mesh/ori_mesh/{object}.obj
    ROOT/user_study_mesh/distorted_mesh/{object}_{kind}_{level}.obj
    ROOT/processed_data/iqredset/user_study_stats.json   {object: {"miu": {"{kind}_{level}": score}}}

``shape-grading import-official ROOT --out DIR`` writes ``DIR/reference/*.ply``,
``DIR/distorted/*.ply``, ``DIR/dataset.json`` (``"source": "official"``) and the human scores
``DIR/human/human_scores.csv``, ``DIR/human/human_scores.json`` (provenance) and
``DIR/human/user_study_stats.json`` (the published file, byte for byte).
"""
from __future__ import annotations

import argparse
import io
import sys
from dataclasses import dataclass
from pathlib import Path

import pandas as pd
from tqdm import tqdm

from distortions import KINDS, LEVELS

from .build import software_versions
from .reader import FORMAT, mesh_name
from ..errors import ShapeGradingError
from ..fileio import sha256_file, write_bytes, write_json, write_text
from ..meshio import load_mesh, save_ply
from .published import PublishedFormatError, read_user_study_stats

REFERENCE_DIR = Path("user_study_mesh/ori_mesh")
DISTORTED_DIR = Path("user_study_mesh/distorted_mesh")
STATS_FILE = Path("processed_data/iqredset/user_study_stats.json")
SCORE_COLUMNS = ["object", "kind", "level", "miu", "std", "n_sessions", "observers"]


class OfficialError(ShapeGradingError, ValueError):
    """The release folder does not have the published layout; the message names the file."""


@dataclass(frozen=True)
class OfficialRelease:
    """A checked release: every object has its reference, its 28 meshes and 28 scores."""

    root: Path
    objects: tuple[str, ...]  # sorted
    references: dict[str, Path]  # object -> ori_mesh file
    distorted: dict[tuple[str, str, int], Path]  # (object, kind, level) -> distorted_mesh file
    scores: dict[tuple[str, str, int], float]  # (object, kind, level) -> miu
    stats_path: Path


def _parse_distorted(stem: str) -> tuple[str, str, int] | None:
    """``{object}_{kind}_{level}`` → parts, or None when the name does not follow the pattern."""
    parts = stem.rsplit("_", 2)
    if len(parts) != 3 or not parts[0] or parts[1] not in KINDS or not parts[2].isdigit():
        return None
    level = int(parts[2])
    return (parts[0], parts[1], level) if level in LEVELS else None


def load_official(root: str | Path) -> OfficialRelease:
    """Check the release at ``root`` and index its files and human scores (meshes are not read)."""
    root = Path(root)
    ref_dir, dist_dir, stats_path = root / REFERENCE_DIR, root / DISTORTED_DIR, root / STATS_FILE
    for folder in (ref_dir, dist_dir):
        if not folder.is_dir():
            raise OfficialError(f"{folder}: folder not found (expected the published release layout)")
    if not stats_path.is_file():
        raise OfficialError(f"{stats_path}: file not found (expected the published human scores)")
    references = {p.stem: p for p in sorted(ref_dir.glob("*.obj"))}
    if not references:
        raise OfficialError(f"{ref_dir}: no reference meshes ({{object}}.obj)")
    distorted: dict[tuple[str, str, int], Path] = {}
    for path in sorted(dist_dir.glob("*.obj")):
        key = _parse_distorted(path.stem)
        if key is None:
            raise OfficialError(f"{path}: name is not {{object}}_{{kind}}_{{level}}.obj with kind in "
                                f"{', '.join(KINDS)} and level in 1..4")
        if key[0] not in references:
            raise OfficialError(f"{path}: no reference mesh {ref_dir / (key[0] + '.obj')}")
        distorted[key] = path
    for obj in references:
        missing = [mesh_name(obj, k, lv) for k in KINDS for lv in LEVELS if (obj, k, lv) not in distorted]
        if missing:
            raise OfficialError(f"{dist_dir}: object {obj!r} lacks {len(missing)} of its 28 meshes, "
                                f"e.g. {missing[0]}.obj")
    scores = _read_stats(stats_path, references)
    return OfficialRelease(root=root, objects=tuple(references), references=references,
                           distorted=distorted, scores=scores, stats_path=stats_path)


def _read_stats(path: Path, references: dict[str, Path]) -> dict[tuple[str, str, int], float]:
    """The published scores, checked to cover exactly the release's objects × 28 meshes."""
    try:
        table = read_user_study_stats(path)
    except PublishedFormatError as exc:
        raise OfficialError(str(exc)) from None
    scores = {(r.object, r.kind, r.level): r.miu for r in table.itertuples(index=False)}
    for obj in dict.fromkeys(table.object):
        if obj not in references:
            raise OfficialError(f"{path}: object {obj!r} has scores but no reference mesh")
    expected = {(obj, kind, level) for obj in references for kind in KINDS for level in LEVELS}
    for obj in references:
        if not any(key[0] == obj for key in scores):
            raise OfficialError(f"{path}: no \"miu\" scores for object {obj!r}")
        for kind in KINDS:
            for level in LEVELS:
                if (obj, kind, level) not in scores:
                    raise OfficialError(f"{path}: {obj}.miu.{kind}_{level}: missing")
    extra = sorted(set(scores) - expected)
    if extra:
        obj, kind, level = extra[0]
        raise OfficialError(f"{path}: {obj}.miu.{kind}_{level}: unknown mesh")
    return scores


def human_scores_table(release: OfficialRelease) -> pd.DataFrame:
    """Published scores in the ``human_scores.csv`` form (std and n_sessions are not published)."""
    rows = [{"object": o, "kind": k, "level": lv, "miu": release.scores[(o, k, lv)],
             "std": float("nan"), "n_sessions": float("nan"), "observers": "human"}
            for o in release.objects for k in KINDS for lv in LEVELS]
    return pd.DataFrame(rows, columns=SCORE_COLUMNS)


def import_official(root: str | Path, out: str | Path, progress: bool = True) -> Path:
    """Convert the release at ``root`` into our dataset layout in ``out``; return ``out``."""
    release = load_official(root)
    out = Path(out)
    objects, meshes = {}, []
    bar = tqdm(total=len(release.objects) * 29, desc="import", unit="mesh", file=sys.stderr,
               disable=not progress)
    for obj in release.objects:
        objects[obj] = _convert(release.references[obj], out, f"reference/{obj}.ply", release.root)
        objects[obj]["object"] = obj
        bar.update()
        for kind in KINDS:
            for level in LEVELS:
                name = mesh_name(obj, kind, level)
                rec = _convert(release.distorted[(obj, kind, level)], out, f"distorted/{name}.ply",
                               release.root)
                meshes.append({"name": name, "object": obj, "kind": kind, "level": level,
                               "params": {}, "noop": False, **rec})
                bar.update()
    bar.close()
    human = out / "human"
    write_bytes(human / "user_study_stats.json", release.stats_path.read_bytes())
    buffer = io.StringIO()
    human_scores_table(release).to_csv(buffer, index=False)
    write_text(human / "human_scores.csv", buffer.getvalue())
    write_json(human / "human_scores.json", {
        "observers": "human", "source": "official",
        "published": str(STATS_FILE), "published_sha256": sha256_file(release.stats_path),
        "n_subjects": None, "note": "the release publishes only the mean (miu) per mesh"})
    write_json(out / "dataset.json", {
        "format": FORMAT, "source": "official", "profile": "official", "seed": None,
        "manifest": None, "software": software_versions(), "objects": objects,
        "meshes": meshes, "warnings": []})
    return out


def _convert(src: Path, out: Path, rel: str, root: Path) -> dict:
    mesh = load_mesh(src)
    save_ply(mesh, out / rel)
    return {"path": rel, "original": src.relative_to(root).as_posix(),
            "original_sha256": sha256_file(src), "vertices": len(mesh.vertices),
            "faces": len(mesh.faces), "sha256": sha256_file(out / rel)}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``shape-grading import-official``, added to ``parser``."""
    parser.add_argument("path", type=Path, help="folder of the published release (user_study_mesh/, processed_data/)")
    parser.add_argument("--out", type=Path, default=Path("out/official"), help="dataset folder (default out/official)")


def main(args: argparse.Namespace) -> int:
    """``shape-grading import-official`` with the parsed ``args``; returns the exit status."""
    import_official(args.path, args.out)
    print(args.out / "dataset.json")
    return 0
