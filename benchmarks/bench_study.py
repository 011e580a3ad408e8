"""Load and fault benchmark of the browser study server (``shape-grading study serve``).

The real server process (uvicorn) on 127.0.0.1, real HTTP/1.1, and simulated subjects that
drive the page's endpoints as static/study.js does (tests/helpers/study_load.py: the server's
lifecycle, the HTTP client, the subjects and the verifier, shared with tests/test_study_load.py),
each one full session of 6 Swiss rounds × 14 pairs = 84 judgments on 28 meshes.

Three phases, each on a fresh judgment database:

  load   saturation: --subjects concurrent subjects answering back to back, no pause:
         judgments per second (acknowledged judgments over the time from the first judgment
         sent to the last answer) and the p50 / p95 latency of the judgment POSTs that got a 2xx
         answer;
  people --people concurrent subjects who think before each choice like people do: a lognormal
         think time, median THINK_MEDIAN (3 s), sigma THINK_SIGMA (0.7: p5 0.95 s, p95 9.5 s),
         sent as the judgment's response_ms; the medians of the response times the server
         measured and of those the subjects reported are read back from the database and
         printed; --people-judgments caps each subject's judgments (default: a whole session);
  fault  --fault-subjects subjects back to back; the server is killed with SIGKILL once
         --kill-at of all judgments have been acknowledged and restarted on the same database
         and port; every subject sends its unanswered judgment again and goes on. Then: every
         acknowledged judgment must be in the database exactly once (kept / lost / duplicated),
         those sent again stored once, no session may be corrupted (replays, complete,
         positions 0..83, no pair twice), the points of the admin export
         (``/api/admin/export``, with the admin token the restarted server printed) must equal
         the points counted from the database's judgments, and the export's human scores must
         equal those recomputed from the database.

CPU: the server's CPU time (user + system, from /proc/PID/stat) and this client process's (all
simulated subjects run in one asyncio event loop here) are measured over each phase and
printed per judgment, so the share of the 2 cores the client took is visible.

Side by side: ``--baseline DIR`` names a checkout of the code to compare with (for example
``git archive main | tar -x -C /tmp/base``); each phase then runs that checkout's own
``benchmarks/bench_study.py`` (its server and client, on this interpreter and its packages, with
``PYTHONPATH=DIR``) and this code's, alternately, ``--repeats`` times, and a table gives both
and their ratio.

Usage: python benchmarks/bench_study.py [--subjects 50] [--people 200] [--fault-subjects 200]
       [--people-judgments N] [--dataset DIR] [--kill-at 0.5] [--phases load people fault]
       [--work DIR] [--baseline DIR [--repeats 1]]
Without --dataset the quick profile is built (``shape-grading build --profile quick``) in the
work folder first.
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from helpers.study_load import run_phase, summary  # noqa: E402
from helpers.study_server import command  # noqa: E402

# a phase's first summary line, as this benchmark (and the baseline's) prints it
SUMMARY = re.compile(r"(?P<rate>\d+) judgments/s.*?p50 (?P<p50>\d+) ms, p95 (?P<p95>\d+) ms"
                     r".*?client (?P<client>[\d.]+) ms(?:, server (?P<server>[\d.]+) ms)?")


def build_quick(work: Path) -> Path:
    out = work / "dataset"
    if not (out / "dataset.json").is_file():
        done = subprocess.run([*command(), "build", "--profile", "quick", "--out", str(out)],
                              capture_output=True, text=True)
        if done.returncode:
            raise RuntimeError(f"shape-grading build --profile quick failed:\n{done.stderr}")
    return out


def baseline_phase(checkout: Path, phase: str, dataset: Path, work: Path, args) -> dict:
    """One phase of the baseline checkout's own benchmark; the figures of its summary line."""
    argv = [sys.executable, str(checkout / "benchmarks" / "bench_study.py"), "--phases", phase,
            "--dataset", str(dataset), "--work", str(work), "--subjects", str(args.subjects),
            "--people", str(args.people), "--fault-subjects", str(args.fault_subjects),
            "--kill-at", str(args.kill_at)]
    if args.people_judgments is not None:
        argv += ["--people-judgments", str(args.people_judgments)]
    env = {**os.environ, "PYTHONPATH": str(checkout)}
    done = subprocess.run(argv, capture_output=True, text=True, env=env)
    found = SUMMARY.search(done.stdout)
    if done.returncode or found is None:
        raise RuntimeError(f"baseline {phase} failed ({done.returncode}):\n{done.stdout}\n"
                           f"{done.stderr}")
    for line in done.stdout.splitlines():
        if line.startswith(f"{phase}:") or line.startswith("  "):
            print(f"baseline {line}" if line.startswith(phase) else line, flush=True)
    figures = {k: float(v) for k, v in found.groupdict().items() if v is not None}
    return {"judgments_per_second": figures["rate"], "p50_ms": figures["p50"],
            "p95_ms": figures["p95"], "server_ms": figures.get("server")}


def figures(r: dict) -> dict:
    return {"judgments_per_second": r["judgments_per_second"], "p50_ms": r["p50_ms"],
            "p95_ms": r["p95_ms"], "server_ms": (1000 * r["server_cpu_seconds"] / r["acked"]
                                                  if "server_cpu_seconds" in r else None)}


def side_by_side(rows: list[tuple[str, str, dict]]) -> str:
    """The table of both codes per phase, with this code's judgments/s over the baseline's."""
    out = ["| phase | code | judgments/s | p50 ms | p95 ms | server CPU per judgment (ms) |"
           " judgments/s, this / baseline |", "|---|---|---|---|---|---|---|"]
    for phase in dict.fromkeys(p for p, _, _ in rows):
        mine = [f for p, c, f in rows if p == phase and c == "this"]
        base = [f for p, c, f in rows if p == phase and c == "baseline"]
        for code, runs in (("baseline", base), ("this", mine)):
            for f in runs:
                ratio = ""
                if code == "this" and base:
                    mean = sum(b["judgments_per_second"] for b in base) / len(base)
                    ratio = f"{f['judgments_per_second'] / mean:.2f}"
                server = "–" if f["server_ms"] is None else f"{f['server_ms']:.2f}"
                out.append(f"| {phase} | {code} | {f['judgments_per_second']:.0f} | "
                           f"{f['p50_ms']:.0f} | {f['p95_ms']:.0f} | {server} | {ratio} |")
    return "\n".join(out)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--subjects", type=int, default=50, help="load phase: subjects")
    parser.add_argument("--people", type=int, default=200, help="people phase: subjects")
    parser.add_argument("--people-judgments", type=int, default=None,
                        help="people phase: judgments per subject (default: a whole session)")
    parser.add_argument("--fault-subjects", type=int, default=200, help="fault phase: subjects")
    parser.add_argument("--dataset", type=Path, help="dataset folder (default: build quick)")
    parser.add_argument("--kill-at", type=float, default=0.5,
                        help="fault phase: SIGKILL once this share of all judgments is acknowledged")
    parser.add_argument("--phases", nargs="+", default=["load", "people", "fault"],
                        choices=["load", "people", "fault"])
    parser.add_argument("--work", type=Path, help="work folder (default: a temporary one)")
    parser.add_argument("--baseline", type=Path,
                        help="a checkout of the code to compare with, phase by phase")
    parser.add_argument("--repeats", type=int, default=1,
                        help="with --baseline: runs of each phase per code, alternating")
    args = parser.parse_args(argv)
    work = args.work or Path(tempfile.mkdtemp(prefix="bench_study_"))
    print(f"load average at start: {os.getloadavg()}, cores: {os.cpu_count()}", flush=True)
    dataset = args.dataset or build_quick(work)
    failed = False
    rows, compared = [], []
    for phase in args.phases:
        n = {"load": args.subjects, "people": args.people, "fault": args.fault_subjects}[phase]
        for repeat in range(args.repeats if args.baseline else 1):
            codes = ["this"] if args.baseline is None else \
                ["baseline", "this"] if repeat % 2 == 0 else ["this", "baseline"]
            for code in codes:
                if code == "baseline":
                    compared.append((phase, code, baseline_phase(
                        args.baseline, phase, dataset, work / f"{phase}-baseline", args)))
                    continue
                r = run_phase(dataset, work / phase, n,
                              kill_at=args.kill_at if phase == "fault" else None,
                              think=phase == "people",
                              max_judgments=args.people_judgments if phase == "people" else None)
                print(summary(phase, r), flush=True)
                compared.append((phase, code, figures(r)))
                lost = "-"
                if phase == "fault":
                    failed |= bool(r["acked_lost"] or r["acked_duplicated"] or r["acked_changed"]
                                   or r["corrupted_sessions"] or r["export_mismatches"]
                                   or not r["scores_equal"] or r["phantom_judgments"]
                                   or r["resent_stored_once"] != r["resent"])
                    lost = str(r["acked_lost"])
                rows.append(f"| {phase} | {r['subjects']} | {r['judgments_per_second']:.0f} | "
                            f"{r['p50_ms']:.0f} | {r['p95_ms']:.0f} | {lost} | "
                            f"{r['load_average_start']:.2f} -> {r['load_average_end']:.2f} |")
    print("\n| phase | subjects | judgments/s | p50 ms | p95 ms | acknowledged lost after SIGKILL "
          "| load average |\n|---|---|---|---|---|---|---|\n" + "\n".join(rows))
    if args.baseline:
        print(f"\nside by side with {args.baseline}:\n" + side_by_side(compared))
    print(f"load average at end: {os.getloadavg()}")
    if args.work is None:
        shutil.rmtree(work, ignore_errors=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
