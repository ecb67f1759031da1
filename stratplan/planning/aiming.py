"""Aim correction: Newton's method on the map from the point a pass aims at to the state its replay
reaches. The Lafferriere-Sussmann pass is exact for nilpotent systems; for the others it lands off
its target by an error that is a smooth function of the aim, so solving reached(a) = target for the
aim a (a pass from the same state, planned toward a moved end point) turns a pass that lands nearby
into one that lands on the target, quadratically once close.

The Jacobian is found by finite differences (a pass per coordinate), then updated by Broyden's rule
from every step, and passed on to the next correction, which starts from it. When a line search
fails on an updated Jacobian, it is differenced again only if the last step still shrank the miss
:data:`STALE_GAIN` times; else the correction gives up (a shorter step is cheaper).
"""
from __future__ import annotations

import numpy as np

__all__ = ["correct_aim", "warm_aim", "AIM_ITERATIONS", "AIM_PATIENCE", "LINE_SEARCH", "ROUGH"]

#: Newton iterations of one aim correction
AIM_ITERATIONS = 10
#: a correction gives up when it has not halved the error after this many iterations
AIM_PATIENCE = 2
#: the step lengths of its line search
LINE_SEARCH = (1.0, 0.5, 0.25)
#: a stale Jacobian is differenced again only after a step that shrank the miss this many times
STALE_GAIN = 2.0
#: a probe of the aim by h that moves the reached point by more than the miss plus this many h
#: shows a map that is not smooth there: the correction gives up
ROUGH = 1e3


def correct_aim(run, target, step: float, first, want: float, a0=None, jacobian=None):
    """Aims a (from ``a0``, or the target) until ``run(a)`` (a replayed pass: ``.final``, ``.error``
    to the target, ``.failure``) ends within ``want`` of the target. ``first`` is ``run(a0)``,
    ``jacobian`` an estimate of d reached / d aim to start from. Returns (that pass, the Jacobian,
    the aim) or None when it does not get there, stops making progress, or runs into a limit."""
    a, best = np.array(target if a0 is None else a0, float), first
    F = first.final - target
    start = float(np.linalg.norm(F))
    scale = max(step, 1e-3)
    J, fresh = jacobian, False
    gain = np.inf  # how much the last step shrank the miss

    def finite_differences(at, F_at):
        """d reached / d aim by forward differences; None where a probe shows the map is not smooth
        at the probe's scale: an aim moved by h moved the reached point farther than the miss
        itself plus :data:`ROUGH` h (at a singular point of the fields, where the inputs jump
        between branches: a Newton step on such columns goes anywhere)."""
        h = 1e-6 * scale
        cols, miss = [], float(np.linalg.norm(F_at))
        for i in range(len(at)):
            probe = at.copy()
            probe[i] += h
            moved = run(probe)
            if moved.failure is not None and moved.failure.startswith("planning"):
                return None  # no pass there (a rank lost, moves outgrown): nothing to difference
            change = moved.final - target - F_at
            if not np.linalg.norm(change) <= miss + ROUGH * h:
                return None
            cols.append(change / h)
        return np.array(cols).T

    def result():
        return (best, J, a) if best.failure is None and best.error <= want else None

    for k in range(AIM_ITERATIONS):
        if k == AIM_PATIENCE and np.linalg.norm(F) > 0.5 * start:
            return None  # not converging: a shorter step is cheaper
        if J is None:
            J, fresh = finite_differences(a, F), True
            if J is None or not np.all(np.isfinite(J)):
                return None
        if not (np.all(np.isfinite(J)) and np.all(np.isfinite(F))):
            return None
        d = np.linalg.lstsq(J, -F, rcond=1e-10)[0]
        cap = 2.0 * scale + float(np.linalg.norm(F))
        if np.linalg.norm(d) > cap:
            d *= cap / np.linalg.norm(d)
        for lam in LINE_SEARCH:
            trial = run(a + lam * d)
            F_new = trial.final - target
            if trial.failure is None and np.linalg.norm(F_new) < (1 - 1e-4 * lam) * np.linalg.norm(F):
                break
            if trial.failure is not None and not trial.failure.startswith("tube"):
                return None  # the correction runs into a limit (or a singularity): shorten the step
        else:
            if fresh or not gain >= STALE_GAIN:
                return result()  # the Jacobian was fresh, or the steps had stopped paying: give up
            J = None  # a stale Jacobian after steps that paid: differences again
            continue
        s = lam * d
        if not float(s @ s) > 0 or not np.all(np.isfinite(F_new)):
            return result()
        gain = float(np.linalg.norm(F)) / max(float(np.linalg.norm(F_new)), 1e-300)
        J = J + np.outer((F_new - F) - J @ s, s) / float(s @ s)
        fresh = False
        a, F, best = a + s, F_new, trial
        if best.error <= want:
            return best, J, a
    return result()


def warm_aim(correction, target, e0):
    """The aim of the last corrected pass carried over, scaled by the step: consecutive steps along a
    path need nearly the same correction. ``correction``: (aim - target, the step it was found at),
    or None (then None)."""
    if correction is None or e0 <= 0:
        return None
    offset, length = correction
    return target + offset * min(1.0, e0 / max(length, 1e-300))
