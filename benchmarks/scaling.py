"""Scaling studies of stratplan's planning time: segments, order, inputs and leg groups.

Each study plans from an already loaded robot (its symbolic preparation done by a first plan, and
reported separately) and replays every plan with :func:`common.replay`.
"""
from __future__ import annotations

import time

import numpy as np

from common import ROBOTS, measure_plan
from stratplan import load_robot
from stratplan.model import build_robot
from stratplan.spec import parse_spec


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
        one = _measure(robot, repeats, task="straight", segments=1, order=k, iterations=1)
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
    """Rows {key: size, states, ...} for robots generated from their text (load counted as prep)."""
    rows = []
    for size in sizes:
        t = time.perf_counter()
        robot = build_robot(parse_spec(text_of(size), f"generated_{key}{size}.yaml"))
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


def growth_exponent(xs, ys) -> float:
    """Slope of log y against log x (least squares): y ~ x^slope."""
    xs, ys = np.log(np.asarray(xs, float)), np.log(np.asarray(ys, float))
    return float(np.polyfit(xs, ys, 1)[0])
