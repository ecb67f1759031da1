"""What every method of the benchmark shares: the tasks, one replay of controls on the true equations,
and the measures (final error, effort, moves).

Controls are *pieces*: (stratum, duration, u_start, u_end) with the input vector over that stratum's
inputs varying linearly from u_start to u_end (constant when equal: stratplan's moves and CasADi's
grid intervals; linear: python-control's interpolated inputs). :func:`replay` integrates them with
DOP853 at rtol 1e-12, atol 1e-13 on x' = G_S(x) u(t), with the stratum's fields compiled from the
robot file, and reports how far the contacts of each piece's stratum are from the ground when it
begins. It shares no code with the planner.
"""
from __future__ import annotations

import statistics
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ROOT / "robots"

RTOL, ATOL = 1e-12, 1e-13


@dataclass(frozen=True)
class Task:
    name: str
    robot: str  # file under robots/
    task: str  # task of that file
    smooth: bool  # one stratum: python-control takes part too
    quick: bool = True  # part of --quick
    bounds: tuple = ()  # ((state, low, high), ...): limits the peers get (stratplan has none)


TASKS = [
    Task("unicycle-parallel-park", "unicycle.yaml", "parallel_park", True),
    # without a steering limit IPOPT wanders into tan(phi) -> infinity and fails, as a user would find
    Task("car-sideways", "car.yaml", "sideways", True, bounds=(("phi", -1.2, 1.2),)),
    Task("chained5-reach", "chained5.yaml", "reach", True),
    Task("hexapod-straight", "hexapod.yaml", "straight", False),
    Task("hexapod-ellipse", "hexapod.yaml", "ellipse", False),
    Task("quadruped-forward", "quadruped.yaml", "forward", False),
    Task("octopod-forward", "octopod.yaml", "forward", False, quick=False),
]


@dataclass(frozen=True)
class Piece:
    stratum: str
    duration: float
    u0: np.ndarray
    u1: np.ndarray


def pieces_from_moves(robot, moves):
    """stratplan's moves (one input held per move) as pieces."""
    out = []
    for m in moves:
        s = robot.stratum(m.stratum)
        u = np.zeros(s.m)
        u[s.inputs.index(m.input)] = m.amplitude
        out.append(Piece(m.stratum, float(m.duration), u, u))
    return out


def replay(robot, x0, pieces):
    """(final state, largest contact value at the start of a piece on its stratum)."""
    x = np.array(x0, dtype=float)
    worst_contact = 0.0
    for p in pieces:
        s = robot.stratum(p.stratum)
        if s.contacts:
            values = robot.contact_values(x)
            worst_contact = max(worst_contact, max(abs(values[c]) for c in s.contacts))
        if p.duration <= 0:
            continue
        du = (p.u1 - p.u0) / p.duration

        def rhs(t, y, s=s, p=p, du=du):
            return s.field_matrix(y) @ (p.u0 + du * t)

        sol = solve_ivp(rhs, (0.0, p.duration), x, method="DOP853", rtol=RTOL, atol=ATOL)
        x = sol.y[:, -1] if sol.success else np.full_like(x, np.nan)
    return x, worst_contact


def effort(pieces) -> float:
    """int |u|^2 dt over the pieces (u linear on each)."""
    total = 0.0
    for p in pieces:
        a, d = p.u0, p.u1 - p.u0
        total += p.duration * (a @ a + a @ d + d @ d / 3.0)
    return float(total)


#: fast calls are repeated until they have run this long in all (a steadier median on a shared machine)
MIN_TOTAL_SECONDS = 0.5
MAX_REPEATS = 60


def median_time(fn, repeats: int):
    """(median wall seconds of at least ``repeats`` calls, the last call's value); calls faster than
    :data:`MIN_TOTAL_SECONDS` / ``repeats`` are repeated more, up to :data:`MAX_REPEATS`."""
    times, value = [], None
    while len(times) < repeats or (sum(times) < MIN_TOTAL_SECONDS and len(times) < MAX_REPEATS):
        t = time.perf_counter()
        value = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), value


def measure_plan(robot, repeats: int, **kw):
    """stratplan on a loaded robot: one plan first (it does the one-time symbolic preparation), then
    the median of repeated plans, the last one replayed. Returns (measures, result, pieces, contact
    error); ``kw`` goes to :func:`stratplan.plan`."""
    from stratplan import plan

    t = time.perf_counter()
    plan(robot, **kw)
    first = time.perf_counter() - t
    seconds, result = median_time(lambda: plan(robot, **kw), repeats)
    pieces = pieces_from_moves(robot, result.moves)
    final, contact = replay(robot, result.problem.start, pieces)
    measures = {"plan_seconds": seconds, "prep_seconds": max(0.0, first - seconds),
                "final_error": float(np.linalg.norm(final - result.problem.goal)), "moves": len(pieces),
                "passes": result.iterations}
    return measures, result, pieces, contact


def waypoints(problem):
    """The segment targets gamma(k / N), k = 1..N (the last one is the goal)."""
    n = problem.segments
    pts = [np.asarray(problem.path.point(k / n), float) for k in range(1, n + 1)]
    pts[-1] = np.asarray(problem.goal, float)
    return pts
