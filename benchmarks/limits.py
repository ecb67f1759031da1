"""Goals at or next to a steering limit (issue 12, limits): the car and the car with a trailer with
|phi| <= 1.2, goals on the bound or just inside it, nothing else given but ``tol`` 1e-9.

    python benchmarks/limits.py            # about a minute on 2 cores; rewrites its section of REPORT.md
    python benchmarks/limits.py --print    # only print the table

Each plan is written to controls.csv and replayed by tests/independent_replay.py at 16 instants
inside every move: *error* is its distance to the goal, *largest |phi|* the farthest the steering
went. Target: every goal reached within tol, inside the limit at every instant sampled.
"""
from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from command import section_main
from common import ROBOTS
from independent_replay import replay_controls, requested_problem

from stratplan import load_robot, plan, write_outputs

HERE = Path(__file__).resolve().parent
SECTION = "## Goals at a limit"
LIMIT = 1.2
TOL = 1e-9
CASES = [("car", {"phi": 1.19, "y": 0.3}), ("car", {"phi": 1.2, "y": 0.3}), ("car", {"phi": -1.2, "y": 0.3}),
         ("car", {"phi": 1.2, "y": 1.0}), ("car_trailer", {"phi": 1.0, "y": 0.3}),
         ("car_trailer", {"phi": 1.1, "y": 0.3}), ("car_trailer", {"phi": 1.2, "y": 0.3}),
         ("car_trailer", {"phi": -1.2, "y": -0.3, "theta": 0.3, "theta1": 0.3}), ("car_trailer", {"phi": 1.2, "y": 2})]


def measure():
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, goal in CASES:
            path = ROBOTS / f"{name}.yaml"
            robot, text = load_robot(path), path.read_text()
            state, x0, x1 = requested_problem(text, goal=goal)
            t = time.perf_counter()
            result = plan(robot, goal=goal, tol=TOL, limits={"phi": (-LIMIT, LIMIT)})
            seconds = time.perf_counter() - t
            out = Path(tmp) / f"{name}-{len(rows)}"
            write_outputs(result, out, plots=False)
            dense = []
            final, _ = replay_controls((out / "controls.csv").read_text(), text, x0, samples=16, dense=dense)
            error = float(np.linalg.norm(final - x1))
            phi = float(np.abs(np.array(dense)[:, state.index("phi")]).max()) if dense else 0.0
            rows.append({"robot": path.name, "goal": ", ".join(f"{k} = {v:g}" for k, v in goal.items()),
                         "seconds": seconds, "moves": len(result.moves), "trials": result.trials, "error": error,
                         "phi": phi, "met": error <= TOL and phi <= LIMIT + 1e-9})
            print(f"{name} {goal}: {len(result.moves)} moves, error {error:.1e}", file=sys.stderr, flush=True)
    return rows


def section(rows) -> str:
    met = sum(r["met"] for r in rows)
    lines = [f"{SECTION}\n",
             f"Written by `python benchmarks/limits.py` ({time.strftime('%Y-%m-%d')}). The library's car and car "
             f"with a trailer, steering limited to |phi| <= {LIMIT:g}, goals on the bound or next to it, `tol` "
             f"{TOL:g} and nothing else; each plan replayed independently at 16 instants inside every move. A pass "
             "that leaves the limit is planned again with its commutators turned away from the bound "
             "(docs/method.md, \"Goals at a limit\"). *plan s* once the robot is loaded, *trial passes* every "
             f"pass planned and replayed. Target: within tol and inside the limit: **{met} of {len(rows)} met**.\n",
             "| robot | goal | plan s | moves | trial passes | error | largest \\|phi\\| | met |",
             "|---|---|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        lines.append(f"| {r['robot']} | {r['goal']} | {r['seconds']:.2f} | {r['moves']} | {r['trials']} | "
                     f"{r['error']:.1e} | {r['phi']:.6f} | {'yes' if r['met'] else '**no**'} |")
    return "\n".join(lines) + "\n"


def main(argv=None):
    return section_main(__doc__, lambda: section(measure()), SECTION, argv)


if __name__ == "__main__":
    sys.exit(main())
