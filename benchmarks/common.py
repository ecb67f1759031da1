"""What every method of the benchmark shares: the tasks, one replay of controls on the true equations,
and the measures (final error, effort, moves).

Controls are *pieces*: (stratum, duration, u_start, u_end) with the input vector over that stratum's
inputs varying linearly from u_start to u_end (constant when equal: stratplan's moves and CasADi's
grid intervals; linear: python-control's interpolated inputs). :func:`replay` integrates them with
the test suite's independent replay (``tests/independent_replay.py``: the robot file's fields read
with its own evaluator, DOP853 at rtol 1e-13, atol 1e-14) and reports how far the contacts of each
piece's stratum are from the ground when it begins. It shares no code with the planner: the
planner's model gives only the names of each stratum's inputs.
"""
from __future__ import annotations

import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ROOT / "robots"
sys.path.insert(0, str(ROOT / "tests"))

from independent_replay import precise_pieces, precise_reads, replay_pieces  # noqa: E402



@dataclass(frozen=True)
class Task:
    name: str
    robot: str  # file under robots/
    task: str  # task of that file
    smooth: bool  # one stratum: python-control takes part too, and the peers get a fixed horizon
    quick: bool = True  # part of --quick
    bounds: tuple = ()  # ((state, low, high), ...): limits the peers get (stratplan: those of the robot file)
    speedup: float = 5.0  # the target: stratplan this many times faster than each peer row
    horizon: float = 10.0  # smooth tasks: the peers' time horizon (stratified: stratplan's schedule)


#: a steering limit: IPOPT wanders into tan(phi) -> infinity and fails without one, as a user would find
STEERING = (("phi", -1.2, 1.2),)

TASKS = [
    Task("unicycle-parallel-park", "unicycle.yaml", "parallel_park", True),
    Task("car-sideways", "car.yaml", "sideways", True, bounds=STEERING),
    Task("chained5-reach", "chained5.yaml", "reach", True),
    Task("trailer-sideways", "car_trailer.yaml", "sideways", True, bounds=STEERING, speedup=10.0),
    Task("trailer-far-sideways", "car_trailer.yaml", "far_sideways", True, bounds=STEERING, speedup=10.0),
    Task("trailer-turn-round", "car_trailer.yaml", "turn_round", True, bounds=STEERING, speedup=10.0),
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
    """stratplan's moves (one input held per move, or several in a polished row) as pieces."""
    from stratplan.replay import move_inputs

    out = []
    for m in moves:
        s = robot.stratum(m.stratum)
        u = np.zeros(s.m)
        for name, value in move_inputs(m):
            u[s.inputs.index(name)] = value
        out.append(Piece(m.stratum, float(m.duration), u, u))
    return out


def replay(robot, x0, pieces, rtol=1e-13):
    """(final state, largest contact value at the start of a piece on its stratum), by the
    independent replay of the robot file (DOP853 at ``rtol``, atol a tenth of it)."""
    params = {k: float(v) for k, v in robot.parameters.items()}
    return replay_pieces(Path(robot.source).read_text(), x0, _named(robot, pieces), params, rtol)


def _named(robot, pieces):
    """The pieces as (stratum, duration, u0, u1) with the inputs named, as the independent replay reads them."""
    named = []
    for p in pieces:
        inputs = robot.stratum(p.stratum).inputs
        named.append((p.stratum, p.duration, dict(zip(inputs, map(float, p.u0))), dict(zip(inputs, map(float, p.u1)))))
    return named


def precise_replay(robot, x0, pieces, digits: int = 30):
    """The final state of the pieces by the 30-digit reference (``precise_pieces``), or None for a
    robot written with a leg template (which it does not read)."""
    text = Path(robot.source).read_text()
    if not precise_reads(text):
        return None
    params = {k: float(v) for k, v in robot.parameters.items()}
    return precise_pieces(text, x0, _named(robot, pieces), params, digits)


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
                "passes": result.iterations, "converged": bool(result.converged),
                "trial_passes": getattr(result, "trials", 0)}
    return measures, result, pieces, contact


def waypoints(problem):
    """The segment targets gamma(k / N), k = 1..N (the last one is the goal)."""
    n = problem.segments
    pts = [np.asarray(problem.path.point(k / n), float) for k in range(1, n + 1)]
    pts[-1] = np.asarray(problem.goal, float)
    return pts
