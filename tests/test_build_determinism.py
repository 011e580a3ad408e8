"""The default profile's references are the same bytes whatever the caller's thread settings and
load: built with OMP_NUM_THREADS=1 and, at the same time, with OMP_NUM_THREADS=2, each build
beside the other (a CPU-bound process: with two worker processes each, six threads on this
machine's two cores), their arrays have equal sha256 and pass the quality gates."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# the references as `shape-grading build` prepares them: sha256 of each one's arrays, failed gates
_BUILD_REFERENCES = """
import hashlib, json
import numpy as np
from shape_grading.dataset.build import prepare_references
from shape_grading.dataset.quality import failed_gates
out = {}
for name, ref in prepare_references(profile="default", jobs=2).items():
    vertices, faces = ref["arrays"]
    digest = hashlib.sha256(np.ascontiguousarray(vertices, "<f8").tobytes())
    digest.update(np.ascontiguousarray(faces, "<i4").tobytes())
    out[name] = [digest.hexdigest(), sorted(failed_gates(ref["quality"]))]
print(json.dumps(out))
"""

def _start(threads: int) -> subprocess.Popen:
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "OPENBLAS_NUM_THREADS": str(threads)}
    return subprocess.Popen([sys.executable, "-c", _BUILD_REFERENCES], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, text=True)


@pytest.mark.slow
def test_default_references_do_not_depend_on_threads_or_load():
    one, two = _start(1), _start(2)
    results = [json.loads(p.communicate(timeout=900)[0]) for p in (one, two)]
    assert one.returncode == 0 and two.returncode == 0
    assert set(results[0]) == {"airplane", "bunny", "cow", "bone"}
    assert results[0] == results[1]
    assert all(gates == [] for _, gates in results[0].values())
