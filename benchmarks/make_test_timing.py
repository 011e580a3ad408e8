"""How long ``make test`` takes from a fresh clone: the venv step and the pytest run apart.

Clones the repository (default: this checkout's committed HEAD; ``--commit`` another revision,
e.g. a baseline to time side by side) into a temporary folder, runs ``make setup`` there, then
``make test`` (which finds the venv made), and prints the load average before and after, the
machine unit before and after the tests (bench_demo.py's single-thread ``eigvalsh``: this
machine's speed varies by up to 1.8x in a day), the wall time of each step and the pytest run
in machine units, the CPU time of the pytest run (all its processes: less sensitive to a shared
machine's load than the wall time), the sum of the test durations, the ten slowest tests and the
five costliest test files. Not part of ``make bench``: it takes as long as ``make test`` itself.

Usage: python benchmarks/make_test_timing.py [--source PATH] [--commit REV] [--keep]
"""
from __future__ import annotations

import argparse
import collections
import os
import resource
import shutil
import subprocess
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def load() -> str:
    return ", ".join(f"{x:.2f}" for x in os.getloadavg())


def timed(cmd: list[str], cwd: Path, env: dict | None = None) -> tuple[float, float]:
    """Run ``cmd``; return (wall seconds, CPU seconds of it and its children)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    began = time.perf_counter()
    subprocess.run(cmd, cwd=cwd, env=env, check=True)
    wall = time.perf_counter() - began
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def machine_unit(clone: Path) -> float:
    """bench_demo.py's machine unit (seconds), measured with the clone's venv."""
    code = ("import sys; sys.path.insert(0, 'benchmarks'); import bench_demo; "
            "print(bench_demo.machine_unit(3)[0])")
    done = subprocess.run([str(clone / ".venv" / "bin" / "python"), "-c", code], cwd=ROOT,
                          check=True, capture_output=True, text=True)
    return float(done.stdout.split()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--source", default=str(ROOT),
                        help="repository to clone (default: this one)")
    parser.add_argument("--commit", help="revision to check out in the clone (default: HEAD)")
    parser.add_argument("--keep", action="store_true", help="keep the clone (its path is printed)")
    args = parser.parse_args()
    folder = Path(tempfile.mkdtemp(prefix="make-test-"))
    clone = folder / "clone"
    subprocess.run(["git", "clone", "--quiet", args.source, str(clone)], check=True)
    if args.commit:
        subprocess.run(["git", "checkout", "--quiet", args.commit], cwd=clone, check=True)
    revision = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=clone, check=True,
                              capture_output=True, text=True).stdout.strip()
    print(f"clone {clone} at {revision}; load average {load()}")
    setup_wall, setup_cpu = timed(["make", "setup"], clone)
    print(f"make setup: {setup_wall:.0f} s wall, {setup_cpu:.0f} s CPU; load average {load()}")
    unit_before = machine_unit(clone)
    report = folder / "junit.xml"
    env = {**os.environ, "PYTEST_ADDOPTS": f"--junitxml={report} -p no:cacheprovider"}
    test_wall, test_cpu = timed(["make", "test"], clone, env)
    unit_after = machine_unit(clone)
    unit = (unit_before + unit_after) / 2
    print(f"make test (venv made): {test_wall:.0f} s wall, {test_cpu:.0f} s CPU; "
          f"load average {load()}")
    print(f"machine unit {unit_before:.2f} s before the tests, {unit_after:.2f} s after: "
          f"make test {test_wall / unit:.1f} units")
    print(f"in all: {setup_wall + test_wall:.0f} s")
    cases = [(c.get("classname", "") + "::" + c.get("name", ""), float(c.get("time", 0)))
             for c in ET.parse(report).getroot().iter("testcase")]
    files = collections.Counter()
    for name, seconds in cases:
        files[name.split("::")[0].replace(".", "/") + ".py"] += seconds
    print(f"{len(cases)} tests, sum of durations (setup + call + teardown) "
          f"{sum(s for _, s in cases):.0f} s")
    print("ten slowest tests:")
    for name, seconds in sorted(cases, key=lambda c: -c[1])[:10]:
        print(f"  {seconds:7.1f} s  {name}")
    print("five costliest files:")
    for name, seconds in files.most_common(5):
        print(f"  {seconds:7.1f} s  {name}")
    if args.keep:
        print(f"kept {folder}")
    else:
        shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
