"""``--profile smooth`` against ``constant`` on every task of the robot library (issue 14): the same
plan with each profile, written to controls.csv and replayed by tests/independent_replay.py (which
rebuilds u(s) = a (1 - cos(2 pi s / T)) from the file), from the start the task asks for: in 30
digits (``precise_controls``) for files of explicit strata, by DOP853 for leg templates.

    python benchmarks/profiles.py            # about 8 minutes on 2 cores; rewrites its section of REPORT.md
    python benchmarks/profiles.py --print    # only print the table

Target: the two replayed final errors agree to 1e-12 on every task (a move drives one input, so its
flow depends only on the integral of u).
"""
from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

from command import section_main
from common import ROBOTS
from independent_replay import precise_controls, precise_reads, replay_controls, requested_problem

from stratplan import load_robot, plan, write_outputs

HERE = Path(__file__).resolve().parent
SECTION = "## Smooth profiles on every library task"
AGREE = 1e-12


def library_tasks():
    for path in sorted(ROBOTS.glob("*.yaml")):
        for task in (yaml.safe_load(path.read_text()).get("tasks") or {}):
            yield path, task


def measure():
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for path, task in library_tasks():
            robot = load_robot(path)
            text = path.read_text()
            _, x0, x1 = requested_problem(text, task=task)
            precise = precise_reads(text)  # the 30-digit reference reads explicit strata
            finals, errors, moves, resolution = {}, {}, 0, 0.0
            for profile in ("constant", "smooth"):
                result = plan(robot, task, profile=profile)
                out = Path(tmp) / f"{path.stem}-{task}-{profile}"
                write_outputs(result, out, plots=False)
                controls = (out / "controls.csv").read_text()
                finals[profile] = (precise_controls(controls, text, x0) if precise
                                   else replay_controls(controls, text, x0)[0])
                errors[profile] = float(np.linalg.norm(finals[profile] - x1))
                moves = len(result.moves)
                # the two replays of one plan (the reference and stratplan's own): how finely they can
                # see, for the plan of either profile (DOP853 meets a smooth input with other steps)
                resolution = max(resolution, float(np.abs(finals[profile] - result.final).max()))
            gap = float(np.abs(finals["smooth"] - finals["constant"]).max())
            same = abs(errors["smooth"] - errors["constant"])
            rows.append({"robot": path.name, "task": task, "reference": "30 digits" if precise else "DOP853",
                         "moves": moves, "constant": errors["constant"],
                         "smooth": errors["smooth"], "same": same, "gap": gap, "resolution": resolution,
                         "met": same <= AGREE})
            print(f"{path.name} {task}: gap {gap:.1e}", file=sys.stderr, flush=True)
    return rows


def section(rows) -> str:
    met = sum(r["met"] for r in rows)
    lines = [f"{SECTION}\n",
             f"Written by `python benchmarks/profiles.py` ({time.strftime('%Y-%m-%d')}). Each task planned "
             "with `--profile constant` and `--profile smooth`, both controls.csv replayed from the task's start "
             "by the *reference*: the 30-digit replay (tests/independent_replay.py's `precise_controls`, the "
             "robot file's fields in mpmath) for files of explicit strata, the independent replay (DOP853 at "
             "rtol 1e-13) for leg templates. *error* is each one's distance to the task's goal, *difference* "
             "between the two errors, *gap* the largest difference of the two replayed final states, and "
             "*resolution* how far the reference and stratplan's own replay of one plan end apart, the "
             "larger of the two profiles' plans (what two replays of one plan can tell apart). Target (issue 14): the same replayed error "
             f"to {AGREE:g} on every task: **{met} of {len(rows)} met**.\n",
             "| robot | task | reference | moves | error, constant | error, smooth | difference | gap | resolution | met |",
             "|---|---|---|---:|---:|---:|---:|---:|---:|---|"]
    misses = [r for r in rows if not r["met"]]
    if misses:
        said = [f"{r['robot']} {r['task']} ({r['moves']} moves: difference {r['same']:.1e}, "
                + ("within what two replays of the same plan tell apart, " if r["gap"] <= 2 * r["resolution"]
                   else "more than two replays of the same plan differ, ") + f"{r['resolution']:.1e})" for r in misses]
        lines.insert(2, "Not met: " + "; ".join(said) + ".\n")
    for r in rows:
        lines.append(f"| {r['robot']} | {r['task']} | {r['reference']} | {r['moves']} | {r['constant']:.1e} | {r['smooth']:.1e} | "
                     f"{r['same']:.1e} | {r['gap']:.1e} | {r['resolution']:.1e} | {'yes' if r['met'] else '**no**'} |")
    return "\n".join(lines) + "\n"


def main(argv=None):
    return section_main(__doc__, lambda: section(measure()), SECTION, argv)


if __name__ == "__main__":
    sys.exit(main())
