"""The replay's speed and accuracy on long plans (issue 12, item 6: at least 10,000 moves/s on the
trailer at 1e-12).

    python benchmarks/replay_rate.py            # about two minutes on 2 cores; rewrites its section of REPORT.md
    python benchmarks/replay_rate.py --print    # only print the table

Each plan is made once; *moves/s* is its moves over the CPU time of one `replay_moves` of them to
their end states (the replay a trial pass costs), the least of seven. *Error* is the largest
difference of the end states from a 30-digit reference (tests/independent_replay.py's
``precise_pieces``: the robot file's fields in mpmath, Gragg's midpoint rule with Richardson
extrapolation), and *DOP853's error* the same for the tests' independent replay in doubles (DOP853
at rtol 1e-13, atol 1e-14), which on long plans does not resolve 1e-12 (a robot written with a leg
template, which the reference does not read, is judged against DOP853). Target: the trailers at
10,000 moves/s or more, within 1e-12 of the reference.
"""
from __future__ import annotations

import sys
import time

import numpy as np

import common
from command import section_main

from stratplan import load_robot, plan
from stratplan.replay import replay_moves

SECTION = "## Replay speed"
RATE = 10_000
AGREE = 1e-12
#: (case, robot file, plan arguments, whether the rate target applies)
TRAILER = common.ROBOTS / "car_trailer.yaml"
CASES = [("trailer turn_round (steering limit 1.2)", TRAILER, {"task": "turn_round"}, True),
         ("trailer far_sideways (steering limit 1.2)", TRAILER, {"task": "far_sideways"}, True),
         ("two trailers to theta2 = 0.2", common.ROBOTS.parent / "tests/robots/car_two_trailers.yaml",
          {"goal": {"theta2": 0.2}, "tol": 1e-9}, True),
         ("hexapod ellipse (cascades)", common.ROBOTS / "hexapod.yaml", {"task": "ellipse"}, False)]


def measure():
    rows = []
    for case, path, kw, rated in CASES:
        robot = load_robot(path)
        result = plan(robot, **kw)
        x0, moves = result.problem.start, result.moves
        times = []
        for _ in range(7):
            t = time.process_time()
            end = replay_moves(robot, x0, moves).final
            times.append(time.process_time() - t)
        seconds = min(times)  # the least: this machine's noise only ever adds
        pieces = common.pieces_from_moves(robot, moves)
        dop853 = common.replay(robot, x0, pieces)[0]
        precise = common.precise_replay(robot, x0, pieces)  # None for a leg template
        reference = dop853 if precise is None else precise
        gap = float(np.abs(end - reference).max())
        dop853_gap = None if precise is None else float(np.abs(dop853 - precise).max())
        rate = len(moves) / seconds
        rows.append({"case": case, "moves": len(moves), "seconds": seconds, "rate": rate, "gap": gap,
                     "dop853_gap": dop853_gap, "rated": rated,
                     "met": (not rated) or (rate >= RATE and precise is not None and gap <= AGREE)})
        print(f"{case}: {rate:.0f} moves/s, {gap:.1e}", file=sys.stderr, flush=True)
    return rows


def section(rows) -> str:
    rated = [r for r in rows if r["rated"]]
    met = sum(r["met"] for r in rated)
    lines = [f"{SECTION}\n",
             f"Written by `python benchmarks/replay_rate.py` ({time.strftime('%Y-%m-%d')}). Each plan made once; "
             "*moves/s* is its moves over the CPU time of one replay to their end states (what a trial pass "
             "costs), the least of seven; *error* the largest difference of the end states from a 30-digit "
             "reference (the robot file's fields in mpmath, Gragg's midpoint rule with Richardson "
             "extrapolation: tests/independent_replay.py's `precise_pieces`), and *DOP853's error* the same "
             "for the tests' independent replay in doubles (DOP853 at rtol 1e-13, atol 1e-14), which does "
             f"not resolve {AGREE:g} on long plans. Target (issue 12): the trailers at {RATE:,} moves/s or "
             f"more, within {AGREE:g} of the reference: **{met} of {len(rated)} met**. The trailers' fields "
             "have a cycle (theta1' = sin(theta - theta1)), solved by collocation with Newton's method; the "
             "hexapod's are cascades (for comparison, no target).\n",
             "| case | moves | replay CPU s | moves/s | error | DOP853's error | met |",
             "|---|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        verdict = ("yes" if r["met"] else "**no**") if r["rated"] else "-"
        dop853 = "-" if r["dop853_gap"] is None else f"{r['dop853_gap']:.1e}"
        lines.append(f"| {r['case']} | {r['moves']} | {r['seconds']:.3g} | {r['rate']:,.0f} | {r['gap']:.1e} | "
                     f"{dop853} | {verdict} |")
    return "\n".join(lines) + "\n"


def main(argv=None):
    return section_main(__doc__, lambda: section(measure()), SECTION, argv)


if __name__ == "__main__":
    sys.exit(main())
