"""The stratified Lafferriere-Sussmann planner (paper Sections 2 and 4).

One pass: fictitious inputs along gamma (Eq. 4 on the stratified extended system, Eq. 10), backward
P. Hall coordinates h' = A(h) v on each stratum (Eq. 7), then moves per stratum in blocks, executed
one after another (exact when the strata are decoupled). :func:`plan` joins the start and goal to
the bottom stratum, chooses the strata and the algebra (:mod:`.selection`), and walks the path in
segments with passes that are kept only when they help (:mod:`.refinement`).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from ..analysis import NOT_COMPUTABLE, computable
from ..errors import UsageError
from ..lie.brackets import bracket_deadline
from ..model.robot import CONTACT_TOL, Robot
from ..replay import replay_moves
from .coordinates import backward_coordinates
from .detours import free_coordinates
from .extended import ExtendedSystem
from .moves import synthesize_moves
from .polish import polish_effort
from .paths import ContactPath, PathPiece, ShiftedPath, StraightPath, Tube
from .problem import PlanningProblem, check_path_inside, resolve_problem
from .endings import UNFIX
from .refinement import DEFAULT_TUBE_FRACTION, Options, PassRecord, Refinement
from .selection import choose_extended_system, choose_strata, extended_system, order_lost_at_the_start, \
    resolve_switching, smallest_spanning_order
from .timing import effort, time_moves
from .excursions import Guard, excursion_weights, order_blocks
from .transitions import DEFAULT_CLEARANCE, add_clearance, clearance_within_limits, lift_to, lower_contacts

__all__ = ["PlannedMove", "PassRecord", "PlanResult", "plan", "plan_pass", "backward_coordinates", "extended_system",
           "MOVE_DURATION"]

#: each move holds its input for this long
MOVE_DURATION = 1.0
#: a stop at the time limit says what the symbolic preparation cost of it when above this share
PREPARATION_SHARE = 0.25
#: the symbolic preparation (the Lie brackets) stops at the time limit or after this many seconds,
#: whichever is later: a plan of --order 8 on rational fields ran minutes past a limit of 30 s, and
#: a limit of a fraction of a second (for the passes) still lets a first run prepare
PREPARATION_FLOOR = 10.0


@dataclass(frozen=True)
class PlannedMove:
    """One row of controls.csv: input ``input`` of stratum ``stratum`` held at ``amplitude``."""

    segment: int
    iteration: int
    stratum: str
    input: str
    amplitude: float  # the input's mean over the move (its value for a constant profile)
    duration: float = MOVE_DURATION
    profile: str = "constant"  # constant, or smooth: amplitude * (1 - cos(2 pi s / duration))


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

    @property
    def duration(self) -> float:
        """The plan's total time (seconds when the moves were timed by input limits)."""
        return float(sum(m.duration for m in self.moves))

    @property
    def effort(self) -> float:
        """The integral of |u|^2 over the plan (:func:`.timing.effort`)."""
        return effort(self.moves)

    def max_path_deviation(self) -> float | None:
        """The largest distance of the replayed trajectory (sampled ``samples_per_move`` times per
        move) to the path, in the coordinates the path names; None for a goal."""
        if not self.problem.path_exprs:
            return None
        if "_deviation" not in self.__dict__:
            columns = [self.robot.state.index(k) for k in self.problem.path_exprs]
            self._deviation = Tube(self.problem.path, columns).deviation(self.states)
        return self._deviation

    def __repr__(self) -> str:
        # a notebook's echo of a result: what the one-line message says, not every move
        state = "converged" if self.converged else "not converged"
        return (f"<PlanResult {self.robot.name}/{self.problem.task}: {state}, error {self.error:.3g}, "
                f"{len(self.moves)} moves in {self.iterations} passes>")

    def segment_errors(self):
        out = {}
        for p in self.passes:
            out[p.segment] = p.error
        return [out[k] for k in sorted(out)]


def plan_pass(ext: ExtendedSystem, gamma, degree: int | None = None, rapid: int = 1, guard=None,
              bounds=()) -> list:
    """One pass of the algorithm along gamma (s in [0, 1]): per block, the moves (stratum, input,
    amplitude) realising its backward P. Hall product, blocks one after another. With ``rapid`` = K
    the pass is K such rounds along K equal pieces of gamma (the paper's frequent switching).
    ``guard``: a limited quantity (:class:`.excursions.Guard`) each commutator keeps its excursions
    away from, as far as its orientation allows (:func:`.moves.word_for`); the blocks of a guarded
    pass run in the order that keeps it and ``bounds`` (more guards) furthest inside
    (:func:`.excursions.order_blocks`)."""
    out = []
    for r in range(rapid):
        piece = gamma if rapid == 1 else PathPiece(gamma, r / rapid, (r + 1) / rapid, gamma.point(r / rapid))
        x0 = piece.point(0.0)
        sizes = ext.generator_sizes(x0)
        blocks = []
        for b, h in enumerate(backward_coordinates(ext, piece, degree, sizes=sizes)):
            gens = ext.blocks[b].generators
            weights, room = excursion_weights(ext.robot, x0, guard, gens) or (None, None)
            moves = synthesize_moves(ext.algebras[b], h, ext.reductions[b], sizes=sizes[b], weights=weights, room=room)
            blocks.append([(*gens[mv.generator], float(mv.amplitude)) for mv in moves])
        order = range(len(blocks)) if guard is None else order_blocks(ext.robot, x0, (guard, *bounds), blocks)
        for b in order:
            out.extend(blocks[b])
    return out


def plan(robot: Robot, task: str | None = None, *, start=None, goal=None, path=None, segments=None,
         order=None, tol=None, iterations=None, switching: str | None = None,
         clearance: float | None = None, samples_per_move: int = 8, fixed_segments: bool | None = None,
         tube: float | None = None, limits: dict | None = None, max_moves: int | None = None,
         time_limit: float | None = None, profile: str | None = None, input_limits: dict | None = None,
         move_duration: float | None = None, optimize: str | None = None, problem: PlanningProblem | None = None,
         progress=None) -> PlanResult:
    """Plan controls for a task of the robot file or an explicit start/goal/path.

    ``segments`` is the least number of pieces the path is cut into; the planner subdivides where a
    pass does not help (``fixed_segments=True``: exactly that many, each iterated from the reached
    state, as the paper). ``switching``: "blocks" (one block per stratum, the paper's decoupled
    case), "rapid:K" (K rounds of blocks per pass) or "exact" (one free nilpotent algebra over the
    merged fields of all strata); default: blocks when decoupled, else exact. ``clearance``: height
    to lift the free contacts during a swing on a higher stratum (default 0.05, 0 to disable).
    ``limits``: {state: (low, high)} on top of the robot file's; ``tube``: the largest distance from
    a path (default: a fraction of its extent); ``max_moves`` and ``time_limit`` (seconds) bound the
    work. ``profile`` ("constant" or "smooth"), ``input_limits`` ({input: largest |u|}, on top of the
    robot file's) and ``move_duration`` (the shortest move, default 1) give the moves real durations
    (:mod:`.timing`); the end state does not depend on them. ``optimize="effort"`` polishes a
    converged plan for the least int |u|^2 with CasADi (:mod:`.polish`), kept only when its replay
    reaches the goal within tol (``result.polish`` says what happened). A start or goal with contacts lifted is joined to the lowest stratum both reach by
    lowering/lifting moves. ``progress(done, total)`` is called after each segment.

    >>> robot = load_robot("robots/hexapod.yaml")            # doctest: +SKIP
    >>> result = plan(robot, "straight")                     # doctest: +SKIP
    >>> result.error, len(result.moves)                      # doctest: +SKIP
    """
    if problem is None:
        problem = resolve_problem(robot, task, start, goal, path, segments, order, tol, iterations,
                                  fixed_segments=fixed_segments, tube=tube, limits=limits, max_moves=max_moves,
                                  time_limit=time_limit, profile=profile, input_limits=input_limits,
                                  move_duration=move_duration)
    if optimize not in (None, "effort"):
        raise UsageError(f"--optimize takes effort, not {str(optimize)[:40]!r}")
    if optimize and problem.profile != "constant":
        raise UsageError("--optimize effort writes piecewise-constant inputs (several at once); "
                         "drop --profile smooth (or profile: smooth in the task)")
    given = clearance is not None
    clearance = DEFAULT_CLEARANCE if clearance is None else clearance
    if isinstance(clearance, bool) or not isinstance(clearance, (int, float, np.number)) or not clearance >= 0 \
            or not np.isfinite(clearance):
        raise UsageError("--clearance must be 0 or a positive finite number")
    seconds = {"analysis": 0.0, "planning": 0.0, "replay": 0.0}
    notes: set = set()
    clearance = clearance_within_limits(robot, problem.limits, float(clearance), given, notes)
    t = time.perf_counter()
    start_touch, goal_touch = robot.touching(problem.start), robot.touching(problem.goal)
    for what, touch in (("start", start_touch), ("goal", goal_touch)):
        if robot.stratum_with(touch) is None:
            robot.bottom_stratum(problem.start if what == "start" else problem.goal, what=f"the {what}")  # raises
    # the lowest stratum both reach: the most contacts down, including all that touch at either end
    bottom = robot.lowest_containing(start_touch | goal_touch)
    if bottom is None:
        from ..errors import PlanningError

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
    if bottom.contacts:  # uneven ground: the way between stays on it
        path = _kept_on_the_ground(robot, bottom, problem, path, notes)
    if problem.path_exprs:  # resolve_problem left the ground to here: a path kept on it may pass
        check_path_inside(robot, {}, path)
    bottom_problem = replace(problem, start=x_low, goal=goal_low, path=path)
    for what, x in (("start", x_low), ("goal", goal_low)):
        _check_fields_defined(robot, bottom, x, what)  # before any bracket is computed
    preparation = t + max(problem.time_limit, PREPARATION_FLOOR)  # the symbolic work's deadline
    with bracket_deadline(preparation):  # the strata's extended systems too
        strata = choose_strata(robot, bottom, bottom_problem)
    rough = robot.discontinuous_fields(strata)
    if rough:
        notes.add(f"the fields {', '.join(rough)} use sign(), which jumps where its argument is 0: the method "
                  "assumes smooth fields, and a move that starts there goes where round-off sends it (another "
                  "replay may end elsewhere); a smooth field, tanh(x/eps) say, is safer")
    resolve_switching(robot, strata, switching)  # a bad --switching refused before any bracket

    def mode_at(k):  # the default scheme depends on the order: each order searched is built with its own
        return "exact" if resolve_switching(robot, strata, switching, k)[0] == "exact" else "blocks"

    with bracket_deadline(preparation):
        ext = choose_extended_system(robot, strata, bottom_problem, mode_at, notes, deadline=t + problem.time_limit)
    scheme, rapid = resolve_switching(robot, strata, switching, max(ext.orders.values()), notes)
    input_degree = ext.spanning_degree(path)
    tube_check = _tube(robot, problem, path)
    seconds["analysis"] += time.perf_counter() - t

    bounds = tuple(Guard(k, low, high) for k, (low, high) in problem.limits.items())

    def make_step(gamma, x, guard=None):
        step = plan_pass(ext, gamma, input_degree, rapid, guard, bounds)
        return add_clearance(robot, bottom, step, x, clearance, notes)

    def new_moves(step, segment, iteration):
        return [PlannedMove(segment, iteration, s, u, a) for s, u, a in step]

    # detours leave the straight way to a goal: not a --path, nor a way kept on uneven ground
    straight = isinstance(path, StraightPath) and not problem.path_exprs and tube_check is None
    free = (lambda: free_coordinates(robot, strata, x_low)) if straight else None
    options = Options(problem.tol, problem.iterations, problem.fixed, tube_check, problem.limits,
                      problem.max_moves, problem.time_limit, free)
    walk = Refinement(robot, path, options, make_step, new_moves, seconds, started=t)
    x = problem.start.copy()
    if down:
        walk.moves.extend(new_moves(down, 1, 0))
        x = x_low
    x, converged = walk.run(x, problem.segments, progress)
    notes.update(walk.detours)
    if walk.violation is not None:
        converged = False
        notes.add(f"the plan leaves a limit or the tube ({walk.violation}); with fixed segments nothing is "
                  f"refined: {UNFIX} to let the planner subdivide")
    if not converged and not problem.path_exprs:
        x = _best_prefix(walk, problem.goal, x)
    moves = walk.moves
    if up and walk.stop is None:
        moves = moves + new_moves(up, problem.segments, problem.iterations + 1)
        x = replay_moves(robot, x, moves[len(walk.moves):], check_contacts=True).final
    moves = time_moves(moves, problem.profile, problem.input_limits, problem.move_duration)
    final_error = float(np.linalg.norm(x - problem.goal))
    converged = converged and final_error <= problem.tol
    labels = [c.label for c, d in zip(ext.columns, ext.column_degree) if d <= input_degree]
    kept = [p for p in walk.passes if p.accepted]
    result = PlanResult(robot, problem, moves, kept, x, final_error, converged, ext.orders, labels, seconds,
                        samples_per_move)
    result.switching = scheme if scheme != "rapid" else f"rapid:{rapid}"
    result.strata = [s.name for s in strata]
    result.bottom = bottom.name
    result.clearance = clearance
    result.rejected = [p for p in walk.passes if not p.accepted]
    result.trials = walk.trials
    result.stop = walk.stop
    if walk.stop is not None:
        used = max(ext.orders.values())
        lower = smallest_spanning_order(robot, strata, bottom_problem, used, mode_at)
        if lower is not None:
            walk.stop["hint"] += (f"; or a lower --order: {lower} spans here, and on a system that is not nilpotent "
                                  f"the bracket moves of order {used} are larger (|c|^(1/{used})) and converge worse")
        stalled = final_error > 0.5 * float(np.linalg.norm(problem.goal - problem.start))  # not half the way
        singular = (order_lost_at_the_start(robot, strata, bottom_problem, used, mode_at)
                    if lower is None and stalled else None)
        if singular is not None:
            walk.stop["hint"] = (f"the start is a singular point of the fields (at order {singular} they lose rank "
                                 f"there and span along the rest of the way), and passes near such a point converge "
                                 f"poorly: plan from a start off it; else {walk.stop['hint']}")
    result.tube = tube_check.radius if tube_check is not None else None
    if walk.stop is not None and walk.stop["reason"].startswith("the time limit") and \
            seconds["analysis"] > PREPARATION_SHARE * problem.time_limit:
        walk.stop["hint"] += (f"; the symbolic preparation took {seconds['analysis']:.3g} s of it, and a second run "
                              "finds it in the cache")
    if walk.stop is not None:
        notes.add(f"stopped: {walk.stop['reason']}; {walk.stop['hint']}")
    elif not converged:  # every plan that misses says why: the passes ran out, a limit, or the lift at the goal
        if walk.shortfall is not None:
            result.stop = walk.shortfall
        elif walk.violation is not None:
            result.stop = {"reason": f"the plan leaves a limit or the tube ({walk.violation})",
                           "hint": f"{UNFIX} to let the planner subdivide"}
        else:
            result.stop = {"reason": f"the error at the goal, {final_error:.3g}, is above tol {problem.tol:g}",
                           "hint": "give more --segments or a looser --tol"}
        notes.add(f"stopped: {result.stop['reason']}; {result.stop['hint']}")
    result.polish = None
    if optimize == "effort":
        left = problem.time_limit - sum(seconds.values())
        result, result.polish = polish_effort(result, time_limit=max(1.0, left))
        verdict = "kept" if result.polish.kept else "not kept"
        notes.add(f"optimize effort: {verdict}: {result.polish.reason}")
    result.notes = sorted(notes)
    return result


def _kept_on_the_ground(robot, bottom, problem, path, notes):
    """The way from start to goal kept on the bottom stratum's contacts where it leaves them (a
    contact not linear in the coordinates): :class:`.paths.ContactPath`; a --path's own coordinates
    stay as written."""
    named = [robot.state.index(k) for k in problem.path_exprs]
    c_fn, jac_fn = robot.contact_functions(bottom.contacts)
    kept = ContactPath.around(path, c_fn, jac_fn, CONTACT_TOL, fixed=named)
    way = "the path" if named else "the straight way from the start to the goal"
    if kept is None:
        raise UsageError(f"{way} leaves the ground of contacts {', '.join(bottom.contacts)}, and no coordinate "
                         f"{'it does not name ' if named else ''}keeps them on it; give a --path on the ground")
    if kept is not path:
        notes.add(f"{way} leaves the ground of {', '.join(bottom.contacts)} (a contact is not linear): it is kept "
                  f"on it, the {'unnamed ' if named else ''}coordinate each contact depends on most solved for")
    return kept


def _check_fields_defined(robot, stratum, x, what):
    """The fields of the stratum must be finite at the start and the goal (a PlanningError names the
    first that is not: log(theta) at theta = 0, acos out of its domain)."""
    from ..errors import PlanningError

    with np.errstate(all="ignore"):
        G = np.asarray(stratum.field_matrix(x), float)
    bad = np.flatnonzero(~computable(G, axis=0))
    if len(bad):
        state = ", ".join(f"{k}={v:.4g}" for k, v in zip(robot.state, x))
        raise PlanningError(f"the field {stratum.inputs[bad[0]]} of stratum {stratum.name!r} is not defined at the "
                            f"{what} ({state}): it is {NOT_COMPUTABLE}; choose another {what}, or rescale the "
                            "robot's units")


def _best_prefix(walk, goal, x):
    """A plan that does not reach its goal ends with the best of its prefixes (at the ends of kept
    passes): the moves after the one nearest the goal are dropped."""
    kept = [p for p in walk.passes if p.accepted]
    if not kept:
        return x
    errors = [float(np.linalg.norm(p.reached - goal)) for p in kept]
    best = int(np.argmin(errors))
    if best == len(kept) - 1:
        return x
    count = len(walk.moves) - sum(p.moves for p in kept[best + 1:])
    del walk.moves[count:]
    cut = walk.passes.index(kept[best]) + 1
    walk.passes = walk.passes[:cut] + [p for p in walk.passes[cut:] if not p.accepted]
    return kept[best].reached.copy()


def _tube(robot, problem, path):
    """The tube a path's plan must stay in: ``problem.tube``, or for a path planned without segments
    :data:`~.refinement.DEFAULT_TUBE_FRACTION` of its extent in the coordinates it names; None for a
    goal or when there is none."""
    if not problem.path_exprs or (problem.tube is None and not problem.default_tube):
        return None
    columns = [robot.state.index(k) for k in problem.path_exprs]
    tube = Tube(path, columns)
    tube.radius = problem.tube if problem.tube is not None else DEFAULT_TUBE_FRACTION * tube.extent
    return tube if tube.radius > 0 else None
