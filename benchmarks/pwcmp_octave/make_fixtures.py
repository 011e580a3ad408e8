"""Validation helper: compute pwcmp's JOD values in GNU Octave and store them as test fixtures.

Runs pwcmp's own ``pw_scale.m`` (unchanged, from a checkout of github.com/mantiuk/pwcmp) through
``run_pwcmp.m`` and the ``optimoptions`` shim beside it, on

- pwcmp's example of real observers (``examples/ex3_tmo_cmp_data.csv``), one matrix per scene;
- the summed comparison matrices of three simulated Swiss studies of ours (28 meshes);
- three edge cases: a condition never compared, a unanimous pair, a disconnected graph;

for both priors and both regularizations, once with fminunc's default tolerances (the fixture)
and once with TolFun = TolX = 1e-12 (printing how far the optimum moves). Writes
``tests/fixtures/pwcmp/pw_scale.json``.

    python benchmarks/pwcmp_octave/make_fixtures.py /path/to/pwcmp-checkout

Needs ``octave`` and ``octave-statistics`` (Debian); the tests need neither.
"""
from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from shape_grading.study.designs import swiss

HERE = Path(__file__).resolve().parent
FIXTURE = HERE.parents[1] / "tests" / "fixtures" / "pwcmp" / "pw_scale.json"
PRIORS, REGS = ("gaussian", "none"), ("mean0", "fix0")
# (name, subjects, noise, seed): our simulated studies, latent quality = -level, 7 kinds x 4 levels
STUDIES = [("sim_s8_n0.5", 8, 0.5, 1), ("sim_s32_n1.0", 32, 1.0, 2), ("sim_s4_n0.25", 4, 0.25, 3)]


def ex3_matrices(csv_path: Path) -> tuple[list[str], dict[str, np.ndarray]]:
    rows = list(csv.DictReader(csv_path.open()))
    conditions = sorted({r["condition_A"] for r in rows} | {r["condition_B"] for r in rows})
    index = {c: i for i, c in enumerate(conditions)}
    out = {}
    for r in rows:
        D = out.setdefault(r["scene"], np.zeros((len(conditions),) * 2))
        a, b = index[r["condition_A"]], index[r["condition_B"]]
        if int(r["is_A_selected"]):
            D[a, b] += 1
        else:
            D[b, a] += 1
    return conditions, {f"ex3_{s}": out[s] for s in sorted(out)}


def study_matrix(subjects: int, noise: float, seed: int) -> np.ndarray:
    levels = np.tile(np.arange(1, 5), 7)
    quality = -(levels - levels.mean()) / levels.std()
    rng = np.random.default_rng(seed)
    seeds = rng.integers(2**31, size=subjects)
    return swiss.play(quality, noise, seeds, 6, rng).sum(axis=0)


def edge_matrices() -> dict[str, np.ndarray]:
    base = np.array([[0, 3, 2, 1], [1, 0, 2, 2], [2, 1, 0, 3], [1, 2, 1, 0]], float)
    never = np.zeros((5, 5)); never[:4, :4] = base                  # condition 4 never compared
    unanimous = base.copy(); unanimous[0, 1], unanimous[1, 0] = 4, 0  # 0 always beats 1
    split = np.zeros((5, 5)); split[:3, :3] = base[:3, :3]; split[3, 4], split[4, 3] = 2, 1
    return {"edge_never_compared": never, "edge_unanimous": unanimous, "edge_disconnected": split}


def run_octave(pwcmp: Path, matrices: dict[str, np.ndarray], tol: str | None) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (tmp / "in").mkdir(); (tmp / "out").mkdir()
        for name, D in matrices.items():
            np.savetxt(tmp / "in" / f"{name}.txt", D, fmt="%d")
        env = dict(os.environ)
        env.pop("PWCMP_TOL", None)
        if tol:
            env["PWCMP_TOL"] = tol
        script = (f"pwcmp_dir='{pwcmp}'; in_dir='{tmp / 'in'}'; out_dir='{tmp / 'out'}'; "
                  f"run('{HERE / 'run_pwcmp.m'}')")
        subprocess.run(["octave", "--no-gui", "--quiet", "--eval", script], check=True, env=env)
        return {name: {f"{p}/{r}": np.loadtxt(tmp / "out" / f"{name}__{p}__{r}.txt").tolist()
                       for p in PRIORS for r in REGS} for name in matrices}


def main(pwcmp: str) -> int:
    pwcmp = Path(pwcmp).resolve()
    commit = subprocess.run(["git", "-C", str(pwcmp), "rev-parse", "HEAD"], capture_output=True,
                            text=True).stdout.strip() or os.environ.get("PWCMP_COMMIT", "unknown")
    conditions, matrices = ex3_matrices(pwcmp / "examples" / "ex3_tmo_cmp_data.csv")
    for name, subjects, noise, seed in STUDIES:
        matrices[name] = study_matrix(subjects, noise, seed)
    matrices.update(edge_matrices())
    default = run_octave(pwcmp, matrices, None)
    tight = run_octave(pwcmp, matrices, "1e-12")
    moved = {m: {k: float(np.max(np.abs(np.subtract(default[m][k], tight[m][k]))))
                 for k in default[m]} for m in matrices}
    version = subprocess.run(["octave", "--version"], capture_output=True, text=True).stdout.split("\n")[0]
    FIXTURE.parent.mkdir(parents=True, exist_ok=True)
    FIXTURE.write_text(json.dumps({
        "source": "pwcmp pw_scale.m run unchanged in GNU Octave by benchmarks/pwcmp_octave/make_fixtures.py",
        "pwcmp_commit": commit, "octave": version,
        "ex3_conditions": conditions,
        "studies": {name: {"subjects": s, "noise": nz, "seed": sd} for name, s, nz, sd in STUDIES},
        "cases": {name: {"counts": matrices[name].astype(int).tolist(), "jod": default[name],
                         "jod_tol_1e-12": tight[name], "moved_with_tol_1e-12": moved[name]}
                  for name in matrices},
    }, indent=1) + "\n")
    print(f"{len(matrices)} matrices x {len(PRIORS) * len(REGS)} option sets -> {FIXTURE}")
    print("max |JOD(default tolerances) - JOD(TolFun=TolX=1e-12)| per case and option set:")
    for name, per in moved.items():
        print(f"  {name:<22} " + "  ".join(f"{k} {v:.2g}" for k, v in per.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else "/tmp/pwcmp"))
