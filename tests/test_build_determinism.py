"""The default profile's references are the same bytes whatever the caller's thread settings, the
process and the load: prepared as ``shape-grading build`` does (each remeshed reference in a fresh
one-thread worker process, two at a time) with OMP_NUM_THREADS=1 and, at the same time, all four
one after another inside one process with OMP_NUM_THREADS=2 (pymeshlab's filters then get two
OpenMP threads, and each remeshing follows the others in the same process); each build is the
other's competing CPU-bound load (five threads on this machine's two cores). Their arrays have
equal sha256 and pass the quality gates."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# sha256 of each reference's arrays and its failed gates, from ``references`` (name -> prepared)
_DIGESTS = """
import hashlib, json
import numpy as np
from shape_grading.dataset.quality import failed_gates
out = {}
for name, ref in references.items():
    vertices, faces = ref["arrays"]
    digest = hashlib.sha256(np.ascontiguousarray(vertices, "<f8").tobytes())
    digest.update(np.ascontiguousarray(faces, "<i4").tobytes())
    out[name] = [digest.hexdigest(), sorted(failed_gates(ref["quality"]))]
print(json.dumps(out))
"""
AS_BUILD_DOES = """
from shape_grading.dataset.build import prepare_references
references = prepare_references(profile="default", jobs=2)
""" + _DIGESTS
IN_THIS_PROCESS = """
from shape_grading.dataset.build import _prepare
from shape_grading.dataset.manifest import resolve
references = {spec.name: _prepare(spec) for spec in resolve(profile="default").objects}
""" + _DIGESTS


def _start(script: str, threads: int) -> subprocess.Popen:
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "OPENBLAS_NUM_THREADS": str(threads)}
    return subprocess.Popen([sys.executable, "-c", script], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, text=True)


@pytest.mark.slow
def test_default_references_do_not_depend_on_threads_process_or_load():
    built, inline = _start(AS_BUILD_DOES, 1), _start(IN_THIS_PROCESS, 2)
    results = [json.loads(p.communicate(timeout=900)[0]) for p in (built, inline)]
    assert built.returncode == 0 and inline.returncode == 0
    assert set(results[0]) == {"airplane", "bunny", "cow", "bone"}
    assert results[0] == results[1]
    assert all(gates == [] for _, gates in results[0].values())
