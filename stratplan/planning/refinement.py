"""The iteration around the method: passes along a path in segments, kept only when they help.

The Lafferriere-Sussmann pass converges only locally (exact for nilpotent systems, with an error
that grows faster than the step for the others). Around it:

* **Accepted passes.** A pass aims at a target point from the state actually reached; it is kept when
  its replay ends within ``tol`` of the target or at most :data:`CONTRACTION` times as far from it as
  it began, stays inside the limits (and the contacts above the ground) at every sample, and, for a
  path, inside the tube. Otherwise its moves are thrown away.
* **Aim correction.** A pass that lands off its target (but not hopelessly, within
  :data:`AIM_RATIO` times its step) is planned again from the same state aimed at a corrected point:
  Newton's method on the map aim -> reached state (finite-difference Jacobian, then Broyden updates,
  with a line search). At a segment's end this also replaces a slowly converging iteration.
* **Correction of the moves.** A pass that is still not kept (executable, inside the limits and the
  tube, within :data:`SHOT_RATIO` times its step) has its moves' amplitudes corrected by Newton's
  method on their end point (:mod:`.shooting`), a map that stays smooth where the aim map does not.
  The plan's last pass is corrected so first, before its aim (:meth:`Refinement._shoot_first`).
* **A trust region on the step.** Each segment (``--segments`` of them at least) is walked in steps
  of at most the trust radius along its arc; a rejected step halves the radius, an accepted plain
  pass doubles it, and so does a pass kept on its carried aim that lands within :data:`LAND` of its
  target, though not past :data:`GROW_CAP` of the last step rejected. Below :data:`MIN_STEP` of the
  path's length, or past the budgets, the planner stops and says why.
* **Detours.** A walk toward a goal whose steps become short probes whether passes contract better
  with the coordinates one field moves alone set elsewhere, and walks there when they do
  (:mod:`.detours`, :meth:`Refinement._detour`).
* **A retreat from a bound.** A last approach that crosses a limit the target is on first moves the
  limited coordinates inside, then lands with them inside, so the next approach has room
  (:func:`.excursions.retreat`).
* **Fixed segments** (``fixed_segments``, the paper's Figures 3-7): exactly the given segments, each
  iterated from the reached state (a pass that makes the error worse is not kept).
"""
from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from ..errors import PlanningError
from ..replay import integration_deadline, replay_moves
from .aiming import correct_aim, warm_aim
from .endings import Stop, check_pace, hint, out_of_time, shortfall
from .detours import best_detour
from .excursions import guard_for, other_side, retreat
from .paths import PathPiece, ShiftedPath, StraightPath, arc_length, leg_fraction
from .passes import DEFAULT_MAX_MOVES, DEFAULT_TIME_LIMIT, Attempt, Options, PassRecord, outgrown
from .sampling import samples_needed
from .shooting import SHOT_RATIO, SHOT_RATIO_AFTER, correct_amplitudes

__all__ = ["PassRecord", "Refinement", "Options", "CONTRACTION", "STRONG", "AIM_RATIO", "MIN_STEP", "AIM_GROW",
           "GROW_CAP", "AIM_STREAK", "AIM_BACKOFF", "DEFAULT_MAX_MOVES", "DEFAULT_TIME_LIMIT", "DEFAULT_TUBE_FRACTION"]

#: an accepted pass ends at most this many times as far from its target as it began
CONTRACTION = 0.5
#: a pass that contracts this well is iterated plainly from the reached state (the paper's way)
STRONG = 0.1
#: the aim is corrected only for passes that land within this many times their step of the target
AIM_RATIO = 3.0
#: ... or this many, before any Jacobian is known (the first costs a pass per coordinate)
AIM_FIRST = 3.0
#: a step's chord is at least this fraction of its arc (closed and winding paths are cut up)
CHORD = 0.5
#: an intermediate point is aimed at until the pass lands within this fraction of its step
LAND = 0.05
#: a pass kept on its carried aim that lands within LAND of its target grows the trust radius this much ...
AIM_GROW = 2.0
#: ... but not past this fraction of the last step that was rejected (growing into it again costs a trial)
GROW_CAP = 0.9
#: the trust radius may not fall below this fraction of the path's length (or 1e-9)
MIN_STEP = 1e-7
#: aims that may fail in a row before chances to aim are passed over (the first ones often fail
#: on the first Jacobian, and the aims after them succeed) ...
AIM_STREAK = 3
#: ... and the most chances passed over after more failures in a row (2^(k - AIM_STREAK) - 1 after k)
AIM_BACKOFF = 15
#: a walk that found no detour probes again at steps this many times shorter (:meth:`Refinement._detour`)
REPROBE = 8.0
#: a path planned without segments or a tube of its own stays within this fraction of its extent
DEFAULT_TUBE_FRACTION = 0.25


class Refinement:
    """Walks the segments of ``path`` from ``x``; ``make_step(gamma)`` plans one pass along gamma
    (a list of (stratum, input, amplitude)), ``new_moves(step, segment, iteration)`` turns it into
    PlannedMoves."""

    def __init__(self, robot, path, options: Options, make_step, new_moves, seconds: dict, started=None):
        self.robot, self.path, self.opt = robot, path, options
        self.make_step, self.new_moves, self.seconds = make_step, new_moves, seconds
        self.moves, self.passes, self.trials = [], [], 0
        #: the time limit counts from here: the plan's start, its symbolic preparation included
        self.started = time.perf_counter() if started is None else started
        self.samples = 8 if (options.limits or robot.contacts or options.tube is not None) else 0
        self._sampling = {}
        self.jacobian = None
        self.aim_failures, self.aims_to_skip = 0, 0  # aims that failed in a row, chances to pass over
        self.correction = None  # (aim - target, step length) of the last corrected pass
        self.unshot = (0, np.inf)  # (segment, step) of the last pass whose moves' correction failed
        self.shooting = None  # the segment, when the last pass kept there was corrected from near SHOT_RATIO
        self.guard = None  # the limited quantity the commutators keep their excursions from (.excursions)
        self.rejected_step = np.inf  # the length of the last step thrown away
        self.retreated = np.inf  # the distance to the target when the walk last retreated from a bound
        self.detoured = None  # (segment, whether a detour was taken, the step of the last probe) (:meth:`_detour`)
        self.detours = []  # what each detour taken did, in words (the plan's notes)
        self.free = None  # the coordinates a detour may move alone, once asked (Options.free)
        self.stop = None
        self.weak = None  # (step, error / distance) of the last pass thrown away for not contracting
        self.shortfall = None  # the first segment whose passes ran out above tol: reason and hint
        self.violation = None  # with fixed segments: the first limit or tube a kept pass left
        self.length = max(arc_length(path, samples=257), 1e-12)
        self.floor = max(MIN_STEP * self.length, 1e-9)

    # ---- one pass -------------------------------------------------------------------------------
    def attempt(self, x, gamma, target, segment, iteration, guard=None, reference=None) -> Attempt:
        """Plan a pass along gamma from x, replay it with every check; never raises for a pass
        that fails (its failure says why). ``guard``: a quantity to guard (default: the walk's);
        ``reference``: the pass whose aim this one corrects (:func:`.passes.outgrown`)."""
        self._count(segment)
        guard = self.guard if guard is None else guard
        tp = time.perf_counter()
        try:
            step = self.make_step(gamma, x, guard) if guard else self.make_step(gamma, x)
        except PlanningError as exc:
            self.seconds["planning"] += time.perf_counter() - tp
            return Attempt([], x, np.inf, f"planning: {exc.message}")
        self.seconds["planning"] += time.perf_counter() - tp
        moves = self.new_moves(step, segment, iteration)
        too_large = outgrown(step, reference)
        if too_large:
            return Attempt(step, x, np.inf, too_large, moves)
        return self.judge(step, moves, x, target, segment)

    def _count(self, segment):
        """One more trial pass; the plan stops here once past its time limit."""
        self.trials += 1
        self._in_time(segment)

    def _in_time(self, segment):
        """Raises the plan's stop once past its time limit."""
        if time.perf_counter() - self.started > self.opt.time_limit:
            raise out_of_time(self.opt.time_limit, segment, self.segments, self.passes)

    def judge(self, step, moves, x, target, segment) -> Attempt:
        """Replay the moves of a pass from x with every check: the contacts, the limits at every
        sample, the tube."""
        tr = time.perf_counter()
        try:
            rep = replay_moves(self.robot, x, moves, self.samples, check_contacts=True,
                               samples_for=self._samples_for if self.samples else None)
        except PlanningError as exc:
            self.seconds["replay"] += time.perf_counter() - tr
            self._in_time(segment)  # a replay cut at the time limit (:func:`.replay.replay_moves`) stops the plan
            return Attempt(step, x, np.inf, f"replay: {exc.message}", moves)
        self.seconds["replay"] += time.perf_counter() - tr
        with np.errstate(over="ignore"):  # a pass thrown 1e200 away: error inf, not numpy's warning on screen
            error = float(np.linalg.norm(rep.final - target))
        failure = None
        bad = self.robot.limit_violation(rep.states, self.opt.limits) if self.samples else None
        if bad is not None:
            k, what, value, bound = bad
            failure = f"limit: {what} reaches {value:.4g} (bound {bound:g})"
            return Attempt(step, rep.final, error, failure, moves, limit=(guard_for(what, self.opt.limits),
                                                                          abs(value - bound)))
        if self.opt.tube is not None:
            dev = self.opt.tube.deviation(rep.states, *self._window(segment))
            if dev > self.opt.tube.radius:
                failure = f"tube: {dev:.3g} from the path (tube {self.opt.tube.radius:.3g})"
                return Attempt(step, rep.final, error, failure, moves, dev - self.opt.tube.radius)
        ends = rep.states[np.flatnonzero(np.diff(rep.move_index, append=-1)) if self.samples else slice(None)]
        return Attempt(step, rep.final, error, failure, moves, ends=np.vstack([x, ends]) if self.samples else ends)

    def shoot(self, x, att: Attempt, target, want, segment, step) -> Attempt | None:
        """The pass ``att`` (executable, inside the limits and the tube) with its moves' amplitudes
        corrected by Newton's method on its end point (:func:`.shooting.correct_amplitudes`) until it
        lands within ``want`` of the target, checked again (with no limits, contacts or tube: its end
        as the correction replayed it); None when that fails (the step is kept for :meth:`_may_shoot`)."""
        def renamed(moves, amplitudes):
            return [replace(m, amplitude=float(a)) for m, a in zip(moves, amplitudes)]

        tr = time.perf_counter()
        found = correct_amplitudes(self.robot, x, att.moves, target, want, renamed, lambda: self._count(segment),
                                   att.ends, full_output=True)
        self.seconds["replay"] += time.perf_counter() - tr
        shot = None
        if found is not None:
            moves, ends = found
            planned = [(m.stratum, m.input, m.amplitude) for m in moves]
            shot = self.judge(planned, moves, x, target, segment) if self.samples else Attempt(
                planned, ends[-1].copy(), float(np.linalg.norm(ends[-1] - target)), None, moves, ends=ends)
        if shot is None or shot.failure is not None or shot.error > want:
            self.unshot = (segment, step)
            return None
        return shot

    def _samples_for(self, stratum, j) -> int:
        """Samples a move along input j of ``stratum`` needs for the checks: every one for a tube, else
        :func:`.sampling.samples_needed`."""
        key = (stratum.name, j)
        if key not in self._sampling:
            self._sampling[key] = (self.samples if self.opt.tube is not None else
                                   samples_needed(self.robot, stratum, j, self.opt.limits, self.samples))
        return self._sampling[key]

    def _window(self, segment):
        n = self.segments
        return (segment - 1.5) / n, (segment + 0.5) / n

    def aim(self, x, gamma, target, want, first: Attempt, segment, iteration, a0=None) -> Attempt | None:
        """Correct the aim of a pass along gamma from x (:func:`.aiming.correct_aim`); the Jacobian
        and the correction found are kept for the next steps."""
        def run(aim):
            return self.attempt(x, ShiftedPath(gamma, x, aim), target, segment, iteration, reference=first.step)

        found = correct_aim(run, target, float(np.linalg.norm(target - x)), first, want, a0, self.jacobian)
        if found is None:
            return None
        best, self.jacobian, aim = found
        self.correction = (aim - target, float(np.linalg.norm(target - x)))
        return best

    def _may_aim(self) -> bool:
        """Whether to correct this pass's aim: after k > :data:`AIM_STREAK` aims in a row that
        failed, the next 2^(k - AIM_STREAK) - 1 chances are passed over (at most :data:`AIM_BACKOFF`);
        a success resets the count. A pass not aimed is kept or thrown away as it lands."""
        if self.aims_to_skip > 0:
            self.aims_to_skip -= 1
            return False
        return True

    def _may_shoot(self, att: Attempt, e0, step, seg) -> bool:
        """Whether to correct the moves of a pass not kept: it is executable and inside the limits and
        the tube, lands within :data:`SHOT_RATIO` times its step (:data:`SHOT_RATIO_AFTER` after a pass
        kept in the segment that was corrected from over half of SHOT_RATIO), and its step is shorter
        than half of one whose correction failed in this segment (the walk halves a step thrown away)."""
        ratio = SHOT_RATIO_AFTER if self.shooting == seg else SHOT_RATIO
        return (att.failure is None and att.error <= ratio * max(e0, step)
                and (self.unshot[0] != seg or step < 0.5 * self.unshot[1]))

    def _shoot_first(self, att: Attempt, e0, step, seg, final) -> bool:
        """Whether to correct the moves of a pass before its aim: it is the plan's last (the final
        step of the last segment; no later pass reuses an aim's Jacobian or offset: from cold an aim
        begins with a pass per coordinate, and with a Broyden Jacobian it converges linearly, where
        the moves' Jacobian is the variational equations') and it may be shot (:meth:`_may_shoot`).
        When that correction fails the aim is not corrected either (none of 18 such aims from cold
        landed on the library's tasks and the far goals)."""
        return final and seg == self.segments and self._may_shoot(att, e0, step, seg)

    def _aimed(self, success: bool):
        self.aim_failures = 0 if success else self.aim_failures + 1
        self.aims_to_skip = min(2 ** max(self.aim_failures - AIM_STREAK, 0) - 1, AIM_BACKOFF)

    # ---- keeping ---------------------------------------------------------------------------------
    def keep(self, att: Attempt, target, segment, iteration, aimed, step_length, shot=False):
        if len(self.moves) + len(att.moves) > self.opt.max_moves:  # the budget is a cap on the plan written
            raise Stop(f"the next pass ({len(att.moves)} moves) would take the plan past {self.opt.max_moves} moves "
                        f"(it has {len(self.moves)})", "raise --max-moves, or give more --segments or a lower --order")
        self.moves.extend(att.moves)
        self.x = att.final.copy()
        self.passes.append(PassRecord(segment, iteration, np.array(target, float), att.final.copy(), att.error,
                                      len(att.moves), True, "", aimed, step_length, shot))

    def reject(self, att: Attempt, target, segment, iteration, step_length, reason):
        self.passes.append(PassRecord(segment, iteration, np.array(target, float), att.final.copy(), att.error,
                                      len(att.moves), False, reason, False, step_length))

    # ---- the walks -------------------------------------------------------------------------------
    def run(self, x, segments: int, progress=None):
        """Plan every segment from x; returns the state reached and whether every segment reached tol."""
        self.segments = segments
        self.x = np.array(x, float)
        converged = True
        try:
            with integration_deadline(self.started + self.opt.time_limit):  # inside a stiff flow too
                for seg in range(1, segments + 1):
                    walk = self._fixed_segment if self.opt.fixed else self._adaptive_segment
                    x, ok = walk(x, seg)
                    converged &= ok
                    if progress is not None:
                        progress(seg, segments)
        except Stop as stop:
            self.stop = {"reason": stop.reason, "hint": stop.hint}
            return self.x, False
        return x, converged

    def _fixed_segment(self, x, seg):
        """The paper's scheme: the piece of path from the reached state, then passes toward the
        segment's end from wherever the robot is, up to ``iterations`` of them."""
        n = self.segments
        t0, t1 = (seg - 1) / n, seg / n
        target = self.path.point(t1)
        err = float(np.linalg.norm(x - target))
        kept, worse = 0, None
        for it in range(1, self.opt.iterations + 1):
            if err <= self.opt.tol:
                break
            gamma = PathPiece(self.path, t0, t1, x) if it == 1 else StraightPath(x, target)
            att = self.attempt(x, gamma, target, seg, it)
            if att.failure is not None and not att.failure.startswith(("limit", "tube")):
                raise PlanningError(att.failure.split(": ", 1)[1])
            if att.failure is not None and self.violation is None:
                self.violation = f"segment {seg}: {att.failure}"  # fixed segments do not refine
            if it > 1 and not att.error < err:
                self.reject(att, target, seg, it, 0.0, "no improvement")
                worse = att.error
                break
            self.keep(att, target, seg, it, False, 0.0)
            kept += 1
            x, err = att.final, att.error
        if err > self.opt.tol:
            self._short(seg, err, kept, worse)
        return x, err <= self.opt.tol

    def _short(self, seg, err, kept=None, worse=None):
        """Record the first segment whose passes ended above tol (the plan's honest end, when nothing
        else stopped it)."""
        if self.shortfall is None:
            self.shortfall = shortfall(seg, self.segments, err, self.opt.tol, self.opt.iterations, self.opt.fixed,
                                       kept, worse)

    def _adaptive_segment(self, x, seg, piece=None):
        """Walk segment ``seg`` from x in steps along its arc (the trust region), then refine at its
        end; returns (state, whether the segment's end was reached within tol). ``piece``: (path, t_a,
        t_b) to walk instead of the segment's piece of the path (a detour's leg)."""
        n = self.segments
        base, t_a, t_b = piece or (self.path, (seg - 1) / n, seg / n)  # the leg: base on [t_a, t_b], from x
        target_end = base.point(t_b)
        traversed, refinements, reasons = False, 0, []
        radius = getattr(self, "radius", np.inf)
        while True:
            err_end = float(np.linalg.norm(x - target_end))
            leg = PathPiece(base, t_a, t_b, x)
            length = arc_length(leg)
            if length <= 1e-15 * (1 + np.abs(target_end).max()):
                traversed = True
            if traversed and (err_end <= self.opt.tol or refinements >= self.opt.iterations):
                self.radius = radius
                if err_end > self.opt.tol:
                    self._short(seg, err_end)
                return x, err_end <= self.opt.tol
            f = leg_fraction(base, t_a, t_b, x, radius, length, CHORD)
            final = f == 1.0
            t_f = t_b if final else t_a + f * (t_b - t_a)
            sub = leg if final else PathPiece(base, t_a, t_f, x)
            step = arc_length(sub)
            if step > 1.5 * radius:  # off the path by more than the radius: a point on the way back to it
                lam = radius / step
                sub, final, step = PathPiece(sub, 0.0, lam, x), False, radius
            target = sub.point(1.0) if not final else target_end
            e0 = float(np.linalg.norm(x - target))
            it = refinements + 1
            a0 = warm_aim(self.correction, target, e0)
            gamma = sub if a0 is None else ShiftedPath(sub, x, a0)
            att = self.attempt(x, gamma, target, seg, it)
            if att.limit is not None:
                att = other_side(self, att, x, gamma, target, seg, it, step)
            good = att.failure is None and (att.error <= self.opt.tol or att.error <= CONTRACTION * e0)
            strong = good and (att.error <= self.opt.tol or att.error <= STRONG * e0)
            kept, aimed, shot = None, False, False
            want = self.opt.tol if final else max(LAND * e0, self.opt.tol)
            if strong or (good and not final):
                kept, aimed = att, a0 is not None
            elif self._shoot_first(att, e0, step, seg, final):  # and if that fails, no aim
                kept = self.shoot(x, att, target, want, seg, step)
                shot = kept is not None
                if not shot and good:
                    kept = att
            elif (att.aimable() and att.error <= (AIM_RATIO if self.jacobian is not None else AIM_FIRST) * max(e0, step)
                  and self._may_aim()):
                corrected = self.aim(x, sub, target, want, att, seg, it, a0)
                self._aimed(corrected is not None)
                if corrected is not None:
                    kept, aimed = corrected, True
                elif good:
                    kept = att
            if kept is None and self._may_shoot(att, e0, step, seg):
                kept = self.shoot(x, att, target, want, seg, step)
                shot = kept is not None
            if kept is None and final and att.limit is not None and e0 <= CONTRACTION * self.retreated:
                back = retreat(self, x, target, e0, att.limit[1], seg, it, step, CONTRACTION)
                if back is not None:
                    x = back
                    continue
            if kept is None:
                self.correction = None
                reason = att.failure or ("no contraction: ended {:.3g} from a target {:.3g} away".format(att.error, e0))
                if att.failure is None and e0 > 0:
                    self.weak = (step, att.error / e0)
                self.reject(att, target, seg, it, step, reason)
                reasons.append(reason)
                radius = step / 2
                self.rejected_step = step
                if radius < self.floor:
                    return self._detour(x, seg, piece, Stop(self._stalled(seg, x, reasons), self._hint(reasons)))
                continue
            self.keep(kept, target, seg, it, aimed, step, shot)
            wide = shot and att.error >= 0.5 * SHOT_RATIO * max(e0, step)  # corrected near the gate's edge
            if wide and self.shooting != seg:
                self.rejected_step = np.inf  # the steps rejected before were judged by the narrower gate
            self.shooting = seg if wide else None
            x = kept.final
            if not final:
                over, short = check_pace(self, seg, step, len(kept.moves), arc_length(PathPiece(base, t_f, t_b, x)),
                                              reasons)
                way = self._detour(x, seg, piece, over, step) if over is not None or short else None
                if way is not None:
                    return way
            if not final and not aimed and not shot:
                radius = 2 * step
            elif not final and (kept is att or shot) and kept.error <= LAND * e0:
                radius = min(AIM_GROW * step, max(step, GROW_CAP * self.rejected_step))
            if final:
                traversed = True
                refinements += 1
                base, t_a, t_b = StraightPath(x, target_end), 0.0, 1.0
            elif np.array_equal(target, base.point(t_f)):  # the path's point at t_f was aimed at
                t_a = t_f

    def _detour(self, x, seg, piece, stop, step=np.inf):
        """Where the walk along segment ``seg`` stalled at x (``stop`` says why, or None when its steps
        are only short, ``step`` long): the rest of it by the detour whose probe contracts best
        (:mod:`.detours`), each leg walked afresh. Probed again only at steps :data:`REPROBE` times
        shorter, and never after a detour was taken in the segment; else ``stop`` is raised (or None
        returned, to walk on)."""
        here = self.detoured is not None and self.detoured[0] == seg
        _, done, shortest = self.detoured if here else (seg, False, np.inf)
        wanted = stop is not None or step <= shortest / REPROBE
        if piece is None and self.opt.free is not None and not done and wanted:
            if self.free is None:
                self.free = tuple(self.opt.free())
            found = best_detour(self, x, self.path.point(seg / self.segments), seg, 0, self.free)
            points = found[0] if found else None
            self.detoured = (seg, bool(points), min(step, shortest / REPROBE))
            if found:
                self.detours.append(found[1])
            for w in points or ():  # afresh: a leg's aim and step do not carry over to another direction
                self.radius, self.jacobian, self.correction = np.inf, None, None
                x, ok = self._adaptive_segment(x, seg, (StraightPath(x, w), 0.0, 1.0))
            if points:
                return x, ok
        if stop is not None:
            raise stop
        return None

    # ---- an honest end (:mod:`.endings`) ---------------------------------------------------------
    def _stalled(self, seg, x, reasons) -> str:
        return (f"no step along segment {seg} of {self.segments} helps, even one of {self.floor:.2g} "
                f"(the last: {reasons[-1]})")

    def _hint(self, reasons) -> str:
        return hint(reasons, self.weak, self.length)
