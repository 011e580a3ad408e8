"""The admin export: the judgment store's results as one zip archive.

Members (each with a fixed timestamp, so equal content gives equal bytes):

- ``subjects/{published per-subject name}.json`` — one file per complete session,
  ``{"{kind}_{level}": points}``, flagged T/F by the screening of :mod:`shape_grading.study.scores`
  (written by :func:`shape_grading.study.subjects.export_subjects`);
- ``human/human_scores.csv``, ``human/user_study_stats.json``, ``human/human_scores.json`` —
  the human scores of :func:`shape_grading.study.scores.compute_scores` (default screening).
"""
from __future__ import annotations

import io
import tempfile
import zipfile
from pathlib import Path

from ...errors import ShapeGradingError
from .. import subjects
from ..scores import compute_scores, write_scores
from ..store import JudgmentStore

_EPOCH = (1980, 1, 1, 0, 0, 0)


class NothingToExport(ShapeGradingError):
    """The store holds no complete session yet."""


def zip_bytes(store: JudgmentStore, dataset_dir) -> bytes:
    """The export archive of every complete session in ``store`` (checked against the dataset)."""
    if not any(s["complete"] for s in store.sessions()):
        raise NothingToExport(f"{store.path}: no complete sessions to export yet")
    result = compute_scores(store, dataset_dir)
    buffer = io.BytesIO()
    with tempfile.TemporaryDirectory() as tmp, zipfile.ZipFile(buffer, "w") as archive:
        tmp = Path(tmp)
        files = [("subjects", p) for p in
                 subjects.export_subjects(store, tmp / "subjects", result.verdicts)]
        files += [("human", p) for p in write_scores(result, tmp / "human")]
        for folder, path in sorted(files):
            info = zipfile.ZipInfo(f"{folder}/{path.name}", date_time=_EPOCH)
            info.compress_type = zipfile.ZIP_DEFLATED
            archive.writestr(info, path.read_bytes())
    return buffer.getvalue()
