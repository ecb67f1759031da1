"""Moves: realising a group element of the free nilpotent group by flows along the generators.

A move is a flow of amplitude ``a`` along one generator (unit time, constant input ``a``). A word of
moves is read left to right in time. For a Hall element ``B = [P, Q]`` of degree d the commutator word
``W(P, a) W(Q, a) W(P, a)^-1 W(Q, a)^-1`` has ``log = a^d B + (terms of degree > d)``
(Campbell-Baker-Hausdorff; for [X, Y] this is the 4-move sequence X, Y, -X, -Y of the paper).

:func:`synthesize_moves` realises the backward P. Hall product ``e^{h_s B_s} ... e^{h_1 B_1}``: first
each factor by its leading word (B_s first, as the product is executed), then a graded correction:
compute the group element the moves really produce, and realise the residual degree by degree.
Leading words are used for degrees 1 and 2 only; higher degrees come from the correction alone.
Degree-d elements are central modulo degree d+1, so after the pass at degree k the word equals the
target in the free nilpotent group of step k: exact for systems nilpotent of order k
(METHOD-NOTES, "Exactness by graded correction"; the paper's Example 2.2 is the case k = 3).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..lie.algebra import FreeNilpotentLieAlgebra, leaf_product

__all__ = ["Move", "bracket_word", "leaf_size", "word_for", "squeeze", "excursion", "synthesize_moves", "order_flows", "merge_moves", "invert_word"]

#: residual components shorter than this (in the state) are left alone (they are round-off)
RESIDUAL_TOL = 1e-13
#: a commutator is turned from a guarded bound only when it would use more than this part of the room
CLOSE = 1.0
#: a commutator still crossing a bound is squeezed until it uses this part of the room ...
SQUEEZE_TO = 0.5
#: ... with the amplitudes of its guarded leaves divided by at most this factor, and its other
#: leaves' multiplied by at most this one (the round-off of a word grows with its amplitudes)
SQUEEZE_MAX, WIDEN_MAX = 1e3, 1e2


@dataclass(frozen=True)
class Move:
    """Flow along ``generator`` (an index into the block's generators) with input ``amplitude`` for unit time."""

    generator: int
    amplitude: float


def invert_word(word):
    """The inverse of a word of moves: reversed, with negated amplitudes."""
    return [(g, -a) for g, a in reversed(word)]


def bracket_word(algebra: FreeNilpotentLieAlgebra, index: int, a: float, sizes=None, mirror=None):
    """Word whose log is ``a^d B_index / prod(sizes of its leaves)`` plus terms of degree above d
    (nested commutators). A leaf along generator g has amplitude ``a / sizes[g]``, so each flow moves
    the state about ``a`` however the fields are scaled (``sizes``: the fields' lengths; None: 1).
    ``mirror`` (a flag per generator, or None): the leaves along flagged generators have amplitude
    ``-a / sizes[g]``, which multiplies the leading term by (-1)^(their number)."""
    b = algebra.basis[index]
    if b.is_generator:
        amplitude = a if sizes is None else a / sizes[b.generator]
        return [(b.generator, -amplitude if mirror is not None and mirror[b.generator] else amplitude)]
    p = bracket_word(algebra, b.left, a, sizes, mirror)
    q = bracket_word(algebra, b.right, a, sizes, mirror)
    return p + q + invert_word(p) + invert_word(q)


def leaf_size(algebra: FreeNilpotentLieAlgebra, index: int, sizes=None) -> float:
    """The product of ``sizes`` over the leaves of B_index (with repeats): the length, in the state,
    of a unit coefficient of B_index when each generator's field has length sizes[g]."""
    return 1.0 if sizes is None else leaf_product(algebra.basis, index, sizes)


def unbalanced(sizes):
    """``sizes`` where the generators' lengths differ, else None: equal lengths need no balancing,
    and the amplitudes stay the ones computed without them (the same bits)."""
    if sizes is None or np.all(np.asarray(sizes) == sizes[0]):
        return None
    return sizes


def word_for(algebra: FreeNilpotentLieAlgebra, index: int, c: float, sizes=None, weights=None, room=(np.inf, 1.0)):
    """Word whose log is ``c B_index`` to leading order, with the root and sign rules.

    Odd degree: amplitude ``cbrt``-like signed root of c. Even degree: amplitude ``|c|^(1/d)`` and,
    for c < 0, the inverse word (for [X,Y]: Y, X, -Y, -X; ERRATA Section 2). With ``sizes`` (the
    generators' field lengths) the root is taken of ``|c| * leaf_size`` and each leaf divided by its
    size: every flow then moves the state by the same length, so a field written in other units
    (``k d/dtheta`` with k = 1000) gets the same moves in the state, its input scaled by 1/k, instead
    of one flow k times longer than the others (far outside where the commutator's expansion holds).
    ``weights`` (per generator, or None): how fast a unit input along each generator moves a guarded
    quantity, and ``room`` how far it may go (down, up) (:mod:`.excursions`). A commutator whose
    excursion would use more than the room (cross a bound) then takes, of itself and its mirror
    image (the flows along the weighted generators run the other way, the word inverted where that
    turned the bracket's sign), the one whose excursion uses the smaller part of it. A commutator of
    degree 2 that still crosses (both its generators move the quantity, so both orientations go to
    both sides: a left and a right leg turning the body) takes, of it and its cyclic turns
    (conjugates: -Q, P, Q, -P realises [P, Q] too), the first whose excursion uses the smallest
    part. Deeper words are not turned: on the trailer at order 4 that doubled the moves of the turn
    round (2,627 to 5,475). A word of any degree that still crosses is squeezed (:func:`squeeze`).
    """
    d = algebra.basis[index].degree
    r = (abs(c) * leaf_size(algebra, index, sizes)) ** (1.0 / d)
    a = float(np.sign(c)) * r if d % 2 == 1 else r
    word = _signed_word(algebra, index, a, c, sizes)
    if d == 1 or weights is None or not any(weights[g] for g, _ in word) or excursion(word, weights, room) <= CLOSE:
        return word
    mirrored = _signed_word(algebra, index, a, c, sizes, [rate != 0 for rate in weights])
    best = mirrored if excursion(mirrored, weights, room) < excursion(word, weights, room) else word
    if d == 2 and excursion(best, weights, room) > CLOSE:
        # a commutator of two flows, P, Q, -P, -Q: every cyclic turn is a conjugate, the same bracket
        best = min([best[k:] + best[:k] for k in range(len(best))], key=lambda w: excursion(w, weights, room))
    return squeeze(best, weights, room, _guarded_leaves(algebra.basis, index, weights), d)


def _guarded_leaves(basis, index: int, weights) -> int:
    """How many leaves of element ``index`` (with repeats) are along generators that move the guarded quantity."""
    e = basis[index]
    if e.is_generator:
        return int(weights[e.generator] != 0)
    return _guarded_leaves(basis, e.left, weights) + _guarded_leaves(basis, e.right, weights)


def squeeze(word, weights, room=(np.inf, 1.0), m=1, d=2):
    """A commutator word that still crosses a bound (uses more than :data:`CLOSE` of the room) with
    the amplitudes of its leaves along generators that move the guarded quantity divided by k, and
    those of its other leaves multiplied by k^(m / (d - m)) (m of its d leaves guarded): the product
    of the amplitudes, so the leading term ``c B``, is unchanged, and the excursion (first order in
    the guarded amplitudes) shrinks k times, to :data:`SQUEEZE_TO` of the room (k at most
    :data:`SQUEEZE_MAX`, and the other leaves grown at most :data:`WIDEN_MAX` times); m and d count
    the leaves of the word's Hall element, with repeats. A unicycle whose heading is limited to 0.01
    parks sideways with a small turn and a long drive, instead of steps of 1e-4. The degree-1 part of the word's log stays zero (each generator's
    amplitudes still sum to zero); its higher terms change, and the graded correction realises what
    they miss, so the pass stays exact on nilpotent systems. A word with every leaf guarded, or
    none, is returned as it is."""
    used = excursion(word, weights, room)
    if not used > CLOSE or m == 0 or m == d or not np.isfinite(used):
        return word
    guarded = [weights[g] != 0 for g, _ in word]
    k = min(used / SQUEEZE_TO, SQUEEZE_MAX, WIDEN_MAX ** ((d - m) / m))
    wide = k ** (m / (d - m))
    return [(g, a / k if flag else a * wide) for (g, a), flag in zip(word, guarded)]


def _signed_word(algebra, index: int, a: float, c: float, sizes, mirror=None):
    """The bracket word of amplitude ``a`` (its flagged leaves negated), inverted where its leading
    coefficient's sign is not that of c: an inverse visits the same partial sums of each
    generator's amplitudes (its excursions), in reverse order."""
    w = bracket_word(algebra, index, a, sizes, mirror)
    sign = np.sign(a) ** algebra.basis[index].degree
    if mirror is not None:
        sign *= leaf_product(algebra.basis, index, [-1.0 if f else 1.0 for f in mirror])
    return w if sign * c > 0 else invert_word(w)


def excursion(word, weights, room=(np.inf, 1.0)) -> float:
    """How much of the room (down, up) a word's flows use, to first order: the partial sums of
    ``weights[g] * amplitude`` along the word, the highest over ``up`` and the lowest over ``down``."""
    sums = np.cumsum([weights[g] * a for g, a in word])
    return float(max(np.max(sums, initial=0.0) / room[1], -np.min(sums, initial=0.0) / room[0]))


def order_flows(flows, weights, room=(np.inf, 1.0)):
    """The flows along single generators (degree 1, each one move) in an order whose first-order
    path of a guarded quantity stays inside its room: the planned order unless it crosses a bound
    (uses more than :data:`CLOSE` of the room) and, at each step, taking the flow that leaves the
    quantity furthest inside does better. Any order has the same degree-1 part; the graded correction
    realises what the reordering changed at degree 2 and above, so the pass stays exact."""
    if excursion(flows, weights, room) <= CLOSE:
        return flows
    left, value, chosen = list(flows), 0.0, []
    while left:
        uses = [max((value + weights[g] * a) / room[1], -(value + weights[g] * a) / room[0]) for g, a in left]
        g, a = left.pop(int(np.argmin(uses)))  # the first of equals: the planned order among them
        chosen.append((g, a))
        value += weights[g] * a
    return chosen if excursion(chosen, weights, room) < excursion(flows, weights, room) else flows


def merge_moves(word, tol: float = 0.0):
    """Merge consecutive moves along the same generator and drop the ones that cancel."""
    out: list[list] = []
    for g, a in word:
        if out and out[-1][0] == g:
            out[-1][1] += a
            if abs(out[-1][1]) <= tol:
                out.pop()
        elif abs(a) > tol:
            out.append([g, a])
    return [(g, a) for g, a in out if abs(a) > tol]


def _reduced(algebra, coeffs, reduction):
    """Coefficients with each degree's part replaced by its representative on that degree's pivots."""
    if reduction is None:
        return coeffs
    out = np.zeros_like(coeffs)
    for d, (pivots, T) in reduction.items():
        idx = algebra.elements_of_degree(d)
        out[pivots] = T @ coeffs[idx]
    return out


def _room_after(weights, room, *words):
    """The room (down, up) left to the guarded quantity after ``words`` (to first order), where the
    next commutator starts; at least 1e-12 each way."""
    if weights is None:
        return room
    moved = float(sum(weights[g] * a for word in words for g, a in word))
    return max(room[0] + moved, 1e-12), max(room[1] - moved, 1e-12)


def synthesize_moves(algebra: FreeNilpotentLieAlgebra, h, reduction=None, correct: bool = True, sizes=None,
                     weights=None, room=(np.inf, 1.0)):
    """Moves realising ``S = e^{h_s B_s} ... e^{h_1 B_1}`` (backward P. Hall coordinates h).

    ``reduction`` (optional) maps a degree d to ``(pivots, T)``: the vector fields of the Hall
    elements of degree d satisfy constant-coefficient linear relations (some vanish, some repeat
    others, e.g. [X,[X,Y]] = -[Y,[X,Y]]), and ``T @ c`` rewrites a degree-d combination ``c`` on the
    independent elements ``pivots`` with the same field. Realising only that representative is exact:
    the relations span the degree-d part of the kernel of the evaluation map, an ideal that acts
    trivially. It also spares the moves that a dependent direction would cost.
    With ``correct=False`` only the leading words are used (the paper's order-2 recipe).
    ``sizes``: the lengths of the generators' fields where the moves start (see :func:`word_for`);
    the correction realises what the moves really produce, so any sizes keep the result exact.
    ``weights`` (per generator) and ``room`` (where the moves start): each commutator oriented so
    that its excursion uses the smaller part of the room left where it starts (:func:`word_for`);
    exact as well, for the same reason.
    Returns a list of :class:`Move`.
    """
    h = np.asarray(h, dtype=float)
    size = [leaf_size(algebra, i, sizes) for i in range(algebra.dim)]  # a coefficient's length in the state
    sizes = unbalanced(sizes)  # the thresholds above are in the state even where the amplitudes need no balance
    first = _reduced(algebra, h, reduction)  # only the first guess; the target keeps h itself
    word, flows = [], []  # the commutators of degree 2, then the flows along single generators
    for i in reversed(range(algebra.dim)):
        # leading words for degrees 1 and 2 (the paper's recipe); higher degrees are left to the
        # graded correction, which realises them once instead of twice (fewer moves)
        if algebra.basis[i].degree <= 2 and abs(first[i]) * size[i] > RESIDUAL_TOL:
            leading = word_for(algebra, i, first[i], sizes, weights, _room_after(weights, room, word, flows))
            (flows if algebra.basis[i].degree == 1 else word).extend(leading)
    if weights is not None:
        flows = order_flows(flows, weights, _room_after(weights, room, word))
    word = merge_moves(word + flows)
    if correct:
        target = algebra.from_backward(h)
        undo = algebra.moves_to_group(invert_word(word))  # the inverse of what the moves produce
        # degree 1 is exact already: the degree-1 part of the log of a word is the sum of its
        # amplitudes per generator, which the leading words match and the commutators leave alone
        for d in range(2, algebra.k + 1):
            residual = algebra.first_kind(algebra.multiply(undo, target), degree=d)
            residual = _reduced(algebra, residual, reduction)
            extra = []
            for i in algebra.elements_of_degree(d):
                if abs(residual[i]) * size[i] > RESIDUAL_TOL:
                    extra += word_for(algebra, i, residual[i], sizes, weights, _room_after(weights, room, word, extra))
            if extra:
                extra = merge_moves(extra)
                undo = algebra.multiply(algebra.moves_to_group(invert_word(extra)), undo)
                word = merge_moves(word + extra)
    return [Move(g, a) for g, a in word]
