"""A way round a stall: where even short passes do not contract, walk the rest of the segment with the
free coordinates somewhere else.

A pass's error on a system that is not nilpotent grows like |c|^((k+1)/k) for a bracket of degree k
needed with fictitious input c, with a constant set by the fields' higher derivatives where the robot
is. Some coordinates are moved alone by one field of a stratum around the walk (a steering angle, a
leg's angle in the air): moving them costs a first-order move and no bracket, and where they stand can
change that constant by orders of magnitude (the car with a trailer steered at phi = 1.2, next to the
pole of tan(phi) at pi/2: the pass toward a sideways target 1e-3 away ends 47 times as far from it at
phi = 1.2 and 0.37 times at phi = 0). A *detour* is three legs: the free coordinates to other values
(first-order moves only), the rest of the segment walked with them there, and the free coordinates to
the segment's end. Which values: those of the reached state (the free coordinates moved last), of the
segment's end (moved first), the middle of their limits or 0, whichever probe pass contracts best.
"""
from __future__ import annotations

import numpy as np

from .paths import StraightPath

__all__ = ["free_coordinates", "via_points", "legs", "best_detour", "PROBE", "BETTER"]

#: the probe pass of a candidate covers this fraction of the path's length (or what is left of it)
PROBE = 0.01
#: a detour is taken when its probe pass ends at most this fraction as far from its target as the
#: probe from the reached state does
BETTER = 0.5
#: e_k is in a stratum's span when its least-squares residual over the fields is below this
SPAN_TOL = 1e-9
#: the spread of the points about x where the span is tested too
NEAR = 0.1
#: where 0 is outside a free coordinate's limits, its candidate is this fraction of the range inside
#: the bound nearest 0
INSET = 0.1


def free_coordinates(robot, strata, x) -> tuple:
    """The indices k of the state coordinates that one of ``strata`` moves alone near x: e_k in the
    span of its fields at x and at three points about x (a fixed random draw: at one point a field
    may point along an axis by chance, as the trailer's drive along x where all headings are 0). A
    contact's coordinates are left out (moving them would lift or sink a foot)."""
    grounded = robot.contact_symbols()
    x = np.asarray(x, float)
    points = [x] + list(x + NEAR * np.random.default_rng(0).standard_normal((3, robot.n)))
    spans = []
    for s in strata:
        with np.errstate(all="ignore"):
            Gs = [np.asarray(s.field_matrix(p), float).reshape(robot.n, -1) for p in points]
        spans.append([G for G in Gs if np.all(np.isfinite(G))])
    free = []
    for k in range(robot.n):
        if robot.x[k] in grounded:
            continue
        e = np.zeros(robot.n)
        e[k] = 1.0
        if any(len(Gs) > 1 and all(np.linalg.norm(G @ np.linalg.lstsq(G, e, rcond=None)[0] - e) <= SPAN_TOL
                                   for G in Gs) for Gs in spans):
            free.append(k)
    return tuple(free)


def via_points(x, end, free, limits, state) -> list:
    """The candidate detours from x to ``end`` as pairs (p, q): x and ``end`` with the ``free``
    coordinates set to where they stand during the walk, one pair for each of, in this order (the
    most room first): the middle of their limits (those with both bounds; the others at x's values),
    0 where it is inside the limits (robot files put a joint's neutral position there: straight
    steering, a leg square to the body), else the point :data:`INSET` of their range inside the
    bound nearest 0, their values at ``end``, their values at x. Pairs equal to one before, or to
    (x, end) (the straight walk), are left out."""
    x, end = np.asarray(x, float), np.asarray(end, float)
    free = list(free)
    middle, zero = x[free].copy(), x[free].copy()
    for j, k in enumerate(free):
        low, high = limits.get(state[k], (-np.inf, np.inf))
        if np.isfinite(low) and np.isfinite(high):
            middle[j] = 0.5 * (low + high)
        if low <= 0.0 <= high:
            zero[j] = 0.0
        elif np.isfinite(low) and np.isfinite(high):  # 0 outside: the nearest point a tenth of the range inside
            zero[j] = low + INSET * (high - low) if low > 0.0 else high - INSET * (high - low)
    out = [(x, end)]
    for values in (middle, zero, end[free], x[free]):  # the most room first: the first of equals is taken
        p, q = x.copy(), end.copy()
        p[free], q[free] = values, values
        if not any(np.array_equal(p, a) and np.array_equal(q, b) for a, b in out):
            out.append((p, q))
    return out[1:]


def legs(x, p, q, end) -> list:
    """The way points of the detour (p, q) from x: p, q and ``end``, each left out when it equals the
    one before."""
    points, last = [], np.asarray(x, float)
    for w in (p, q, end):
        if not np.array_equal(w, last):
            points.append(w)
            last = w
    return points


def probe_ratio(walk, x, goal, length, seg, it) -> float:
    """How far a pass from x toward ``goal`` (over at most ``length`` of the way) ends from its target,
    in units of its step; 0 when x is the goal or the pass ends within ``tol``, inf for a pass that
    fails (a limit, the replay)."""
    d = np.asarray(goal, float) - x
    dist = float(np.linalg.norm(d))
    if dist == 0.0:
        return 0.0
    step = min(length, dist)
    target = x + d * (step / dist)
    att = walk.attempt(x, StraightPath(x, target), target, seg, it)
    if att.failure is not None:
        return np.inf
    return att.error / step if att.error > walk.opt.tol else 0.0


def best_detour(walk, x, end, seg, it, free):
    """The candidate detour (:func:`via_points`) whose probe from p toward q contracts best, when that
    is at most :data:`BETTER` times the straight walk's probe from x toward ``end``, as (way points
    (:func:`legs`), what it does in words); else None. ``free``: the coordinates it may set
    (:func:`free_coordinates`). Each probe covers :data:`PROBE` of the path's length."""
    free = list(free)
    if not free:
        return None
    length = PROBE * walk.length
    straight = probe_ratio(walk, x, end, length, seg, it)
    best, found = BETTER * straight, None
    for p, q in via_points(x, end, free, walk.opt.limits, walk.robot.state):
        ratio = probe_ratio(walk, p, q, length, seg, it)
        if ratio < best:
            best, found = ratio, (p, q)
    if found is None:
        return None
    p, q = found
    moved = ", ".join(f"{walk.robot.state[k]} {x[k]:.4g} -> {p[k]:.4g}" for k in free if p[k] != x[k])
    back = ", ".join(f"{walk.robot.state[k]} to {end[k]:.4g}" for k in free if q[k] != end[k])
    versus = (f"{straight:.2g} times on the straight way" if np.isfinite(straight) else
              "where on the straight way it failed (it left a limit, or its replay did)")
    words = (f"segment {seg}: a detour ({moved or 'the free coordinates kept'} for the walk"
             f"{', then ' + back if back else ''}): a probe pass there ended {best:.2g} times its step from its "
             f"target, {versus} (docs/method.md, refinement rule 4)")
    return legs(x, p, q, end), words
