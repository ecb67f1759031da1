"""The stratified Lafferriere-Sussmann planner (paper Sections 2 and 4).

One pass: fictitious inputs along gamma (Eq. 4 on the stratified extended system, Eq. 10), backward
P. Hall coordinates h' = A(h) v on each stratum (Eq. 7), then moves per stratum in blocks, executed
one after another (exact when the strata are decoupled). Passes are iterated from the state the
replay really reaches, and a path is tracked in segments, each planned from where the last ended.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

from .errors import PlanningError
from .extended import ExtendedSystem
from .model import Robot
from .moves import synthesize_moves
from .paths import PathPiece, StraightPath
from .problem import PlanningProblem, resolve_problem
from .replay import replay_moves

__all__ = ["PlannedMove", "PassRecord", "PlanResult", "plan", "plan_pass", "backward_coordinates", "extended_system",
           "MOVE_DURATION", "COORD_RTOL"]

#: the largest order ``--order auto`` tries, and that a failing order's message searches up to
MAX_AUTO_ORDER = 6
#: each move holds its input for this long
MOVE_DURATION = 1.0
#: tolerances for integrating h' = A(h) v
COORD_RTOL = 1e-12
COORD_ATOL = 1e-13


@dataclass(frozen=True)
class PlannedMove:
    """One row of controls.csv: input ``input`` of stratum ``stratum`` held at ``amplitude``."""

    segment: int
    iteration: int
    stratum: str
    input: str
    amplitude: float
    duration: float = MOVE_DURATION


@dataclass
class PassRecord:
    segment: int
    iteration: int
    target: np.ndarray
    reached: np.ndarray
    error: float
    moves: int


@dataclass
class PlanResult:
    robot: Robot
    problem: PlanningProblem
    moves: list
    passes: list
    final: np.ndarray
    error: float
    converged: bool
    times: np.ndarray
    states: np.ndarray
    move_of_sample: np.ndarray
    orders: dict
    extended_fields: list
    seconds: dict = field(default_factory=dict)

    @property
    def iterations(self) -> int:
        return len(self.passes)

    def segment_errors(self):
        out = {}
        for p in self.passes:
            out[p.segment] = p.error
        return [out[k] for k in sorted(out)]


def extended_system(robot: Robot, strata, orders: dict) -> ExtendedSystem:
    """The extended system for these strata and orders, built once per robot (cached)."""
    cache = robot.__dict__.setdefault("_extended_cache", {})
    key = (tuple(s.name for s in strata), tuple(sorted(orders.items())))
    if key not in cache:
        cache[key] = ExtendedSystem(robot, strata, orders)
    return cache[key]


def choose_extended_system(robot: Robot, strata, problem: PlanningProblem) -> ExtendedSystem:
    """The extended system at the problem's order (``"auto"``: the smallest uniform order up to
    :data:`MAX_AUTO_ORDER` that spans along the path). PlanningError when the order cannot span,
    naming the missing directions and the smallest order that would."""
    if problem.order == "auto":
        candidates = range(1, MAX_AUTO_ORDER + 1)
    else:
        orders = {s.name: problem.order if problem.order is not None else s.order for s in strata}
        ext = extended_system(robot, strata, orders)
        failure = ext.rank_failure(problem.path)
        if failure is None:
            return ext
        candidates = range(max(orders.values()) + 1, MAX_AUTO_ORDER + 1)
    for k in candidates:
        higher = extended_system(robot, strata, {s.name: k for s in strata})
        if higher.rank_failure(problem.path) is None:
            if problem.order == "auto":
                return higher
            t, x = failure
            raise PlanningError(f"at the chosen order {_order_text(orders)} {ext.rank_message(x, t, hint=False)}; the "
                                f"smallest order that spans along the path is {k}: use --order {k} "
                                "(or --order auto)")
        if problem.order == "auto":
            ext, failure = higher, higher.rank_failure(problem.path)
    t, x = failure
    from .analysis import check_controllability

    at = dict(zip(robot.state, map(float, x)))
    rep = check_controllability(robot, at=at, depth=MAX_AUTO_ORDER)
    verdict = ("controllable there" if rep.controllable else
               f"not controllable there (rank {rep.rank} of {rep.dimension}, missing: {'; '.join(rep.missing)})")
    raise PlanningError(f"{ext.rank_message(x, t, hint=False)}; no order up to {MAX_AUTO_ORDER} spans along the path; "
                        f"check-controllability at that state: {verdict}")


def _order_text(orders: dict) -> str:
    values = set(orders.values())
    return str(values.pop()) if len(values) == 1 else ", ".join(f"{k}={v}" for k, v in orders.items())


def backward_coordinates(ext: ExtendedSystem, gamma, degree: int | None = None) -> list:
    """h(1) per stratum: integrate h' = A(h) v (Eq. 7) with the fictitious inputs v(t) of Eq. 4
    along gamma (on the fields of degree <= ``degree``); every coordinate is integrated, also those
    whose input is zero."""
    dims = ext.block_dims
    offsets = np.cumsum([0] + dims)
    algebras = ext.algebras

    def rates(t, H):
        v = ext.split(ext.fictitious_inputs(gamma.point(t), gamma.velocity(t), t, degree))
        return np.concatenate([algebras[b].backward_rates(H[offsets[b]:offsets[b + 1]], v[b])
                               for b in range(len(dims))])

    sol = solve_ivp(rates, (0.0, 1.0), np.zeros(offsets[-1]), method="DOP853",
                    rtol=COORD_RTOL, atol=COORD_ATOL)
    if not sol.success:
        raise PlanningError(f"integrating the P. Hall coordinates failed: {sol.message}")
    H = sol.y[:, -1]
    return [H[offsets[b]:offsets[b + 1]] for b in range(len(dims))]


def plan_pass(ext: ExtendedSystem, gamma, degree: int | None = None) -> list:
    """One pass of the algorithm along gamma (s in [0, 1]): per stratum, in blocks, the moves
    (stratum, input, amplitude) realising its backward P. Hall product."""
    out = []
    for b, h in enumerate(backward_coordinates(ext, gamma, degree)):
        stratum = ext.strata[b]
        for mv in synthesize_moves(ext.algebras[b], h, ext.reductions[b]):
            out.append((stratum.name, stratum.inputs[mv.generator], float(mv.amplitude)))
    return out


def plan(robot: Robot, task: str | None = None, *, start=None, goal=None, path=None, segments=None,
         order=None, tol=None, iterations=None, samples_per_move: int = 8,
         problem: PlanningProblem | None = None) -> PlanResult:
    """Plan controls for a task of the robot file or an explicit start/goal/path.

    >>> robot = load_robot("robots/hexapod.yaml")            # doctest: +SKIP
    >>> result = plan(robot, "straight")                     # doctest: +SKIP
    >>> result.error, len(result.moves)                      # doctest: +SKIP
    """
    if problem is None:
        problem = resolve_problem(robot, task, start, goal, path, segments, order, tol, iterations)
    seconds = {"analysis": 0.0, "planning": 0.0, "replay": 0.0}
    t = time.perf_counter()
    bottom = robot.bottom_stratum(problem.start)
    goal_stratum = robot.bottom_stratum(problem.goal)
    if goal_stratum is not bottom:
        raise PlanningError(f"start is on stratum {bottom.name} but the goal is on {goal_stratum.name}; "
                            "start and goal must lie on the same bottom stratum (put the goal's "
                            "contacts down)")
    strata = robot.strata_around(bottom)
    ext = choose_extended_system(robot, strata, problem)
    orders = ext.orders
    input_degree = ext.spanning_degree(problem.path)
    seconds["analysis"] += time.perf_counter() - t

    x = problem.start.copy()
    moves, passes = [], []
    times, states, owner = [np.array([0.0])], [x[None, :].copy()], [np.array([-1])]
    clock = 0.0
    converged = True
    n_seg = problem.segments
    for seg in range(n_seg):
        t0, t1 = seg / n_seg, (seg + 1) / n_seg
        target = problem.path.point(t1)
        err = float(np.linalg.norm(x - target))
        for it in range(problem.iterations):
            if err <= problem.tol:
                break
            gamma = PathPiece(problem.path, t0, t1, x) if it == 0 else StraightPath(x, target)
            tp = time.perf_counter()
            step = plan_pass(ext, gamma, input_degree)
            seconds["planning"] += time.perf_counter() - tp
            new = [PlannedMove(seg + 1, it + 1, s, u, a) for s, u, a in step]
            tr = time.perf_counter()
            rep = replay_moves(robot, x, new, samples_per_move, t0=clock)
            seconds["replay"] += time.perf_counter() - tr
            base = len(moves)
            moves.extend(new)
            times.append(rep.times[1:])
            states.append(rep.states[1:])
            owner.append(rep.move_index[1:] + base)
            clock += sum(m.duration for m in new)
            x = rep.final
            err = float(np.linalg.norm(x - target))
            passes.append(PassRecord(seg + 1, it + 1, target, x.copy(), err, len(new)))
        if err > problem.tol:
            converged = False
    final_error = float(np.linalg.norm(x - problem.goal))
    labels = [c.label for c, d in zip(ext.columns, ext.column_degree) if d <= input_degree]
    return PlanResult(robot, problem, moves, passes, x, final_error, converged,
                      np.concatenate(times), np.concatenate(states), np.concatenate(owner),
                      orders, labels, seconds)
