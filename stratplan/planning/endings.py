"""The honest end of a plan that misses its goal: why the walk stopped, and what to try.

Every reason names what was measured (the error, the step, the pass that did not help) and every
hint an option that can change it; a hint never suggests what cannot help (more segments where
even short steps do not contract, ``--fixed-segments`` where it is not set).
"""
from __future__ import annotations

import numpy as np

__all__ = ["Stop", "WEAK_STEP", "shortfall", "out_of_time", "hint", "check_pace"]

#: a pass that does not contract at a step this short (a fraction of the path's length) is not cured by shorter ones
WEAK_STEP = 0.01
#: the passes before a stop at the time limit that say what cut the steps short
RECENT = 20
#: how to let the planner subdivide when the fixed segments (the paper's scheme) are what stops it
UNFIX = "drop --fixed-segments (--no-fixed-segments where the task sets fixed_segments: true)"


class Stop(Exception):
    """The walk ends early: ``reason`` (what happened) and ``hint`` (what to try)."""

    def __init__(self, reason, hint):
        super().__init__(reason)
        self.reason, self.hint = reason, hint


def shortfall(seg, segments, err, tol, iterations, fixed, kept=None, worse=None) -> dict:
    """The first segment whose passes ended above tol: ``iterations`` passes ran out, or (with fixed
    segments, ``worse`` the error of the pass thrown away) the pass after ``kept`` kept ones did not help."""
    where = f"at the end of segment {seg} of {segments}"
    if worse is None:
        text = "es" if iterations != 1 else ""
        tip = "raise --iterations, give more --segments, or a looser --tol"
        if fixed:
            tip += f"; or {UNFIX} to let the planner subdivide"
        return {"reason": f"after {iterations} pass{text} {where} its error is {err:.3g}, above tol {tol:g}",
                "hint": tip}
    return {"reason": f"{where} the error is {err:.3g}, above tol {tol:g}: after {kept} pass{'es' if kept != 1 else ''} "
                      f"the next one ended {worse:.3g} away, no nearer, and with fixed segments a pass that does "
                      "not help ends the segment",
            "hint": f"let the planner shorten its steps: {UNFIX}"}


def out_of_time(time_limit, segment, segments, passes) -> Stop:
    """The stop at the time limit; when nearly every pass was kept, the time went to the number of
    segments (each needs its passes), and fewer of them is what helps."""
    kept = sum(p.accepted for p in passes)
    thrown = len(passes) - kept
    reason = f"the time limit of {time_limit:g} s ran out"
    if segments > 1:
        reason += f" at segment {segment} of {segments}"
    if segments > 1 and kept >= 8 and thrown <= kept // 4:
        return Stop(reason, f"raise --time-limit, or give fewer --segments: {kept} passes were kept and {thrown} "
                            f"thrown away, so the time went to the {segments} segments, each with its own passes")
    recent = [p.reason for p in passes[-RECENT:] if not p.accepted]
    if recent and recent[-1].startswith(("limit", "tube")):  # the steps were cut short by a bound
        return Stop(f"{reason}; the steps were cut short by: {recent[-1]}",
                    f"{hint(recent, None, 1.0)}; or raise --time-limit")
    return Stop(reason, "raise --time-limit, or give more --segments or a nearer goal")


def hint(reasons, weak, length) -> str:
    """What to try after passes thrown away for ``reasons`` (the last one counts); ``weak`` is (step,
    error / distance) of the last pass that did not contract, ``length`` the path's."""
    last = reasons[-1]
    if last.startswith("limit"):
        return "a limit blocks the way: widen it (limits: or --limit) or choose a goal or path that stays inside"
    if last.startswith("tube"):
        return "the tube is too narrow for this system: widen --tube or add --segments"
    if "loses rank" in last or "not defined" in last:
        return "the system loses rank or a field is undefined near there: choose a goal or path away from it"
    if last.startswith("replay"):
        return "a field is singular or blows up along the way: choose a goal or path away from it"
    step, ratio = weak or (np.inf, 0.0)
    if last.startswith("no contraction") and step <= WEAK_STEP * length:
        return (f"even steps of {step:.2g} end {ratio:.2g} times as far from their targets as they began (a pass "
                "is kept when it halves that): here a pass's error shrinks hardly faster than its step, so more "
                "--segments or a nearer goal do not help; try a higher --order, or state coordinates in which "
                "the fields are nearer to polynomial")
    return "try a higher --order, more --segments, or a nearer goal"


def check_pace(walk, seg, step, moves, left_on_leg, reasons):
    """(over, short) after a step of the walk (:class:`.refinement.Refinement`): ``over`` a Stop when
    the steps have become so short that the rest of the path would take more moves than the budget
    allows (a limit that blocks, a near-singular point), else None; ``short`` when the step is
    shorter than WEAK_STEP of the path (where a detour may help). Neither depends on the clock, so a
    plan does not change with the machine's load."""
    walk.steps = getattr(walk, "steps", 0) + 1
    short = 0 < step <= WEAK_STEP * walk.length
    if walk.steps < 20 or step <= 0:
        return None, short
    left = left_on_leg + walk.length * (walk.segments - seg) / walk.segments
    projected = len(walk.moves) + left / step * max(moves, 1)
    if projected <= walk.opt.max_moves:
        return None, short
    why = f"; the steps are cut short by: {reasons[-1]}" if reasons else ""
    return Stop(f"at this pace (steps of {step:.2g} along the path, {moves} moves each) the plan would "
                f"need about {projected:.3g} moves, more than the budget of {walk.opt.max_moves}{why}",
                walk._hint(reasons) if reasons else "raise --max-moves, or give a nearer goal"), short
