"""A planning problem: start, goal or path, and the options, from a task and/or explicit values."""
from __future__ import annotations

import numbers
import re
from dataclasses import dataclass, field

import numpy as np
import sympy

from ..errors import SpecError, UsageError
from ..spec.expressions import excerpt, names_infinity, parse_expression, parse_real
from ..model.robot import Robot, mapping
from ..model.start import nominal_start
from .paths import ExpressionPath, StraightPath
from .refinement import DEFAULT_MAX_MOVES, DEFAULT_TIME_LIMIT
from ..spec import PATH_VARIABLE

__all__ = ["PlanningProblem", "resolve_problem", "only_task", "parse_assignments", "parse_numbers", "parse_limits",
           "DEFAULTS"]

DEFAULTS = {"segments": 1, "tol": 1e-6, "iterations": 10}
#: a path (or its velocity) larger than this somewhere is taken to pass a pole (tan(2*pi*t) at t = 1/4)
MAX_PATH_VALUE = 1e10
#: the largest coordinate of a start or goal: float64 resolves steps of 2e-6 there, and beyond it the
#: planner's squares overflow (a goal x = 1e200 "converged" with numpy's overflow warnings)
MAX_COORDINATE = 1e10
#: the finest tol, relative to the largest coordinate of the problem: ten float64 round-offs (a
#: goal x = 1e10 at tol 1e-6 "converged" in the planner's replay and missed in an independent one)
RESOLUTION = 10 * float(np.finfo(float).eps)
#: the most segments a plan may ask for
MAX_SEGMENTS = 100_000
#: the highest order a plan may ask for (--order, a task's or the file's order)
MAX_ORDER = 8
#: the shortest and longest move_duration accepted, seconds (a shorter move's inputs grow past what a
#: robot or a CSV reader can use: 1e-300 s made |u|^2 overflow)
MOVE_DURATIONS = (1e-6, 1e6)


@dataclass
class PlanningProblem:
    task: str  # task name, or "custom"
    start: np.ndarray
    goal: np.ndarray
    path: object  # StraightPath or ExpressionPath, from start to goal
    segments: int
    order: int | str | None  # None: each stratum's own order; "auto": the smallest that spans
    tol: float
    iterations: int
    path_exprs: dict  # coordinate -> expression text, for the summary
    fixed: bool = False  # exactly `segments` pieces, each iterated (the paper's scheme)
    tube: float | None = None  # the largest distance from the path; None: none
    default_tube: bool = False  # a path planned without segments: a fraction of its extent
    limits: dict = field(default_factory=dict)  # state name -> (low, high), numbers
    max_moves: int = DEFAULT_MAX_MOVES
    time_limit: float = DEFAULT_TIME_LIMIT
    profile: str = "constant"  # the time profile of each move (planning.timing)
    input_limits: dict = field(default_factory=dict)  # input name -> the largest |u|
    move_duration: float = 1.0


def parse_assignments(text: str, what: str, example: str = "x=1,y=0.5") -> dict:
    """``"x=1, y=cos(2*pi*t)"`` -> {"x": "1", "y": "cos(2*pi*t)"}; commas inside parentheses are kept
    (``example``: of the form, in the message for a part that is not name=value)."""
    if text is None:
        return {}
    out, depth, cur = {}, 0, ""
    parts = []
    for ch in text:
        if ch in "([":
            depth += 1
        elif ch in ")]":
            depth -= 1
        if ch == "," and depth == 0:
            parts.append(cur)
            cur = ""
        else:
            cur += ch
    parts.append(cur)
    for part in parts:
        if not part.strip():
            continue
        if "=" not in part:
            raise UsageError(f"{what}: {part.strip()!r} is not of the form name=value (e.g. {what} {example})")
        key, value = part.split("=", 1)
        key = key.strip()
        if not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", key):
            raise UsageError(f"{what}: {key!r} is not a valid name")
        if key in out:
            raise UsageError(f"{what}: {key!r} is given twice")
        if not value.strip():
            raise UsageError(f"{what}: {key!r} has no value")
        out[key] = value.strip()
    return out


def parse_numbers(text: str, what: str) -> dict:
    """``"l=0.3, w=pi/8"`` -> {"l": 3/10, "w": pi/8} as real sympy numbers (for --param, --at)."""
    out = {}
    for k, v in parse_assignments(text, what).items():
        try:
            out[k] = parse_real(v)
        except SpecError as exc:
            raise UsageError(f"{what} {k}: {exc.message}") from None
    return out


def parse_limits(text: str, what: str = "--limit") -> dict:
    """``"phi=-1.2:1.2, h1=0:"`` -> {"phi": (-1.2, 1.2), "h1": (0.0, None)} (an empty side is open;
    for --limit and a batch job's ``limit``)."""
    out = {}
    for k, v in parse_assignments(text, what, "phi=-1.2:1.2,h1=0:").items():
        if v.count(":") != 1:
            raise UsageError(f"{what} {k}: give LOW:HIGH (an empty side is open), got {v!r}")
        sides = []
        for part in v.split(":"):
            if not part.strip():
                sides.append(None)
                continue
            if names_infinity(part):
                raise UsageError(f"{what} {k}: an open side is left empty ({k}=:1.2), not {part.strip()}")
            sides.append(float(parse_numbers(f"{k}={part}", what)[k]))
        out[k] = tuple(sides)
    return out


def _values(robot: Robot, values: dict, what: str, allow_t: bool = False) -> dict:
    symbols = dict(robot.spec.parameter_symbols)
    if allow_t:
        symbols[PATH_VARIABLE] = sympy.Symbol(PATH_VARIABLE, real=True)
    out = {}
    for k, v in (values or {}).items():
        if k not in robot.state:
            raise UsageError(f"{what}: {k!r} is not a state coordinate of {robot.name} "
                             f"(state: {', '.join(robot.state)})")
        if isinstance(v, sympy.Basic):
            expr = v
        else:
            try:
                expr = parse_expression(v, symbols)
            except SpecError as exc:
                raise UsageError(f"{what}, {k}: {exc.message}") from None
        expr = expr.subs(robot.subs)
        free = expr.free_symbols - ({symbols[PATH_VARIABLE]} if allow_t else set())
        if free:
            raise UsageError(f"{what}, {k}: unknown names {sorted(map(str, free))}")
        out[k] = expr
    return out


def _path_sample(f, t, n):
    """f(t) (the path or its velocity), or NaNs where it is undefined (t**0.5's velocity at 0)."""
    with np.errstate(all="raise"):
        try:
            return np.asarray(f(t), float).reshape(n)
        except (FloatingPointError, ZeroDivisionError, ValueError, OverflowError):
            return np.full(n, np.nan)


def _plain(v):
    """A number of the API as the Python int or float it equals (numpy's int64 and float32 are
    taken, and written to summary.json as plain numbers); anything else unchanged."""
    if isinstance(v, bool) or not isinstance(v, numbers.Real) or type(v) in (int, float):
        return v
    return int(v) if isinstance(v, numbers.Integral) else float(v)


def _numeric(expr, what):
    try:
        v = float(expr)
    except (TypeError, ValueError):
        if getattr(expr, "is_number", False):  # sympy's zoo, nan or a complex number
            raise UsageError(f"{what} is undefined or not real (a pole, log(0), sqrt of a negative "
                             "number); check its expression") from None
        raise UsageError(f"{what} is not a number: {expr}") from None
    if not np.isfinite(v):
        raise UsageError(f"{what} is not finite")
    if abs(v) > MAX_COORDINATE:
        raise UsageError(f"{what} = {v:g} is larger than {MAX_COORDINATE:g} in size; give the robot's "
                         "coordinates in larger units")
    return v


def only_task(robot: Robot, task: str | None, goal, path) -> str | None:
    """The task to plan: ``task``, or with no task, goal or path the robot file's only task (what
    else could be meant); None otherwise (:func:`resolve_problem` then names the file's tasks)."""
    if task is None and not goal and not path and len(robot.tasks) == 1:
        return next(iter(robot.tasks))
    return task


def resolve_problem(robot: Robot, task: str | None = None, start=None, goal=None, path=None,
                    segments=None, order=None, tol=None, iterations=None, *, fixed_segments=None, tube=None,
                    limits=None, max_moves=None, time_limit=None, profile=None, input_limits=None,
                    move_duration=None) -> PlanningProblem:
    """Combine a named task of the robot file with explicit values (explicit values win).

    ``start``/``goal``: {coordinate: number or expression}; ``path``: {coordinate: expression in t}.
    Coordinates not named keep their start value; a path fixes start and goal.
    """
    spec_task = None
    if task is not None:
        if task not in robot.tasks:
            known = ", ".join(robot.tasks) or "none"
            raise UsageError(f"unknown task {task!r} for {robot.name} (tasks: {known})")
        spec_task = robot.tasks[task]
    start, goal, path = robot.as_named(start, "--start"), robot.as_named(goal, "--goal"), robot.as_named(path, "--path")
    t_start = _values(robot, spec_task.start if spec_task else {}, "task start")
    t_goal = _values(robot, spec_task.goal if spec_task else {}, "task goal")
    t_path = _values(robot, spec_task.path if spec_task else {}, "task path", allow_t=True)
    start_v = {**t_start, **_values(robot, start, "--start")}
    if goal or path:  # explicit goal or path replaces the task's
        t_goal, t_path = {}, {}
    goal_v = {**t_goal, **_values(robot, goal, "--goal")}
    path_v = {**t_path, **_values(robot, path, "--path", allow_t=True)}
    if goal_v and path_v:
        raise UsageError("give either a goal or a path, not both (a path fixes the goal)")
    if not goal_v and not path_v:
        tasks = f" (its tasks: {', '.join(robot.tasks)})" if robot.tasks and task is None else ""
        raise UsageError(f"nothing to plan: give --task{tasks}, --goal or --path")

    x0 = nominal_start(robot)  # the robot file's start:, under the task's and the call's

    def origin(k, given, what):  # where a value came from, for its error message
        return f"--{what} {k}" if k in (given or {}) else f"task {task!r}: {what} {k}"

    for k, e in start_v.items():
        x0[robot.state.index(k)] = _numeric(e, origin(k, start, "start"))
    tsym = sympy.Symbol(PATH_VARIABLE, real=True)
    if path_v:
        exprs = []
        for i, name in enumerate(robot.state):
            if name in path_v:
                e = path_v[name]
                exprs.append(e)
                x0[i] = _numeric(e.subs(tsym, 0), f"path {name} at t=0")
            else:
                exprs.append(sympy.Float(x0[i]))
        gamma = ExpressionPath(exprs, tsym)
        samples = np.array([_path_sample(gamma.point, t, robot.n) for t in np.linspace(0, 1, 101)] +
                           [_path_sample(gamma.velocity, t, robot.n) for t in np.linspace(0, 1, 101)])
        if not np.all(np.isfinite(samples)) or np.abs(samples).max() > MAX_PATH_VALUE:
            k = int(np.argmax(~np.isfinite(samples).all(axis=1) | (np.abs(samples) > MAX_PATH_VALUE).any(axis=1)))
            what = "" if k < 101 else " (its velocity)"
            raise UsageError(f"the path is not defined{what} (infinite, or a pole) near "
                             f"t={np.linspace(0, 1, 101)[k % 101]:.3g}; check its expressions")
        x1 = gamma.point(1.0)
        path_text = {k: str(v) for k, v in path_v.items()}
    else:
        x1 = x0.copy()
        for k, e in goal_v.items():
            x1[robot.state.index(k)] = _numeric(e, origin(k, goal, "goal"))
        gamma = StraightPath(x0, x1)
        path_text = {}

    def pick(explicit, from_task, default, name, check, allowed=""):
        v = explicit if explicit is not None else (from_task if from_task is not None else default)
        v = _plain(v)
        if v is not None and not check(v):
            where = " (the robot file's value)" if explicit is None and from_task is not None else ""
            raise UsageError(f"--{name} {v!r} is out of range{where}" + (f": give {allowed}" if allowed else ""))
        return v

    def integer(lo, hi):
        return lambda v: isinstance(v, int) and not isinstance(v, bool) and lo <= v <= hi

    def positive(v):
        return isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) and v > 0

    segments_given = segments is not None or (spec_task is not None and spec_task.segments is not None)
    segments = pick(segments, spec_task.segments if spec_task else None, DEFAULTS["segments"], "segments",
                    integer(1, MAX_SEGMENTS), f"an integer from 1 to {MAX_SEGMENTS}")
    order = pick(order, spec_task.order if spec_task else None, None, "order",
                 lambda v: v == "auto" or integer(1, MAX_ORDER)(v), f"an integer from 1 to {MAX_ORDER}, or auto")
    explicit_tol, tol_given = tol is not None, tol is not None or (spec_task is not None and spec_task.tol is not None)
    tol = pick(tol, spec_task.tol if spec_task else None, DEFAULTS["tol"], "tol", lambda v: positive(v) and v < 1e3,
               "a number above 0 and below 1000")
    scale = max(1.0, float(np.abs(x0).max(initial=0.0)), float(np.abs(x1).max(initial=0.0)),
                float(np.abs(samples[:101]).max()) if path_v else 0.0)
    if tol < RESOLUTION * scale:
        what = (f"--tol {tol:g}" if explicit_tol else f"the tol {tol:g} of task {task!r}" if tol_given
                else f"the default tol {tol:g}")
        raise UsageError(f"{what} is finer than float64 resolves at coordinates of {scale:.3g} (a tol of at "
                         f"least {RESOLUTION * scale:.2g}); give a larger --tol, or the coordinates in larger units")
    iterations = pick(iterations, spec_task.iterations if spec_task else None, DEFAULTS["iterations"],
                      "iterations", integer(1, 1000), "an integer from 1 to 1000")
    fixed = bool(pick(fixed_segments, spec_task.fixed_segments if spec_task else None, False, "fixed-segments",
                      lambda v: isinstance(v, bool)))
    tube_given = tube is not None
    tube = pick(tube, spec_task.tube if spec_task else None, None, "tube", positive, "a positive number")
    if tube is not None and not path_v:  # a goal's straight line is an aim, not a path to follow
        what = "--tube" if tube_given else f"the tube of task {task!r}"
        raise UsageError(f"{what} bounds the distance from a path, and this plan has a goal only: give a --path, "
                         "or leave the tube out")
    max_moves = pick(max_moves, None, DEFAULT_MAX_MOVES, "max-moves", integer(1, 10**8), "an integer from 1 to 1e8")
    time_limit = pick(time_limit, None, DEFAULT_TIME_LIMIT, "time-limit", lambda v: positive(v) and v <= 86400,
                      "seconds above 0, at most 86400")
    profile = pick(profile, spec_task.profile if spec_task else None, "constant", "profile",
                   lambda v: v in ("constant", "smooth"))
    move_duration = pick(move_duration, robot.spec.move_duration, 1.0, "move-duration",
                         lambda v: positive(v) and MOVE_DURATIONS[0] <= v <= MOVE_DURATIONS[1],
                         "a duration from {:g} to {:g} seconds".format(*MOVE_DURATIONS))
    input_caps = dict(robot.spec.input_limits)
    for k, v in mapping(input_limits, "--max-input", "{input: number}").items():
        if k not in robot.inputs:
            raise UsageError(f"--max-input names {k!r}, which is not an input of {robot.name} "
                             f"(inputs: {', '.join(robot.inputs)})")
        if not positive(_plain(v)):
            raise UsageError(f"--max-input {k}: the limit must be a positive finite number")
        input_caps[k] = float(v)
    bounds = robot.with_limits(limits)
    _check_inside(robot, bounds, x0, "the start")
    _check_inside(robot, bounds, x1, "the goal")
    if path_v:
        check_path_inside(robot, bounds, gamma, contacts=False)  # the ground: once the path is kept on it
    return PlanningProblem(task or "custom", x0, x1, gamma, segments, order, float(tol), iterations, path_text,
                           fixed, None if tube is None else float(tube),
                           bool(path_v) and tube is None and not segments_given and not fixed, bounds, max_moves,
                           float(time_limit), profile, input_caps, float(move_duration))


def _check_inside(robot: Robot, limits: dict, x, what: str):
    """A start or goal outside the limits, or with a contact below the ground, is an input error."""
    bad = robot.limit_violation(x, limits)
    if bad is None:
        return
    _, name, value, bound = bad
    if name.startswith("contact "):
        expr = robot.spec.contacts[name[len("contact "):]]
        raise UsageError(f"{what} has {name} ({excerpt(str(expr))}) at {value:.6g}, below the ground: a contact's "
                         "expression is 0 while it touches and positive while lifted; give values that make it >= 0")
    lo, hi = limits[name]
    raise UsageError(f"{what} has {name} = {value:.6g}, outside its limits [{lo:g}, {hi:g}]; move it inside "
                     "or widen the limits (limits: in the robot file, or --limit)")


def check_path_inside(robot: Robot, limits: dict, gamma, samples: int = 201, contacts: bool = True):
    """A path that leaves the limits (or, with ``contacts``, goes below the ground) is an input error."""
    ts = np.linspace(0.0, 1.0, samples)
    bad = robot.limit_violation(gamma.points(ts), limits, contacts=contacts)
    if bad is not None:
        k, name, value, bound = bad
        raise UsageError(f"the path leaves the limits at t={ts[k]:.4g}: {name} = {value:.6g} (bound {bound:g}); "
                         "choose a path inside them")
