"""Which side a commutator's excursions take: guarding a limited quantity.

A bracket direction is realised by a commutator word, X, Y, -X, -Y for [X, Y]: on the way the state
leaves the path by about the moves' amplitude, and always to the same side (the flows along Y go
+a first whatever the sign of the bracket's coefficient). Its mirror image, the flows along some
generators run the other way and the word inverted where that turned the bracket's sign, realises
the same bracket with the excursion along those fields on the other side. A pass that leaves a
limit, or puts a contact below the ground, is planned once more with that quantity *guarded*: each
commutator whose first-order excursion would cross a bound from where it starts takes, of itself and
its mirror image, the one that uses the smaller part of the room (:func:`.moves.word_for`; the others
keep their orientation), and the graded correction keeps the pass exact on nilpotent systems. One
quantity is guarded at a time, the last that a pass crossed, and the guard stays on for the passes
after it. The blocks of a guarded pass (one per stratum) run in the order whose first-order path of
the quantity crosses its bounds least (:func:`order_blocks`): the hexapod swinging a leg to the end
of its range must swing it back in the air before the stance pushes it there, not after.
"""
from __future__ import annotations

from itertools import permutations

import numpy as np

from .paths import StraightPath

__all__ = ["Guard", "guard_for", "excursion_weights", "order_blocks", "inside", "other_side", "retreat"]

#: blocks are reordered only when that many more of the guarded quantity's bounds are kept
BETTER = 1e-12

#: a field moves a quantity when its rate is above this fraction of the field's length
MOVES = 1e-9


class Guard(tuple):
    """(quantity, low, high): a state coordinate's name or ``"contact NAME"`` (low 0, high inf: the
    ground), and its bounds."""

    __slots__ = ()

    def __new__(cls, quantity: str, low: float, high: float):
        return super().__new__(cls, (quantity, float(low), float(high)))

    def room(self, value: float) -> tuple:
        """How far ``value`` may go (down, up) before a bound (at least 1e-12: a value on a bound)."""
        return max(value - self[1], 1e-12), max(self[2] - value, 1e-12)


def guard_for(what: str, limits: dict) -> Guard:
    """The guard for a violation of ``what`` as :meth:`.Robot.limit_violation` names it."""
    if what.startswith("contact "):
        return Guard(what, 0.0, np.inf)
    low, high = limits[what]
    return Guard(what, low, high)


def _value_and_gradient(robot, x, quantity: str):
    if quantity.startswith("contact "):
        values, jacobian = robot.contact_functions([quantity[len("contact "):]])
        return float(values(x[None, :]).ravel()[0]), jacobian(x[None, :]).reshape(-1)
    k = robot.state.index(quantity)
    gradient = np.zeros(robot.n)
    gradient[k] = 1.0
    return float(x[k]), gradient


def excursion_weights(robot, x, guard: Guard | None, generators):
    """(weights, room) for :func:`.moves.synthesize_moves`: per generator ((stratum, input) pairs),
    how fast a unit input along its field at x moves the guarded quantity (0 for a field that does
    not move it), and the room (down, up) the quantity has at x; None without a guard."""
    if guard is None:
        return None
    x = np.asarray(x, float)
    value, gradient = _value_and_gradient(robot, x, guard[0])
    out = []
    for s, u in generators:
        stratum = robot.stratum(s)
        g = stratum.field_vector(stratum.inputs.index(u), x)
        with np.errstate(all="ignore"):
            rate, length = float(gradient @ g), float(np.linalg.norm(g))
        out.append(rate if np.isfinite(rate) and abs(rate) > MOVES * length else 0.0)
    return (out, guard.room(value)) if any(out) else None


def order_blocks(robot, x, guards, blocks) -> tuple:
    """The order to run a guarded pass's blocks in (indices into ``blocks``, lists of moves
    (stratum, input, amplitude) that start at x): of every order, the one whose first-order paths of
    the guarded quantities (``guards``; each move changes one by its field's rate times the move's
    amplitude) go least beyond their bounds; the planned order unless another is better. The blocks'
    fields commute when the strata are decoupled, so any order reaches the same end."""
    spans = []  # per guard, per block: (lowest, highest, net) change of the quantity
    for guard in dict.fromkeys(guards):
        moving = [excursion_weights(robot, x, guard, [(s, u) for s, u, _ in block]) for block in blocks]
        if not any(moving):
            continue
        room = next(m[1] for m in moving if m)
        per_block = []
        for block, m in zip(blocks, moving):
            path = np.cumsum([0.0] + ([w * a for (_, _, a), w in zip(block, m[0])] if m else []))
            per_block.append((float(path.min()), float(path.max()), float(path[-1])))
        spans.append((room, per_block))

    def beyond(order):
        worst = 0.0
        for (down, up), per_block in spans:
            value = 0.0
            for b in order:
                low, high, net = per_block[b]
                worst = max(worst, value + high - up, -down - (value + low))
                value += net
        return worst

    planned = tuple(range(len(blocks)))
    if not spans or len(blocks) > 6:  # 720 orders and more: keep the planned one
        return planned
    best = min(permutations(planned), key=beyond)
    return best if beyond(best) < beyond(planned) - BETTER else planned


def inside(robot, x, target, limits, margin):
    """(x, target), each with every limited coordinate that either of them has nearer a bound than
    ``margin`` moved to at least that far inside; a range narrower than 4 margins and the coordinates
    of a contact (lifting a foot would leave the stratum) are left alone."""
    x, target = np.array(x, float), np.array(target, float)
    grounded = robot.contact_symbols()
    for name, (low, high) in limits.items():
        k = robot.state.index(name)
        if robot.x[k] in grounded or high - low <= 4 * margin:
            continue
        if max(x[k], target[k]) > high - margin:
            x[k], target[k] = min(x[k], high - margin), min(target[k], high - margin)
        elif min(x[k], target[k]) < low + margin:
            x[k], target[k] = max(x[k], low + margin), max(target[k], low + margin)
    return x, target


def other_side(walk, att, x, gamma, target, seg, it, step):
    """For the walk (:class:`.refinement.Refinement`): a pass ``att`` that left a limit, planned again
    with that quantity guarded unless it already was; the better of the two is returned, the other
    recorded as thrown away. A guard that helped is kept for the passes after it."""
    guard = att.limit[0]
    if guard == walk.guard:
        return att
    other = walk.attempt(x, gamma, target, seg, it, guard)
    if other.failure is None or (other.limit is not None and other.limit[1] < att.limit[1]):
        walk.reject(att, target, seg, it, step, f"{att.failure}; planned again with its commutators turned "
                                                f"to keep {guard[0]} from that bound")
        walk.guard = guard
        return other
    walk.reject(other, target, seg, it, step, f"{other.failure or 'no better'} with its commutators turned to "
                                              f"keep {guard[0]} from that bound")
    return att


def retreat(walk, x, target, e0, over, seg, it, step, contraction):
    """For the walk (:class:`.refinement.Refinement`), from x near a bound that the target is near
    too: a pass that moves only the limited coordinates nearer a bound than a margin to that far
    inside, then a pass to the target with them as far inside (:func:`inside`), so that the last
    approach has room for its excursions. The margin: twice the overshoot plus sqrt(e0) (the size
    of a degree-2 bracket's moves for a distance e0). Both passes are kept when each lands within
    contraction of its length; returns the state reached, or None."""
    walk.retreated = e0
    inner, landing = inside(walk.robot, x, target, walk.opt.limits, 2 * over + np.sqrt(e0))
    if np.array_equal(inner, x):
        return None
    passes = []
    for goal in (inner, landing):
        start = passes[-1].final if passes else x
        gamma = StraightPath(start, goal)
        att = walk.attempt(start, gamma, goal, seg, it)
        if att.limit is not None:
            att = other_side(walk, att, start, gamma, goal, seg, it, step)
        if att.failure is not None or att.error > contraction * float(np.linalg.norm(goal - start)):
            walk.reject(att, goal, seg, it, step, f"a retreat from a bound: {att.failure or 'no contraction'}")
            return None
        passes.append(att)
    for att, goal in zip(passes, (inner, landing)):
        walk.keep(att, goal, seg, it, False, step)
    return passes[-1].final
