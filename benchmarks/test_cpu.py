"""CPU seconds of chosen tests, this checkout against a base revision, run one after the other.

Each side runs ``pytest -p no:xdist -p no:cacheprovider NODE...`` in a child process (the base
from a temporary ``git worktree`` of ``--base``, imported ahead of this checkout through
PYTHONPATH, with this checkout's venv) and prints its wall time, its CPU time (the process and
all its waited-for descendants: worker pools, Dask workers; less sensitive to a shared machine's
load than the wall time) and the load average before and after. Not for the tests of the
installed wheel (``installed_quick_run``): with the base on PYTHONPATH, the wheel's dependency
walk does not resolve (uvloop not found); compare those in one checkout instead.

Usage: python benchmarks/test_cpu.py [--base main] tests/test_x.py::test_y ...
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from make_test_timing import load, timed  # this folder is on sys.path when run as a script

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", default="main", help="revision to compare with (default: main)")
    parser.add_argument("nodes", nargs="+", help="pytest node ids, relative to the repository")
    args = parser.parse_args()
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
           "MKL_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:xdist", "-p", "no:cacheprovider",
           *args.nodes]
    with tempfile.TemporaryDirectory(prefix="test-cpu-") as tmp:
        base = Path(tmp) / "base"
        subprocess.run(["git", "worktree", "add", "--quiet", "--detach", str(base), args.base],
                       cwd=ROOT, check=True)
        try:
            rows = []
            for label, cwd, side_env in (
                    (f"base {args.base}", base, {**env, "PYTHONPATH": str(base)}),
                    ("this checkout", ROOT, env)):
                start = load()
                wall, cpu = timed(cmd, cwd, side_env)  # raises if a test fails
                rows.append((label, wall, cpu, start, load()))
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=ROOT)
    print(f"\n{' '.join(args.nodes)}")
    for label, wall, cpu, start, end in rows:
        print(f"{label:>16}: {cpu:7.1f} s CPU, {wall:7.1f} s wall; load average {start} -> {end}")
    print(f"CPU ratio this/base: {rows[1][2] / rows[0][2]:.2f}")


if __name__ == "__main__":
    main()
