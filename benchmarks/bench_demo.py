"""Benchmark of ``make demo``: the default profile from scratch, step by step, in machine units.

Runs ``shape-grading run --profile PROFILE --out OUT`` in a subprocess, as ``make demo`` does
(a fresh output folder, so an empty spectrum cache, and the caller's thread settings minus the
one-thread caps ``make bench`` sets for the other benchmarks), timestamps the lines with which
``run`` announces each step, and prints the wall time of every step and of the whole run.

The machine unit is one single-thread ``scipy.linalg.eigvalsh`` of a fixed 3,010-vertex cotan
Laplacian (the default profile's bunny reference as built before the profile moved to 2,000
vertices, kept in ``benchmarks/fixtures/bunny-3000.ply``), timed in this process before the run
(minimum of ``--repeats``) and once after it; the whole run is also given in those units.
Goal: the whole run at most 300 s on an idle 2-core machine and at most 85 machine units.

Usage: python benchmarks/bench_demo.py [--out out/bench/demo] [--profile default]
       [--objects bunny ...] [--jobs N] [--repeats 3]
(``--objects`` runs a part of the profile, for a quick estimate; the goals are for the whole.)
"""
from __future__ import annotations

import os

_USER_ENV = dict(os.environ)   # the demo runs with the caller's environment
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"     # the machine unit is one thread (set before numpy loads BLAS)

import argparse  # noqa: E402
import json  # noqa: E402
import re  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import scipy.linalg  # noqa: E402

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
UNIT_MESH = HERE / "fixtures" / "bunny-3000.ply"
STEPS = ("build", "measure", "scores", "train-weights", "report")
GOAL_SECONDS, GOAL_UNITS = 300.0, 85.0
_STEP_LINE = re.compile(r"^(build|measure|scores|train-weights|report|run): ")


def machine_unit(repeats: int) -> tuple[float, int]:
    """(seconds of the fastest of ``repeats`` single-thread eigvalsh of the unit Laplacian, N)."""
    sys.path.insert(0, str(ROOT))
    from metrics import laplacian
    from shape_grading.meshio import load_mesh

    dense = laplacian(load_mesh(UNIT_MESH), "cotan").toarray()
    best = float("inf")
    for _ in range(repeats):
        began = time.perf_counter()
        scipy.linalg.eigvalsh(dense)
        best = min(best, time.perf_counter() - began)
    return best, len(dense)


def run_demo(out: Path, profile: str, objects, jobs) -> tuple[dict, float, int]:
    """Run the pipeline from scratch; (step -> seconds, whole seconds, exit status)."""
    shutil.rmtree(out, ignore_errors=True)
    env = {k: v for k, v in _USER_ENV.items()
           if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS",
                        "SHAPE_GRADING_CACHE")}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    command = [sys.executable, "-m", "shape_grading", "run", "--profile", profile,
               "--out", str(out)]
    if objects:
        command += ["--objects", ",".join(objects)]
    if jobs:
        command += ["--jobs", str(jobs)]
    began = time.perf_counter()
    marks: list[tuple[str, float]] = []
    with subprocess.Popen(command, cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, text=True, bufsize=1) as child:
        for line in child.stderr:
            text = line.rsplit("\r", 1)[-1].strip()
            found = _STEP_LINE.match(text)
            if found and found.group(1) not in [m[0] for m in marks]:
                marks.append((found.group(1), time.perf_counter() - began))
            if "error" in text.lower() and not found:
                print(f"  [run] {text}", file=sys.stderr)
    whole = time.perf_counter() - began
    steps = {}
    for (name, start), (_, end) in zip(marks, [*marks[1:], ("end", whole)]):
        if name != "run":
            steps[name] = end - start
    return steps, whole, child.returncode


def worker_seconds(out: Path) -> dict:
    """measure.json's worker seconds per metric (empty if absent)."""
    path = out / "measure" / "measure.json"
    return json.loads(path.read_text()).get("worker_seconds", {}) if path.is_file() else {}


def load() -> str:
    return ", ".join(f"{x:.1f}" for x in os.getloadavg())


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "out" / "bench" / "demo")
    parser.add_argument("--profile", default="default")
    parser.add_argument("--objects", nargs="+", help="only these objects (an estimate)")
    parser.add_argument("--jobs", type=int, help="worker processes (default: all cores)")
    parser.add_argument("--repeats", type=int, default=3, help="timings of the machine unit")
    args = parser.parse_args(argv)

    load_before = load()
    unit, n = machine_unit(args.repeats)
    print(f"machine unit: single-thread scipy.linalg.eigvalsh of the {n}-vertex cotan "
          f"Laplacian ({UNIT_MESH.relative_to(ROOT)}): {unit:.2f} s (min of {args.repeats}); "
          f"load average {load_before}", flush=True)
    steps, whole, status = run_demo(args.out, args.profile, args.objects, args.jobs)
    unit_after, _ = machine_unit(1)
    scope = f"objects {' '.join(args.objects)}" if args.objects else "all objects"
    print(f"\nshape-grading run --profile {args.profile} ({scope}), from scratch into "
          f"{args.out}; exit {status}\n")
    print("| step | seconds | machine units |")
    print("|---|---:|---:|")
    for name in STEPS:
        if name in steps:
            print(f"| {name} | {steps[name]:.1f} | {steps[name] / unit:.1f} |")
    print(f"| **whole run** | **{whole:.1f}** | **{whole / unit:.1f}** |")
    print(f"\nmachine unit {unit:.2f} s before the run, {unit_after:.2f} s after it; "
          f"load average before {load_before}, after {load()}")
    seconds = worker_seconds(args.out)
    if seconds:
        top = sorted(seconds.items(), key=lambda kv: -kv[1])
        print(f"measure worker-seconds: {sum(seconds.values()):.0f} in all; "
              + ", ".join(f"{k} {v:.0f}" for k, v in top))
    if not args.objects and args.profile == "default":
        met = status == 0 and whole <= GOAL_SECONDS and whole / unit <= GOAL_UNITS
        print(f"goal (<= {GOAL_SECONDS:.0f} s and <= {GOAL_UNITS:.0f} units on an idle 2-core "
              f"machine): {'met' if met else 'not met'}")
    return status


if __name__ == "__main__":
    sys.exit(main())
