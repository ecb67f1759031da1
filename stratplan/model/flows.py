"""Flows of one control field held at a constant input: x' = u g(x) for a duration T.

Many fields of legged robots and nonholonomic systems are *cascades*: order the coordinates the
field moves by levels, level 0 when their rate does not depend on any moving coordinate (a turning
angle, a leg angle), level L when it depends on moving coordinates of levels below L only (x' =
cos(theta) with theta turning). The flow of a cascade of depth d is d + 1 nested quadratures: Picard
sweeps x <- x0 + int_0^t u g(x), each of which makes one more level exact. Here they are done by
spectral quadrature on Chebyshev nodes (:mod:`stratplan.chebyshev`), with the resolution checked; a
field of depth 0 flows in a straight line, exactly. Fields with a cycle among their moving coordinates
(rotations) have no such structure and are left to an adaptive integrator.
"""
from __future__ import annotations

import numpy as np

from ..chebyshev import NODE_COUNTS, cumulative_integral, interpolate, resolved

__all__ = ["cascade_depth", "cascade_flow"]

#: cascades deeper than this are integrated adaptively (each level costs one sweep)
MAX_DEPTH = 12


def cascade_depth(g, x) -> int | None:
    """Depth of the field g (a sympy column) as a cascade in the coordinates x, or None when its
    moving coordinates depend on each other in a cycle."""
    moving = [i for i, gi in enumerate(g) if gi != 0]
    deps = {i: [j for j in moving if g[i].has(x[j])] for i in moving}
    level: dict = {}

    def visit(i, stack):
        if i in level:
            return level[i]
        if i in stack:
            return None
        stack.add(i)
        below = [visit(j, stack) for j in deps[i]]
        stack.discard(i)
        if any(b is None for b in below):
            return None
        level[i] = 1 + max(below) if below else 0
        return level[i]

    depths = [visit(i, set()) for i in moving]
    if any(d is None for d in depths):
        return None
    depth = max(depths, default=0)
    return depth if depth <= MAX_DEPTH else None


def cascade_flow(field, depth: int, x0, u: float, duration: float, ts):
    """States at the times ``ts`` (in (0, duration]) of the move, an array (len(ts), n); None when
    no node count resolves the flow, or for a move of no duration past depth 0. ``field`` evaluates
    g at the rows of an array (``compile_vector(...).many``)."""
    x0 = np.asarray(x0, dtype=float)
    ts = np.asarray(ts, dtype=float)
    if depth == 0:  # g is constant along its own flow: a straight line (a constant field too)
        g = field(x0[None, :])[0].ravel()
        return x0[None, :] + (u * ts)[:, None] * g[None, :]
    if duration <= 0:
        return None
    s, scale = ts / duration, u * duration
    for N in NODE_COUNTS:
        X = np.broadcast_to(x0, (N, x0.size))
        for _ in range(depth + 1):
            R = scale * field(X).reshape(N, -1)
            X = x0[None, :] + cumulative_integral(R)
        if resolved(R):
            out = interpolate(X, s)
            out[s == 1.0] = X[-1]  # the last node is the end of the move
            return out
    return None
