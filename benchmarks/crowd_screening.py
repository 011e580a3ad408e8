"""A simulated crowd study through the real study API (in process), then ``scores``: how many
sessions each screening rule rejects when some subjects click at random.

Careful subjects pick the less distorted mesh with 10 % random slips (2 % on the plain catch
pairs, where they pick the reference) and think like people (lognormal response time, median 3 s); careless ones click at random
after a short lognormal pause (median 600 ms); the study's clock moves on by each pause, so the
server measures those response times. The study recruits from Prolific (fake IDs), asks for
consent, and shows catch pairs at --catch-rate. Prints the rejection counts of
``human_scores.json`` and the line the report shows.

Usage: python benchmarks/crowd_screening.py [--subjects 20] [--careless 0.1] [--catch-rate 0.1]
       [--min-response-ms 1000] [--dataset DIR] [--seed 0]
Without --dataset a small two-object dataset like the tests' is written to a temporary folder.
"""
from __future__ import annotations

import argparse
import json
import math
import random
import sys
import tempfile
from pathlib import Path

from fastapi.testclient import TestClient

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from helpers.study_api import SimClock, oracle, think  # noqa: E402
from helpers.study_data import make_dataset  # noqa: E402
from shape_grading.benchmark.report import rejections_note  # noqa: E402
from shape_grading.study.scores import scores  # noqa: E402
from shape_grading.study.server.app import create_app  # noqa: E402

CONSENT = "You take part voluntarily and may stop at any time."


def play(client: TestClient, index: int, careless: bool, rng: random.Random) -> dict:
    """One subject from Prolific through all its sessions; returns its final state."""
    pid = f"{index:024x}"
    fields = {"PROLIFIC_PID": pid, "STUDY_ID": "s" * 24, "SESSION_ID": f"{index:024d}"}
    r = client.post("/api/subjects", json={"consent": True, "participant": fields})
    r.raise_for_status()
    state, auth = r.json(), {"Authorization": f"Bearer {r.json()['token']}"}
    know = oracle(client)  # what the simulated participant sees in the shapes
    while state["next_object"] is not None or state["session"] is not None:
        if state["session"] is None:
            state = client.post("/api/sessions", headers=auth).json()
            continue
        s = state["session"]
        if careless:
            winner = rng.choice([s["left"], s["right"]])
            ms = rng.lognormvariate(math.log(600), 0.5)
        else:
            better = know.better(s["left"], s["right"])
            worse = s["right"] if better == s["left"] else s["left"]
            slip = 0.02 if know.level(better) == 0 else 0.1   # a catch pair: the reference
            winner = better if rng.random() >= slip else worse
            ms = rng.lognormvariate(math.log(3000), 0.7)
        think(client, ms)
        r = client.post("/api/judgments", headers=auth, json={
            "session": s["id"], "round": s["round"], "pair": [s["left"], s["right"]],
            "winner": winner, "response_ms": round(ms)})
        r.raise_for_status()
        state = r.json()
    return state


def crowd(dataset: Path, db: Path, subjects: int, careless_share: float, catch_rate: float,
          seed: int = 0) -> list[int]:
    """Play the crowd into ``db``; return the subject indices that clicked at random."""
    rng = random.Random(seed)
    careless = set(rng.sample(range(subjects), round(careless_share * subjects)))
    client = TestClient(create_app(dataset, db, recruitment="prolific", consent=CONSENT,
                                   catch_rate=catch_rate, admin_token="crowd-screening",
                                   seed=seed, clock=SimClock(), max_new_subjects_per_minute=0))
    for i in range(subjects):
        play(client, i, i in careless, random.Random(f"{seed}:{i}"))
    return sorted(careless)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--subjects", type=int, default=20)
    parser.add_argument("--careless", type=float, default=0.1, help="share clicking at random")
    parser.add_argument("--catch-rate", type=float, default=0.1)
    parser.add_argument("--min-response-ms", type=float, default=1000)
    parser.add_argument("--dataset", type=Path)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        dataset = args.dataset
        if dataset is None:
            dataset = make_dataset(tmp / "dataset")
        careless = crowd(dataset, tmp / "j.sqlite", args.subjects, args.careless,
                         args.catch_rate, args.seed)
        result = scores(tmp / "j.sqlite", tmp / "human", dataset,
                        min_response_ms=args.min_response_ms, bootstrap=0)
        side = result.sidecar
        print(f"{args.subjects} subjects ({len(careless)} clicking at random: "
              f"{[i + 1 for i in careless]}), catch rate {args.catch_rate}, "
              f"{side['n_sessions']['complete']} complete sessions")
        print("human_scores.json rejections:", json.dumps(
            {k: v for k, v in side["rejections"].items() if k != "order"}))
        rejected = [(e["subject_id"], e["object"], e["status"], e.get("catch_failures"),
                     e.get("catch_trials")) for e in side["sessions"]
                    if e["status"].startswith("rejected")]
        print("rejected sessions (subject, object, rule, catch failed/shown):",
              [(sub, obj, st, f"{f}/{n}") for sub, obj, st, f, n in rejected])
        print("report:", rejections_note(side))
    return 0


if __name__ == "__main__":
    sys.exit(main())
