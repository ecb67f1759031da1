"""Flows of one control field held at a constant input: x' = u g(x) for a duration T.

Order the coordinates the field moves by their dependencies: coordinate i depends on j when the rate
g_i contains x_j. The strongly connected components of that graph, ordered by levels (level 0 when
a component depends on no other moving coordinate), give the flow's structure:

* a component of one coordinate that does not depend on itself is a *quadrature*: once the levels
  below it are known along the move, x_i = x_i(0) + int u g_i (a turning angle, then x' = cos(theta));
* a *block* (a cycle: x' = -y, y' = x, or the trailer's theta1' = sin(theta - theta1)) is solved by
  spectral collocation on its own coordinates, the levels below it known: a block of one coordinate
  by Newton's method in function space (each linear step solved by its integrating factor), a larger
  one by Picard sweeps, then Newton's method on the collocation equations if they are slow.

Everything is done on Chebyshev-Lobatto nodes of the move (:mod:`stratplan.chebyshev`), with the
resolution of the rates checked (a cascade takes depth + 1 sweeps of the whole field on 17, 33, ...
257 nodes; a field with blocks goes level by level on 17, 33 or 65); a move that is not resolved is
halved in time (recursively). A field of depth 0 (no coordinate depends on a moving one) flows in a straight line,
exactly. :class:`FieldFlow` is the entry point; its ``flow`` returns None where it cannot vouch for
the result (blocks larger than :data:`MAX_BLOCK`, no convergence), and the replay then integrates
with DOP853.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..chebyshev import NODE_COUNTS, cumulative_integral, interpolate, quadrature_matrix, resolved

__all__ = ["FlowStructure", "flow_structure", "FieldFlow", "profile_time", "MAX_DEPTH", "MAX_BLOCK"]

#: fields with more levels than this are integrated adaptively (each level costs one evaluation)
MAX_DEPTH = 12
#: blocks (cycles) with more coordinates than this are integrated adaptively
MAX_BLOCK = 6
#: node counts tried on one piece of a move before it is halved
PIECE_NODES = (17, 33, 65)
#: at most this many halvings of one move
MAX_HALVINGS = 10
NEWTON_STEPS = 12
PICARD_SWEEPS = 30
#: Newton steps on a block of one coordinate (:meth:`FieldFlow._scalar_block`) before its Picard sweeps
SCALAR_NEWTON_STEPS = 8
#: the largest entry with axis None (NaN if any is): ndarray.max without its Python wrapper, for the inner loops
_largest = np.maximum.reduce


def _row(v, N):
    """A compiled row function's value at N nodes as an array (it returns a number for a constant)."""
    return v if getattr(v, "shape", None) == (N,) else np.full(N, float(v))


def profile_time(profile: str, s, T: float):
    """tau(s): a move with a time profile (``smooth``: u(s) = a (1 - cos(2 pi s / T))) is at time s
    where the constant move with the same mean input a is at tau(s) = s - (T / 2 pi) sin(2 pi s / T),
    since both have the same integral of u so far (identity for ``constant``)."""
    s = np.asarray(s, dtype=float)
    if profile == "constant" or T <= 0:
        return s
    tau = s - (T / (2 * np.pi)) * np.sin(2 * np.pi * s / T)
    tau[s == T] = T  # the end of the move, exactly
    return tau


@dataclass(frozen=True)
class FlowStructure:
    """The levels of a field: per level, the quadrature coordinates and the blocks (tuples of
    coordinate indices) that depend only on lower levels (and blocks on themselves)."""

    levels: tuple  # ((singles, (block, block, ...)), ...)

    @property
    def depth(self) -> int:
        return len(self.levels) - 1

    @property
    def blocks(self) -> tuple:
        return tuple(b for _, blocks in self.levels for b in blocks)

    @property
    def is_cascade(self) -> bool:
        """No cycles: the flow is nested quadratures (depth + 1 of them)."""
        return not self.blocks


def flow_structure(g, x) -> FlowStructure | None:
    """The structure of the field g (a sympy column) in the coordinates x; None when it is deeper
    than :data:`MAX_DEPTH` or has a block larger than :data:`MAX_BLOCK`."""
    moving = [i for i, gi in enumerate(g) if gi != 0]
    deps = {i: [j for j in moving if g[i].has(x[j])] for i in moving}
    components = _strongly_connected(moving, deps)  # dependencies come first
    component_of = {i: c for c, members in enumerate(components) for i in members}
    level = []
    for c, members in enumerate(components):
        below = {component_of[j] for i in members for j in deps[i]} - {c}
        level.append(1 + max(level[b] for b in below) if below else 0)
    if not components:  # the zero field
        return FlowStructure((((), ()),))
    depth = max(level)
    if depth > MAX_DEPTH:
        return None
    levels = []
    for L in range(depth + 1):
        singles, blocks = [], []
        for c, members in enumerate(components):
            if level[c] != L:
                continue
            cyclic = len(members) > 1 or members[0] in deps[members[0]]
            if cyclic:
                if len(members) > MAX_BLOCK:
                    return None
                blocks.append(tuple(sorted(members)))
            else:
                singles.append(members[0])
        levels.append((tuple(sorted(singles)), tuple(blocks)))
    return FlowStructure(tuple(levels))


def _strongly_connected(vertices, edges):
    """Tarjan's algorithm; components in an order where every component comes after those it
    depends on (edges i -> j: i depends on j)."""
    index, low, stack, on_stack, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            members = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                members.append(w)
                if w == v:
                    break
            out.append(members)

    for v in vertices:
        if v not in index:
            visit(v)
    return out


class FieldFlow:
    """The flow of one field. ``field`` evaluates g at the rows of an array (``compile_vector(...).many``)
    and ``rows`` the same at the columns of a transposed one (``compile_vector(...).rows``: a list of
    values per component); for each block (in the order of ``structure.blocks``), ``block_rates``
    gives (the coordinates its rates use, a function of those rows: ``compile_rows``) and
    ``block_jacobians`` the rates' derivatives by the block's own coordinates, a function of the same
    rows giving the d x d entries row by row (``compile_rows``)."""

    def __init__(self, structure: FlowStructure, field, rows, block_rates=(), block_jacobians=()):
        self.structure = structure
        self.field = field
        self.rows = rows
        self.block_rates = dict(zip(structure.blocks, block_rates))
        self.block_jacobians = dict(zip(structure.blocks, block_jacobians))
        #: the field is constant along its own flow: its flow for time a is x + a g(x), exactly
        self.straight = structure.depth == 0 and not structure.blocks
        self._cascade = structure.is_cascade

    def flow(self, x0, u: float, duration: float, ts):
        """States at the times ``ts`` (in [0, duration]) of the move, an array (len(ts), n); None
        when the flow cannot be resolved (the replay then integrates adaptively)."""
        x0 = np.asarray(x0, dtype=float)
        ts = np.asarray(ts, dtype=float)
        if self.straight:
            g = self.field(x0[None, :])[0].ravel()
            return x0[None, :] + (u * ts)[:, None] * g[None, :]
        if duration <= 0:
            return np.repeat(x0[None, :], len(ts), axis=0)
        return self._pieces(x0, u * duration, ts / duration, 0)

    def _pieces(self, x0, scale, s, halvings):
        """States at the fractions ``s`` of a move of total "time" scale = u T from x0."""
        X = self._piece(x0, scale)
        if X is not None:
            if len(s) == 1 and s[0] == 1.0:  # only the end of the move: the last node
                return X[-1:].copy()
            out = interpolate(X, s)
            out[s == 1.0] = X[-1]  # the last node is the end of the move
            return out
        if halvings >= MAX_HALVINGS:
            return None
        first = s <= 0.5
        mid = self._pieces(x0, scale / 2, np.append(2 * s[first], 1.0), halvings + 1)
        if mid is None:
            return None
        second = self._pieces(mid[-1], scale / 2, 2 * s[~first] - 1.0, halvings + 1)
        if second is None:
            return None
        out = np.empty((len(s), x0.size))
        out[first], out[~first] = mid[:-1], second
        return out

    def _piece(self, x0, scale):
        """The states at the nodes of one piece (nodes x n), or None (unresolved, no convergence)."""
        if self._cascade:
            return self._sweeps(x0, scale)
        for N in PIECE_NODES:
            with np.errstate(all="ignore"):
                XT = self._collocate(x0, scale, N)
                if XT is None:
                    continue
                # the rates along the result must be resolved by the nodes (NaN fails too)
                R = np.empty_like(XT)
                for i, v in enumerate(self.rows(XT)):
                    R[i] = v
                if not resolved(R.T):
                    continue
            return XT.T
        return None

    def _sweeps(self, x0, scale):
        """A cascade: depth + 1 Picard sweeps of the whole field, each making one more level exact."""
        for N in NODE_COUNTS:
            X = np.broadcast_to(x0, (N, x0.size))
            with np.errstate(all="ignore"):
                for _ in range(self.structure.depth + 1):
                    R = scale * self.field(X).reshape(N, -1)
                    X = x0[None, :] + cumulative_integral(R)
            if resolved(R):
                return X
        return None

    def _collocate(self, x0, scale, N):
        """Level by level: quadratures, then the blocks; the states at the nodes, transposed."""
        QT = scale * quadrature_matrix(N).T  # row @ QT: the cumulative integral of scale * row
        XT = np.repeat(x0[:, None], N, axis=1)
        for singles, blocks in self.structure.levels:
            if singles:
                values = self.rows(XT)
                for i in singles:
                    v = values[i]
                    XT[i] = x0[i] + (v @ QT if getattr(v, "shape", None) == (N,) else float(v) * QT.sum(axis=0))
            for block in blocks:
                if not self._block(XT, x0, QT, N, block):
                    return None
        return XT

    def _block(self, XT, x0, QT, N, block):
        """Solve Y = x0_B + Q (scale g_B) for the block's coordinates at the nodes, in place in XT:
        Picard sweeps, which converge for any move (the integral operator is of Volterra type: the
        error after k sweeps is like (L |u| T)^k / k!), then Newton's method if they are slow."""
        used, rates = self.block_rates[block]
        if len(block) == 1 and self._scalar_block(XT, x0[block[0]], QT, N, block[0]):
            return True
        args = [XT[i] for i in used]  # rows of XT (views): the levels below are final
        own = [(used.index(c), a) for a, c in enumerate(block)]
        y0 = x0[list(block)][:, None]
        G = np.empty((len(block), N))

        def integral(Y):
            for p, a in own:
                args[p] = Y[a]
            for a, v in enumerate(rates(*args)):
                G[a] = v  # (broadcasts a constant)
            out = G @ QT
            out += y0
            return out

        Y = integral(np.repeat(y0, N, axis=1))
        limit = 2e-15 * (1.0 + _largest(np.abs(Y), None))
        change = np.empty_like(Y)
        for _ in range(PICARD_SWEEPS):
            new = integral(Y)
            np.subtract(new, Y, out=change)
            np.abs(change, out=change)
            Y = new
            size = _largest(change, None)
            if size <= limit:
                XT[list(block)] = Y
                return True
            if not size < np.inf:
                return False
        return self._newton(XT, x0, QT, N, block, Y)

    def _scalar_block(self, XT, y0, QT, N, c):
        """A block of one coordinate, y' = s g(t, y), in place in XT: Newton's method in function space
        from y = y0. With P = y0 + Q(s g(Y)) (a Picard sweep) and R = P - Y, the next iterate is
        P + w where w' = s D (w + R), w(0) = 0, D = dg/dy along Y: solved exactly by its integrating
        factor, w = E Q(s D R / E) with E = exp(Q(s D)). Two to four evaluations where Picard takes 8
        to 17 (the trailer's moves), and the same fixed point: it stops on the same test of the Picard
        residual. False (XT untouched) when the residual does not shrink: the Picard sweeps follow."""
        used, rates = self.block_rates[(c,)]
        jac = self.block_jacobians[(c,)]
        args = [XT[i] for i in used]
        p = used.index(c)
        Y, limit, before = XT[c], None, np.inf
        for _ in range(SCALAR_NEWTON_STEPS):
            args[p] = Y
            P = _row(rates(*args)[0], N) @ QT
            P += y0
            R = P - Y
            size = _largest(np.abs(R), None)
            if limit is None:
                limit = 2e-15 * (1.0 + _largest(np.abs(P), None))
            if size <= limit:
                XT[c] = P
                return True
            if not size < before:  # NaN fails too
                return False
            before = size
            D = _row(jac(*args)[0], N)
            E = np.exp(D @ QT)
            Y = P + E * ((D * R / E) @ QT)
        return False

    def _newton(self, XT, x0, QT, N, block, Y):
        """Newton's method on the collocation equations of a block, from Y (d x nodes), in place."""
        cols = list(block)
        d = len(cols)
        (used, rates), jac = self.block_rates[block], self.block_jacobians[block]
        Q = QT.T  # scaled
        y0 = x0[cols][:, None]
        G = np.empty((d, N))
        eye = np.eye(N * d)
        args = [XT[i] for i in used]  # rows of XT (views): they see each Y written into XT
        D = np.empty((d * d, N))
        for _ in range(NEWTON_STEPS):
            XT[cols] = Y
            for a, v in enumerate(rates(*args)):
                G[a] = v
            residual = (Y - y0 - G @ QT).T  # (N, d)
            for k, v in enumerate(jac(*args)):
                D[k] = v
            J = eye - np.einsum("ij,jab->iajb", Q, D.T.reshape(N, d, d)).reshape(N * d, N * d)
            if not np.all(np.isfinite(J)) or not np.all(np.isfinite(residual)):
                return False
            try:
                step = np.linalg.solve(J, residual.reshape(N * d)).reshape(N, d).T
            except np.linalg.LinAlgError:
                return False
            Y = Y - step
            size = np.abs(step).max()
            if not size < np.inf:
                return False
            if size <= 1e-14 * (1.0 + np.abs(Y).max()):
                XT[cols] = Y
                return True
        return False
