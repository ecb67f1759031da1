"""The stratified Lafferriere-Sussmann planner (paper Sections 2 and 4).

One pass: fictitious inputs along gamma (Eq. 4 on the stratified extended system, Eq. 10), backward
P. Hall coordinates h' = A(h) v on each stratum (Eq. 7), then moves per stratum in blocks, executed
one after another (exact when the strata are decoupled). Passes are iterated from the state the
replay really reaches, and a path is tracked in segments, each planned from where the last ended.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.integrate import solve_ivp

from ..chebyshev import NODE_COUNTS, cumulative_integral, resolved
from ..chebyshev import nodes as cheb_nodes
from ..errors import PlanningError, UsageError
from .extended import ExtendedSystem, merged_block, stratum_block
from ..lie.algebra import nilpotent_dimension
from ..model.robot import Robot
from .moves import synthesize_moves
from .paths import PathPiece, ShiftedPath, StraightPath
from .problem import PlanningProblem, resolve_problem
from ..replay import replay_moves
from .transitions import DEFAULT_CLEARANCE, add_clearance, lift_to, lower_contacts

__all__ = ["PlannedMove", "PassRecord", "PlanResult", "plan", "plan_pass", "backward_coordinates", "extended_system",
           "MOVE_DURATION", "COORD_RTOL"]

#: the largest order ``--order auto`` tries, and that a failing order's message searches up to
MAX_AUTO_ORDER = 6
#: the largest free nilpotent algebra a block may need (its structure constants are dense, dim^3)
MAX_ALGEBRA_DIM = 400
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
    orders: dict
    extended_fields: list
    seconds: dict = field(default_factory=dict)
    samples_per_move: int = 8

    @property
    def iterations(self) -> int:
        return len(self.passes)

    def _trajectory(self):
        # sampled on first use (plots, trajectory.csv): replaying the moves from the start again
        # gives the same states the planner reached, move by move
        if "_replayed" not in self.__dict__:
            self._replayed = replay_moves(self.robot, self.problem.start, self.moves, self.samples_per_move)
        return self._replayed

    @property
    def times(self) -> np.ndarray:
        """Sample times of the replayed trajectory (``samples_per_move`` per move, and t = 0)."""
        return self._trajectory().times

    @property
    def states(self) -> np.ndarray:
        """Replayed states at :attr:`times`, one row each."""
        return self._trajectory().states

    @property
    def move_of_sample(self) -> np.ndarray:
        """Index of the move each sample belongs to (-1 for the start)."""
        index = self._trajectory().move_index.copy()
        index[0] = -1
        return index

    def segment_errors(self):
        out = {}
        for p in self.passes:
            out[p.segment] = p.error
        return [out[k] for k in sorted(out)]


def extended_system(robot: Robot, strata, orders: dict, switching: str = "blocks") -> ExtendedSystem:
    """The extended system for these strata and orders, built once per robot (cached).

    ``switching="exact"`` merges the fields of all strata into one block (a single order: the
    largest of ``orders``); otherwise there is one block per stratum."""
    cache = robot.__dict__.setdefault("_extended_cache", {})
    key = (tuple(s.name for s in strata), tuple(sorted(orders.items())), switching == "exact")
    if key not in cache:
        if switching == "exact":
            blocks = [merged_block(robot, strata, max(orders.values()))]
        else:
            blocks = [stratum_block(s, orders[s.name]) for s in strata]
        for b in blocks:
            dim = nilpotent_dimension(len(b.generators), b.order)
            if dim > MAX_ALGEBRA_DIM:
                raise PlanningError(f"order {b.order} on {b.name} ({len(b.generators)} inputs) needs a free nilpotent "
                                    f"algebra of dimension {dim}, more than {MAX_ALGEBRA_DIM}; lower the order "
                                    "(--order, or order: in the robot file)")
        cache[key] = ExtendedSystem(robot, blocks)
    return cache[key]


def choose_extended_system(robot: Robot, strata, problem: PlanningProblem, switching: str = "blocks"):
    """The extended system at the problem's order (``"auto"``: the smallest uniform order up to
    :data:`MAX_AUTO_ORDER` that spans along the path). PlanningError when the order cannot span,
    naming the missing directions and the smallest order that would."""
    if problem.order == "auto":
        candidates = range(1, MAX_AUTO_ORDER + 1)
    else:
        orders = {s.name: problem.order if problem.order is not None else s.order for s in strata}
        ext = extended_system(robot, strata, orders, switching)
        failure = ext.rank_failure(problem.path)
        if failure is None:
            return ext
        candidates = range(max(orders.values()) + 1, MAX_AUTO_ORDER + 1)
    searched = MAX_AUTO_ORDER
    for k in candidates:
        try:
            higher = extended_system(robot, strata, {s.name: k for s in strata}, switching)
        except PlanningError:  # the algebra of this order is too large: search no further
            if problem.order == "auto" and k == 1:
                raise
            searched = k - 1
            break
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
    from ..analysis import check_controllability

    at = dict(zip(robot.state, map(float, x)))
    rep = check_controllability(robot, at=at, depth=MAX_AUTO_ORDER)
    verdict = ("controllable there" if rep.controllable else
               f"not controllable there (rank {rep.rank} of {rep.dimension}, missing: {'; '.join(rep.missing)})")
    raise PlanningError(f"{ext.rank_message(x, t, hint=False)}; no order up to {searched} spans along the path; "
                        f"check-controllability at that state: {verdict}. Choose another path, one that "
                        "avoids this state")


def choose_strata(robot: Robot, bottom, problem: PlanningProblem):
    """The bottom stratum and as few levels of higher strata around it as make the extended system
    span (a level: the strata with one more contact lifted); strata never needed cost nothing."""
    levels = len(bottom.contacts)
    for lifted in range(levels):
        strata = robot.strata_around(bottom, lifted)
        order = problem.order if isinstance(problem.order, int) else None
        orders = {s.name: order or s.order for s in strata}
        if extended_system(robot, strata, orders).rank_failure(problem.path) is None:
            return strata
    return robot.strata_around(bottom)


#: the default switching takes "exact" only while the merged algebra has at most this many elements
MAX_EXACT_DIM = 160
#: ... and otherwise rapid switching with this many rounds
FALLBACK_RAPID = 4


def resolve_switching(robot: Robot, strata, requested: str | None, order: int = 2,
                      notes: set | None = None) -> tuple[str, int]:
    """("blocks" | "rapid" | "exact", K): the requested scheme, or by default blocks when the strata
    are decoupled (the paper) and exact steering of the merged fields when they are not (rapid
    switching when the merged free nilpotent algebra would be too large)."""
    if requested is None:
        from ..analysis import check_decoupling, field_owners

        if len(strata) == 1 or check_decoupling(robot, strata).decoupled:
            return "blocks", 1
        owners = field_owners(robot, strata)
        m = len({o for o in owners.values()})
        dim = nilpotent_dimension(m, order)
        if dim <= MAX_EXACT_DIM:
            return "exact", 1
        if notes is not None:
            notes.add(f"strata coupled; exact switching would need a free algebra of dimension {dim} "
                      f"({m} merged fields, order {order}), so rapid:{FALLBACK_RAPID} is used; "
                      "ask for --switching exact to override")
        return "rapid", FALLBACK_RAPID
    if requested in ("blocks", "exact"):
        return requested, 1
    if requested.startswith("rapid:") and requested[6:].isdigit() and int(requested[6:]) >= 1:
        return "rapid", int(requested[6:])
    raise UsageError(f"--switching must be blocks, exact or rapid:K with K >= 1 (got {requested!r})")


def _order_text(orders: dict) -> str:
    values = set(orders.values())
    return str(values.pop()) if len(values) == 1 else ", ".join(f"{k}={v}" for k, v in orders.items())


def backward_coordinates(ext: ExtendedSystem, gamma, degree: int | None = None, method: str = "spectral") -> list:
    """h(1) per stratum: integrate h' = A(h) v (Eq. 7) with the fictitious inputs v(t) of Eq. 4
    along gamma (on the fields of degree <= ``degree``); every coordinate is integrated, also those
    whose input is zero.

    ``method="spectral"`` (default): v is sampled at Chebyshev nodes (17, 33, ... until resolved) and
    h is found by Picard sweeps of spectral quadrature. The rate of a degree-d coordinate depends only
    on coordinates of lower degree (nilpotency), so sweep d makes degree d exact and k sweeps give
    h(1) to the quadrature's accuracy. If no node count resolves v and the rates, or with
    ``method="ode"``, h' = A(h) v is integrated with DOP853."""
    if method == "spectral":
        h = _spectral_coordinates(ext, gamma, degree)
        if h is not None:
            return h
    elif method != "ode":
        raise ValueError(f"method must be 'spectral' or 'ode', not {method!r}")
    return _ode_coordinates(ext, gamma, degree)


def _spectral_coordinates(ext: ExtendedSystem, gamma, degree):
    algebras = ext.algebras
    for N in NODE_COUNTS:
        t = cheb_nodes(N)
        X, Xdot = gamma.points(t), gamma.velocities(t)
        V, bad = ext.fictitious_inputs_many(X, Xdot, degree)
        if bad is not None:
            raise PlanningError(ext.rank_message(X[bad], float(t[bad])))
        if not resolved(V):
            continue
        out = []
        for alg, Vb in zip(algebras, ext.split_many(V)):
            H = np.zeros_like(Vb)
            for _ in range(alg.k):
                R = alg.backward_rates_many(H, Vb)
                H = cumulative_integral(R)
            if not resolved(R):
                break
            out.append(H[-1].copy())
        else:
            return out
    return None


def _ode_coordinates(ext: ExtendedSystem, gamma, degree):
    dims = ext.block_dims
    offsets = np.cumsum([0] + dims)
    algebras = ext.algebras

    def rates(t, H):
        v = ext.split(ext.fictitious_inputs(gamma.point(t), gamma.velocity(t), t, degree))
        return np.concatenate([algebras[b].backward_rates(H[offsets[b]:offsets[b + 1]], v[b])
                               for b in range(len(dims))])

    from ..replay import MAX_EVALUATIONS, _Budget, _counted

    try:
        sol = solve_ivp(_counted(rates), (0.0, 1.0), np.zeros(offsets[-1]), method="DOP853",
                        rtol=COORD_RTOL, atol=COORD_ATOL)
    except _Budget:
        raise PlanningError(f"integrating the P. Hall coordinates needs more than {MAX_EVALUATIONS} steps: the "
                            "fictitious inputs are stiff along this path. Try more --segments or another path") from None
    if not sol.success:
        raise PlanningError(f"integrating the P. Hall coordinates failed: {sol.message}")
    H = sol.y[:, -1]
    return [H[offsets[b]:offsets[b + 1]] for b in range(len(dims))]


def plan_pass(ext: ExtendedSystem, gamma, degree: int | None = None, rapid: int = 1) -> list:
    """One pass of the algorithm along gamma (s in [0, 1]): per block, the moves (stratum, input,
    amplitude) realising its backward P. Hall product, blocks one after another. With ``rapid`` = K
    the pass is K such rounds along K equal pieces of gamma (the paper's frequent switching)."""
    out = []
    for r in range(rapid):
        piece = gamma if rapid == 1 else PathPiece(gamma, r / rapid, (r + 1) / rapid, gamma.point(r / rapid))
        for b, h in enumerate(backward_coordinates(ext, piece, degree)):
            gens = ext.blocks[b].generators
            for mv in synthesize_moves(ext.algebras[b], h, ext.reductions[b]):
                out.append((*gens[mv.generator], float(mv.amplitude)))
    return out


def plan(robot: Robot, task: str | None = None, *, start=None, goal=None, path=None, segments=None,
         order=None, tol=None, iterations=None, switching: str | None = None,
         clearance: float | None = None, samples_per_move: int = 8,
         problem: PlanningProblem | None = None, progress=None) -> PlanResult:
    """Plan controls for a task of the robot file or an explicit start/goal/path.

    ``switching``: "blocks" (one block per stratum, the paper's decoupled case), "rapid:K" (K rounds
    of blocks per pass) or "exact" (one free nilpotent algebra over the merged fields of all strata);
    default: blocks when decoupled, else exact. ``clearance``: height to lift the free contacts during
    a swing on a higher stratum (default 0.05, 0 to disable). A start or goal with contacts lifted is
    joined to the lowest stratum both reach by lowering/lifting moves. ``progress(done, total)`` is
    called after each segment.

    >>> robot = load_robot("robots/hexapod.yaml")            # doctest: +SKIP
    >>> result = plan(robot, "straight")                     # doctest: +SKIP
    >>> result.error, len(result.moves)                      # doctest: +SKIP
    """
    if problem is None:
        problem = resolve_problem(robot, task, start, goal, path, segments, order, tol, iterations)
    clearance = DEFAULT_CLEARANCE if clearance is None else float(clearance)
    if clearance < 0:
        raise UsageError("--clearance must be 0 or positive")
    seconds = {"analysis": 0.0, "planning": 0.0, "replay": 0.0}
    notes: set = set()
    t = time.perf_counter()
    start_touch, goal_touch = robot.touching(problem.start), robot.touching(problem.goal)
    for what, touch in (("start", start_touch), ("goal", goal_touch)):
        if robot.stratum_with(touch) is None:
            robot.bottom_stratum(problem.start if what == "start" else problem.goal)  # raises, naming them
    # the lowest stratum both reach: the most contacts down, including all that touch at either end
    bottom = robot.lowest_containing(start_touch | goal_touch)
    if bottom is None:
        raise PlanningError(f"the start touches {', '.join(sorted(start_touch)) or 'nothing'} and the goal "
                            f"{', '.join(sorted(goal_touch)) or 'nothing'}, but no stratum has all of "
                            f"{', '.join(sorted(start_touch | goal_touch))} touching to move between them")

    def replay_one(stratum, inp, a, x):
        return replay_moves(robot, x, [PlannedMove(0, 0, stratum, inp, a)]).final

    down, x_low = lower_contacts(robot, problem.start, bottom, replay_one)
    goal_low, up = lift_to(robot, problem.goal, bottom, replay_one)
    path = problem.path
    if down or up:
        path = (StraightPath(x_low, goal_low) if not problem.path_exprs
                else ShiftedPath(problem.path, x_low, goal_low))
    bottom_problem = replace(problem, start=x_low, goal=goal_low, path=path)
    strata = choose_strata(robot, bottom, bottom_problem)
    top = problem.order if isinstance(problem.order, int) else max(s.order for s in strata)
    scheme, rapid = resolve_switching(robot, strata, switching, top, notes)
    ext = choose_extended_system(robot, strata, bottom_problem, "exact" if scheme == "exact" else "blocks")
    input_degree = ext.spanning_degree(path)
    seconds["analysis"] += time.perf_counter() - t

    x = problem.start.copy()
    moves, passes = [], []

    def execute(step, segment, iteration):
        nonlocal x
        new = [PlannedMove(segment, iteration, s, u, a) for s, u, a in step]
        tr = time.perf_counter()
        x = replay_moves(robot, x, new, check_contacts=True).final
        seconds["replay"] += time.perf_counter() - tr
        moves.extend(new)
        return len(new)

    if down:
        execute(down, 1, 0)
    converged = True
    n_seg = problem.segments
    for seg in range(n_seg):
        t0, t1 = seg / n_seg, (seg + 1) / n_seg
        target = path.point(t1)
        err = float(np.linalg.norm(x - target))
        for it in range(problem.iterations):
            if err <= problem.tol:
                break
            gamma = PathPiece(path, t0, t1, x) if it == 0 else StraightPath(x, target)
            tp = time.perf_counter()
            step = plan_pass(ext, gamma, input_degree, rapid)
            step = add_clearance(robot, bottom, step, x, clearance, notes)
            seconds["planning"] += time.perf_counter() - tp
            count = execute(step, seg + 1, it + 1)
            err = float(np.linalg.norm(x - target))
            passes.append(PassRecord(seg + 1, it + 1, target, x.copy(), err, count))
        if err > problem.tol:
            converged = False
        if progress is not None:
            progress(seg + 1, n_seg)
    if up:
        execute(up, n_seg, problem.iterations + 1)
    final_error = float(np.linalg.norm(x - problem.goal))
    converged = converged and final_error <= problem.tol
    labels = [c.label for c, d in zip(ext.columns, ext.column_degree) if d <= input_degree]
    result = PlanResult(robot, problem, moves, passes, x, final_error, converged, ext.orders, labels, seconds,
                        samples_per_move)
    result.switching = scheme if scheme != "rapid" else f"rapid:{rapid}"
    result.strata = [s.name for s in strata]
    result.bottom = bottom.name
    result.clearance = clearance
    result.notes = sorted(notes)
    return result
