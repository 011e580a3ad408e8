"""The admin export: the judgment store's results as one zip archive.

Members (in this order, each with a fixed timestamp so equal content gives equal bytes):

- ``subjects/{published per-subject name}.json`` — one file per complete session, written by
  :func:`shape_grading.published.export_subjects` (``{"{kind}_{level}": points}``).
"""
from __future__ import annotations

import io
import tempfile
import zipfile
from pathlib import Path

from .. import published
from ..store import JudgmentStore

_EPOCH = (1980, 1, 1, 0, 0, 0)


def _add(archive: zipfile.ZipFile, name: str, data: bytes) -> None:
    info = zipfile.ZipInfo(name, date_time=_EPOCH)
    info.compress_type = zipfile.ZIP_DEFLATED
    archive.writestr(info, data)


def zip_bytes(store: JudgmentStore) -> bytes:
    """The export archive of every complete session in ``store``."""
    buffer = io.BytesIO()
    with tempfile.TemporaryDirectory() as tmp, zipfile.ZipFile(buffer, "w") as archive:
        for path in sorted(published.export_subjects(store, Path(tmp))):
            _add(archive, f"subjects/{path.name}", path.read_bytes())
    return buffer.getvalue()
