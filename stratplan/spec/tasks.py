"""The ``tasks:`` section: named starts, goals or paths, with their planning options."""
from __future__ import annotations

from dataclasses import dataclass

import sympy

from .validate import MAX_ORDER, PATH_VARIABLE, Validator

__all__ = ["TaskSpec", "read_task", "read_values", "TASK_KEYS"]

TASK_KEYS = {"start": False, "goal": False, "path": False, "segments": False, "order": False,
             "iterations": False, "tol": False, "tube": False, "fixed_segments": False, "profile": False,
             "description": False}


@dataclass
class TaskSpec:
    name: str
    start: dict  # state name -> sympy expression over parameters
    goal: dict
    path: dict  # state name -> sympy expression over parameters and t
    segments: int | None
    order: int | None
    iterations: int | None
    tol: float | None
    description: str = ""
    tube: float | None = None  # the largest distance from the path (path tasks)
    fixed_segments: bool | None = None  # True: exactly `segments` pieces, as the paper
    profile: str | None = None  # constant or smooth


def read_values(r: Validator, value, mark, state, symbols, where: str, key: str, prefix: str | None = None) -> dict:
    """{coordinate: expression} of a start, goal or path (``where``: "task 'x'" or "the robot file");
    ``prefix`` begins the message of a name that is not a coordinate (default: ``where:``)."""
    if value is None:
        return {}
    m = r.mapping(value, mark, f"{key} of {where}")
    out, prefix = {}, f"{where}:" if prefix is None else prefix
    for coord, expr in m.items():
        r.member(coord, state, m.key_marks[coord], f"{prefix} {coord!r} is not a state coordinate", "state")
        out[coord] = r.expr(expr, symbols, m.value_marks[coord], f"{where}, {key} of {coord}")
    return out


def read_task(r: Validator, name, value, mark, state, parameter_symbols) -> TaskSpec:
    t = r.mapping(value, mark, f"task {name!r}")
    r.check_keys(t, TASK_KEYS, f"task {name!r}")
    path_symbols = dict(parameter_symbols)
    path_symbols[PATH_VARIABLE] = sympy.Symbol(PATH_VARIABLE, real=True)
    parts = {}
    for key in ("start", "goal", "path"):
        parts[key] = read_values(r, t.get(key), t.value_marks.get(key), state,
                                 path_symbols if key == "path" else parameter_symbols, f"task {name!r}", key)
    if parts["path"] and parts["goal"]:
        raise r.err(f"task {name!r} has both a path and a goal; a path fixes the goal (its value at t=1)",
                    t.key_marks["goal"])
    if not parts["path"] and not parts["goal"]:
        raise r.err(f"task {name!r} needs a goal or a path", t.mark)
    segments = r.integer(t["segments"], t.value_marks["segments"], f"segments of task {name!r}", 1, 100000) \
        if "segments" in t else None
    order = None
    if "order" in t:
        order = "auto" if t["order"] == "auto" else \
            r.integer(t["order"], t.value_marks["order"], f"order of task {name!r} (or auto)", 1, MAX_ORDER)
    iterations = r.integer(t["iterations"], t.value_marks["iterations"], f"iterations of task {name!r}", 1, 1000) \
        if "iterations" in t else None
    tol = r.positive(t["tol"], t.value_marks["tol"], f"tol of task {name!r}") if "tol" in t else None
    tube = r.positive(t["tube"], t.value_marks["tube"], f"tube of task {name!r}") if "tube" in t else None
    fixed = r.boolean(t["fixed_segments"], t.value_marks["fixed_segments"], f"fixed_segments of task {name!r}") \
        if "fixed_segments" in t else None
    profile = None
    if "profile" in t:
        profile = r.member(t["profile"], ("constant", "smooth"), t.value_marks["profile"],
                           f"profile of task {name!r} must be constant or smooth, not {str(t['profile'])[:40]!r}")
    desc = t.get("description") or ""
    return TaskSpec(name, parts["start"], parts["goal"], parts["path"], segments, order, iterations, tol,
                    str(desc), tube, fixed, profile)
