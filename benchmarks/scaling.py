"""Scaling studies of stratplan's planning time: segments, order, inputs and leg groups.

Each study plans from an already loaded robot (its symbolic preparation done by a first plan, and
reported separately) and replays every plan with :func:`common.replay`.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from common import ROBOTS, measure_plan
from stratplan import load_robot


def _measure(robot, repeats, **kw):
    return measure_plan(robot, repeats, **kw)[0]


def segments_study(counts, repeats):
    robot = load_robot(ROBOTS / "hexapod.yaml", cache=False)
    return [{"segments": k, **_measure(robot, repeats, task="ellipse", segments=k)} for k in counts]


def order_study(orders, repeats):
    """The hexapod straight task in one segment: one pass (the nilpotent approximation's own error)
    and iterated to 1e-10, at each order."""
    robot = load_robot(ROBOTS / "hexapod.yaml", cache=False)
    rows = []
    for k in orders:
        one = _measure(robot, repeats, task="straight", segments=1, order=k, iterations=1, fixed_segments=True)
        full = _measure(robot, repeats, task="straight", segments=1, order=k, tol=1e-10)
        rows.append({"order": k, **one, "iterated_seconds": full["plan_seconds"],
                     "iterated_error": full["final_error"], "iterated_moves": full["moves"]})
    return rows


def free_step2_text(m: int) -> str:
    """x_j' = u_j, z_ij' = x_i u_j (i < j): nilpotent of step 2 on m inputs, n = m + m(m-1)/2."""
    xs = [f"x{j}" for j in range(1, m + 1)]
    zs = [(i, j) for j in range(1, m + 1) for i in range(1, j)]
    state = xs + [f"z{i}_{j}" for i, j in zs]
    lines = [f"name: free_step2_m{m}", f"state: [{', '.join(state)}]", "order: 2", "strata:",
             "  - name: smooth", "    fields:"]
    for j in range(1, m + 1):
        comps = {f"x{j}": "1", **{f"z{i}_{j}": f"x{i}" for i, jj in zs if jj == j}}
        lines.append(f"      u{j}: {{{', '.join(f'{k}: {v}' for k, v in comps.items())}}}")
    goal = {**{x: 0.3 for x in xs}, **{f"z{i}_{j}": 0.2 for i, j in zs}}
    lines.append("tasks:")
    lines.append(f"  reach: {{goal: {{{', '.join(f'{k}: {v}' for k, v in goal.items())}}}}}")
    return "\n".join(lines) + "\n"


def _generated_study(key, sizes, text_of, repeats, **kw):
    """Rows {key: size, states, ...} for robots generated from their text (written to a file, which the
    independent replay reads; the load counted as prep)."""
    import tempfile

    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for size in sizes:
            path = Path(folder) / f"generated_{key}{size}.yaml"
            path.write_text(text_of(size))
            t = time.perf_counter()
            robot = load_robot(path, cache=False)
            load = time.perf_counter() - t
            r = _measure(robot, repeats, **kw)
            rows.append({key: size, "states": robot.n, **r, "prep_seconds": r["prep_seconds"] + load})
    return rows


def inputs_study(ms, repeats):
    return _generated_study("inputs", ms, free_step2_text, repeats, task="reach")


def walker_text(groups: int) -> str:
    """A walker of ``groups`` leg groups (wave gait: at most one group in the air), as a leg template;
    each stance group pushes the body along its heading and yaws it by side * l / groups."""
    names = [f"G{k}" for k in range(1, groups + 1)]
    sides = [1 if k % 2 == 0 else -1 for k in range(groups)]
    return (f"name: walker{groups}\nparameters: {{l: 0.5}}\nstate: [x, y, theta]\nlegs:\n"
            f"  names: [{', '.join(names)}]\n  parameters: {{side: [{', '.join(map(str, sides))}]}}\n"
            "  coordinates: [phi, h]\n  contact: h\n  inputs:\n    swing:\n"
            f"      stance: {{x: cos(theta)/{groups}, y: sin(theta)/{groups}, theta: side*l/{groups}, phi: 1}}\n"
            "      air: {phi: 1}\n    lift:\n      air: {h: 1}\n"
            f"  allowed: {{min_down: {groups - 1}}}\norder: 2\n"
            "tasks:\n  forward: {goal: {x: 0.5, y: 0.1}}\n")


def legs_study(counts, repeats):
    return _generated_study("groups", counts, walker_text, repeats, task="forward", tol=1e-10)


#: the car with a trailer as a new user writes it: no limits, nothing but the goal (issue 12)
PLAIN_TRAILER = ROBOTS.parent / "tests/robots/car_trailer_plain.yaml"
#: (name, a library robot file or a path, goal): reached with nothing but the goal, to tol 1e-9, in under 1 s
FAR_GOALS = [
    ("trailer sideways (y = 0.5)", PLAIN_TRAILER, {"y": 0.5}),
    ("trailer at y = 2", PLAIN_TRAILER, {"y": 2}),
    ("trailer turning round", PLAIN_TRAILER, {"theta": "pi", "theta1": "pi"}),
    ("car at y = 2", "car.yaml", {"y": 2}),
    ("unicycle at y = 50", "unicycle.yaml", {"y": 50}),
    ("hexapod at x = 50", "hexapod.yaml", {"x": 50}),
]
FAR_GOAL_TOL = 1e-9
FAR_GOAL_SECONDS = 1.0


def far_goals_study(repeats):
    """Each of :data:`FAR_GOALS` with the defaults (only the goal given): planning time (median, the
    robot loaded and prepared), the replayed error and whether it converged."""
    rows = []
    for name, source, goal in FAR_GOALS:
        path = source if isinstance(source, Path) else ROBOTS / source
        robot = load_robot(path, cache=False)
        r = _measure(robot, repeats, goal=goal, tol=FAR_GOAL_TOL)
        rows.append({"case": name, "robot": path.name, "goal": goal, **r})
    return rows


def growth_exponent(xs, ys) -> float:
    """Slope of log y against log x (least squares): y ~ x^slope."""
    xs, ys = np.log(np.asarray(xs, float)), np.log(np.asarray(ys, float))
    return float(np.polyfit(xs, ys, 1)[0])
