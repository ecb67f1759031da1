"""The replay's speed and accuracy on long plans (issue 12, item 6: at least 10,000 moves/s on the
trailer at 1e-12).

    python benchmarks/replay_rate.py            # about a minute on 2 cores; rewrites its section of REPORT.md
    python benchmarks/replay_rate.py --print    # only print the table

Each plan is made once; *moves/s* is its moves over the CPU time of one `replay_moves` of them to
their end states (the replay a trial pass costs), the least of seven. *Against DOP853* is the
largest difference of the end states from the independent replay (tests/independent_replay.py:
the robot file's fields, DOP853 at rtol 1e-13, atol 1e-14), and its own spread (the same at rtol
3e-14). Target: the trailers at 10,000 moves/s or more,
within 1e-12 of that reference, or of twice its spread where it does not resolve 1e-12.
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
        reference = common.replay(robot, x0, pieces)[0]
        gap = float(np.abs(end - reference).max())
        spread = float(np.abs(common.replay(robot, x0, pieces, rtol=3e-14)[0] - reference).max())  # its own
        rate = len(moves) / seconds
        rows.append({"case": case, "moves": len(moves), "seconds": seconds, "rate": rate, "gap": gap,
                     "spread": spread, "rated": rated,
                     "met": (not rated) or (rate >= RATE and gap <= max(AGREE, 2 * spread))})
        print(f"{case}: {rate:.0f} moves/s, {gap:.1e}", file=sys.stderr, flush=True)
    return rows


def section(rows) -> str:
    rated = [r for r in rows if r["rated"]]
    met = sum(r["met"] for r in rated)
    lines = [f"{SECTION}\n",
             f"Written by `python benchmarks/replay_rate.py` ({time.strftime('%Y-%m-%d')}). Each plan made once; "
             "*moves/s* is its moves over the CPU time of one replay to their end states (what a trial pass "
             "costs), the least of seven; *against DOP853* the largest difference of the end states from "
             "the independent replay (the robot file's fields, DOP853 at rtol 1e-13, atol 1e-14). Target "
             f"(issue 12): the trailers at {RATE:,} moves/s or more, within {AGREE:g} of it (or of twice its "
             "own spread, *DOP853 spread*: the same at rtol 3e-14 against 1e-13, where a long plan's "
             f"reference does not resolve {AGREE:g}): **{met} of {len(rated)} met**. The trailers' fields have "
             "a cycle (theta1' = sin(theta - theta1)), solved by collocation with Newton's method; the "
             "hexapod's are cascades (for comparison, no target).\n",
             "| case | moves | replay CPU s | moves/s | against DOP853 | DOP853 spread | met |",
             "|---|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        verdict = ("yes" if r["met"] else "**no**") if r["rated"] else "-"
        lines.append(f"| {r['case']} | {r['moves']} | {r['seconds']:.3g} | {r['rate']:,.0f} | {r['gap']:.1e} | "
                     f"{r['spread']:.1e} | {verdict} |")
    return "\n".join(lines) + "\n"


def main(argv=None):
    return section_main(__doc__, lambda: section(measure()), SECTION, argv)


if __name__ == "__main__":
    sys.exit(main())
