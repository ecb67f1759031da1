"""Goals at or next to a limit (issue 12, limits): the car and the car with a trailer with |phi| <= 1.2,
the hexapod, the biped and the coupled walker with their legs' angles limited, and the quadruped and
the octopod with the body's heading limited, goals on a bound or just inside it, nothing else given
but ``tol`` 1e-9.

    python benchmarks/limits.py            # about three minutes on 2 cores; rewrites its section of REPORT.md
    python benchmarks/limits.py --print    # only print the table

Each plan is written to controls.csv and replayed by tests/independent_replay.py at 16 instants
inside every move: *error* is its distance to the goal, *largest |q|* the farthest each limited
coordinate went (every limit here is symmetric). Target: every goal reached within tol, inside the
limits at every instant sampled.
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
TOL = 1e-9
STEERING = {"phi": (-1.2, 1.2)}


def legs(bound):
    return {"phi1": (-bound, bound), "phi2": (-bound, bound)}


#: the body's heading of a legged robot
HEADING = {"theta": (-0.2, 0.2)}

CASES = [("car", {"phi": 1.19, "y": 0.3}, STEERING), ("car", {"phi": 1.2, "y": 0.3}, STEERING),
         ("car", {"phi": -1.2, "y": 0.3}, STEERING), ("car", {"phi": 1.2, "y": 1.0}, STEERING),
         ("car_trailer", {"phi": 1.0, "y": 0.3}, STEERING), ("car_trailer", {"phi": 1.1, "y": 0.3}, STEERING),
         ("car_trailer", {"phi": 1.2, "y": 0.3}, STEERING),
         ("car_trailer", {"phi": -1.2, "y": -0.3, "theta": 0.3, "theta1": 0.3}, STEERING),
         ("car_trailer", {"phi": 1.2, "y": 2}, STEERING),
         ("hexapod", {"x": 1, "phi1": 0.2}, legs(0.2)), ("hexapod", {"x": -1, "phi1": 0.2}, legs(0.2)),
         ("hexapod", {"x": 1, "y": 0.5, "phi2": 0.2}, legs(0.2)),
         ("hexapod", {"x": 1, "phi1": 0.2, "phi2": -0.2}, legs(0.2)), ("hexapod", {"x": 2, "phi1": 0.3}, legs(0.3)),
         ("biped", {"x": 1, "phi1": 0.2}, legs(0.2)),
         # both legs at the upper bound: no block order keeps both inside, the walk retreats
         ("hexapod", {"x": 0.5, "y": -0.25, "phi1": 0.5, "phi2": 0.5}, legs(0.5)),
         ("coupled_walker", {"x": 0.2, "y": 0.2, "phi1": -0.5}, legs(0.5)),
         # the same, farther: the legs near the bound all along the straight path, the steps shrink
         # long before the last approach; a detour swings them to the middle (docs/method.md, rule 4)
         ("hexapod", {"x": 0.71, "y": -0.47, "phi1": 0.5, "phi2": 0.5}, legs(0.5)),
         # started steered hard, the steering kept: a pass near the pole of tan(phi) contracts poorly,
         # a detour walks with the wheels straight (start, as the fourth item)
         ("car_trailer", {"y": 0.5}, STEERING, {"phi": 1.2}),
         ("car_trailer", {"y": 0.5}, STEERING, {"phi": -1.19, "theta1": 0.4}),
         # the body's heading on its bound: a left and a right leg's stance swings turn it opposite
         # ways, so their commutator is turned cyclically to go to the inside only (moves.word_for)
         ("quadruped", {"x": 1, "theta": 0.2}, HEADING), ("octopod", {"x": 1, "theta": 0.2}, HEADING),
         ("quadruped", {"x": 1, "y": 0.3, "theta": -0.2}, HEADING),
         # a tight limit that every commutator crosses, whichever way it is turned: squeezed, the
         # limited field's moves shrink and the other's grow (moves.squeeze, stop 35)
         ("unicycle", {"y": 1}, {"theta": (-0.01, 0.01)}), ("car", {"y": 0.5}, {"phi": (-0.05, 0.05)}),
         ("car_trailer", {"y": 0.5}, {"phi": (-0.3, 0.3)}), ("chained5", {"x5": 0.5}, {"x2": (-0.1, 0.1)})]


def measure():
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, goal, limits, *start in CASES:
            start = start[0] if start else None
            path = ROBOTS / f"{name}.yaml"
            robot, text = load_robot(path), path.read_text()
            state, x0, x1 = requested_problem(text, start=start, goal=goal)
            t = time.perf_counter()
            result = plan(robot, start=start, goal=goal, tol=TOL, limits=limits)
            seconds = time.perf_counter() - t
            out = Path(tmp) / f"{name}-{len(rows)}"
            write_outputs(result, out, plots=False)
            dense = []
            final, _ = replay_controls((out / "controls.csv").read_text(), text, x0, samples=16, dense=dense)
            error = float(np.linalg.norm(final - x1))
            dense = np.array(dense if dense else [x0])
            farthest = {k: float(np.abs(dense[:, state.index(k)]).max()) for k in limits}
            told = ", ".join(f"{k} = {v:g}" for k, v in goal.items())
            if start:
                told += " from " + ", ".join(f"{k} = {v:g}" for k, v in start.items())
            rows.append({"robot": path.name, "limits": limits, "goal": told,
                         "seconds": seconds, "moves": len(result.moves), "trials": result.trials, "error": error,
                         "farthest": farthest,
                         "met": error <= TOL and all(farthest[k] <= limits[k][1] + 1e-9 for k in limits)})
            print(f"{name} {goal}: {len(result.moves)} moves, error {error:.1e}", file=sys.stderr, flush=True)
    return rows


def section(rows) -> str:
    met = sum(r["met"] for r in rows)
    lines = [f"{SECTION}\n",
             f"Written by `python benchmarks/limits.py` ({time.strftime('%Y-%m-%d')}). The library's car and car "
             "with a trailer with the steering limited to |phi| <= 1.2, and the hexapod, the biped and the coupled "
             "walker with their legs' angles limited, the quadruped and the octopod with the body's heading limited "
             "to |theta| <= 0.2, and four tight limits (the unicycle's heading, the car's and the trailer's steering, chained5's x2); goals on a bound or next to it (two from a start steered to the limit), `tol` "
             f"{TOL:g} and nothing else; each plan replayed independently at 16 instants inside every move. A pass "
             "that leaves a limit is planned again with its commutators turned away from the bound (mirrored, or for "
             "two legs that turn the body opposite ways turned cyclically, or where it still crosses squeezed: the "
             "limited field's moves shorter, the others' longer) and its strata's "
             "blocks in the order that keeps the limited coordinates inside, and a last approach that lands on a "
             "bound with an error left retreats from it "
             "(docs/method.md, \"Goals at a limit\"); a walk whose steps become short takes a detour with the "
             "coordinates one field moves alone set elsewhere (rule 4). *plan s* once the robot is loaded, *trial passes* every "
             f"pass planned and replayed. Target: within tol and inside the limits: **{met} of {len(rows)} met**.\n",
             "| robot | goal | limits | plan s | moves | trial passes | error | largest \\|q\\| | met |",
             "|---|---|---|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        limits = ", ".join(f"\\|{k}\\| <= {v[1]:g}" for k, v in r["limits"].items())
        farthest = ", ".join(f"{k} {v:.6f}" for k, v in r["farthest"].items())
        lines.append(f"| {r['robot']} | {r['goal']} | {limits} | {r['seconds']:.2f} | {r['moves']} | {r['trials']} | "
                     f"{r['error']:.1e} | {farthest} | {'yes' if r['met'] else '**no**'} |")
    if met < len(rows):
        lines.append("\nWhy a row is not met: docs/method.md, \"Goals at a limit\" (the last paragraph).")
    return "\n".join(lines) + "\n"


def main(argv=None):
    return section_main(__doc__, lambda: section(measure()), SECTION, argv)


if __name__ == "__main__":
    sys.exit(main())
