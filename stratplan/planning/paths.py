"""Paths gamma(t), t in [0, 1], in state space: straight lines, expressions in t, and pieces of them.

Each has ``point(t)`` and ``velocity(t)``, and ``points(ts)`` / ``velocities(ts)`` for an array of
times (one row per time)."""
from __future__ import annotations

import numpy as np
import sympy

from ..lie.brackets import derivative
from ..model.compile import compile_vector

__all__ = ["StraightPath", "ExpressionPath", "PathPiece", "ShiftedPath", "ContactPath", "arc_length", "Tube",
           "polyline_distances"]


class StraightPath:
    """gamma(t) = p + t (q - p)."""

    def __init__(self, p, q):
        self.p = np.asarray(p, float)
        self.q = np.asarray(q, float)

    def point(self, t):
        return self.p + t * (self.q - self.p)

    def velocity(self, t):
        return self.q - self.p

    def points(self, ts):
        return self.p[None, :] + np.asarray(ts, float)[:, None] * (self.q - self.p)[None, :]

    def velocities(self, ts):
        return np.broadcast_to(self.q - self.p, (len(ts), self.p.size)).copy()


class ExpressionPath:
    """gamma(t) given by sympy expressions in t per coordinate (others constant)."""

    def __init__(self, exprs, t_symbol):
        exprs = sympy.Matrix(exprs)
        self._pos = compile_vector(exprs, [t_symbol])
        self._vel = compile_vector([derivative(e, t_symbol) for e in exprs], [t_symbol])

    def point(self, t):
        return self._pos([float(t)]).ravel()

    def velocity(self, t):
        return self._vel([float(t)]).ravel()

    def points(self, ts):
        return self._pos.many(np.asarray(ts, float)[:, None])[:, :, 0]

    def velocities(self, ts):
        return self._vel.many(np.asarray(ts, float)[:, None])[:, :, 0]


class PathPiece:
    """The part of ``path`` on [t0, t1], re-timed to [0, 1] and shifted so that it starts at ``x0``;
    the shift decays linearly, so the piece still ends on the path."""

    def __init__(self, path, t0: float, t1: float, x0):
        self.path, self.t0, self.t1 = path, t0, t1
        self.offset = np.asarray(x0, float) - path.point(t0)

    def point(self, s):
        return self.path.point(self.t0 + s * (self.t1 - self.t0)) + (1 - s) * self.offset

    def velocity(self, s):
        return (self.t1 - self.t0) * self.path.velocity(self.t0 + s * (self.t1 - self.t0)) - self.offset

    def points(self, ss):
        ss = np.asarray(ss, float)
        return self.path.points(self.t0 + ss * (self.t1 - self.t0)) + (1 - ss)[:, None] * self.offset[None, :]

    def velocities(self, ss):
        ss = np.asarray(ss, float)
        return (self.t1 - self.t0) * self.path.velocities(self.t0 + ss * (self.t1 - self.t0)) - self.offset[None, :]


class ShiftedPath:
    """``path`` moved so that it runs from ``p`` to ``q``: offsets at both ends, blended linearly."""

    def __init__(self, path, p, q):
        self.path = path
        self.d0 = np.asarray(p, float) - path.point(0.0)
        self.d1 = np.asarray(q, float) - path.point(1.0)

    def point(self, t):
        return self.path.point(t) + (1 - t) * self.d0 + t * self.d1

    def velocity(self, t):
        return self.path.velocity(t) - self.d0 + self.d1

    def points(self, ts):
        ts = np.asarray(ts, float)[:, None]
        return self.path.points(ts[:, 0]) + (1 - ts) * self.d0[None, :] + ts * self.d1[None, :]

    def velocities(self, ts):
        return self.path.velocities(ts) - self.d0[None, :] + self.d1[None, :]


class ContactPath:
    """``path`` kept on the contacts c(x) = 0 (ground that is not flat): at each t the coordinates
    ``dependent`` (one per contact) are solved for by Newton's method, the others are the path's;
    the velocity is the exact derivative of that, d_dep = -J_dep^-1 J_free v_free. ``contacts(X)``
    gives the values at the rows of X, ``jacobian(X)`` their Jacobians."""

    def __init__(self, path, contacts, jacobian, dependent):
        self.path, self.contacts, self.jacobian = path, contacts, jacobian
        self.dep = list(dependent)
        self.free = [j for j in range(len(path.point(0.0))) if j not in self.dep]

    def points(self, ts):
        """(NaN where the contacts' Jacobian is singular: the planner then says where the way breaks.)"""
        P = np.array(self.path.points(ts), float)
        with np.errstate(all="ignore"):
            for _ in range(50):
                C = self.contacts(P).reshape(len(P), -1)
                if not np.all(np.isfinite(C)) or np.abs(C).max() <= 1e-15 * (1.0 + np.abs(P).max()):
                    break
                J = self.jacobian(P).reshape(len(P), C.shape[1], -1)[:, :, self.dep]
                P[:, self.dep] -= _solve(J, C)
        return P

    def velocities(self, ts):
        P, V = self.points(ts), np.array(self.path.velocities(ts), float)
        with np.errstate(all="ignore"):
            J = self.jacobian(P).reshape(len(P), len(self.dep), -1)
            rhs = np.einsum("kcj,kj->kc", J[:, :, self.free], V[:, self.free])
            V[:, self.dep] = -_solve(J[:, :, self.dep], rhs)
        return V

    def point(self, t):
        return self.points([t])[0]

    def velocity(self, t):
        return self.velocities([t])[0]

    @classmethod
    def around(cls, path, contacts, jacobian, tol: float, samples: int = 65, fixed=()):
        """``path`` itself when the contacts stay within ``tol`` of 0 along it (flat ground), else a
        ContactPath from the start to the end of ``path`` exactly, solving for coordinates not in
        ``fixed`` (those a --path names); None when the contacts cannot be solved for (a singular
        Jacobian: no such coordinate moves a contact)."""
        P = path.points(np.linspace(0.0, 1.0, samples))
        C = contacts(P).reshape(len(P), -1)
        if np.abs(C).max() <= tol:
            return path
        J0 = jacobian(P[:1]).reshape(C.shape[1], -1)
        dep = []
        for row in np.abs(J0):  # per contact the coordinate it depends on most, each used once
            row = row.copy()
            row[dep + list(fixed)] = -1.0
            dep.append(int(np.argmax(row)))
        if not np.linalg.cond(J0[:, dep]) < 1e8:
            return None
        on = cls(path, contacts, jacobian, dep)
        Q = on.points(np.linspace(0.0, 1.0, samples))
        if not (np.all(np.isfinite(Q)) and np.abs(contacts(Q)).max() <= tol):
            return None
        return ShiftedPath(on, path.point(0.0), path.point(1.0))  # the ends exactly where they were


def _solve(A, b):
    """x with A x = b for each of a stack of square systems; NaN for the whole stack when one is singular."""
    try:
        return np.linalg.solve(A, b[:, :, None])[:, :, 0]
    except np.linalg.LinAlgError:
        return np.full(b.shape, np.nan)


def leg_fraction(base, t_a, t_b, x, radius, length, chord_ratio) -> float:
    """The part of a leg (``base`` on [t_a, t_b], from x, of arc ``length``) to aim at: at most
    ``radius`` along its arc, and no more than keeps the step's chord at least ``chord_ratio`` of its
    arc (a step that loops back to where it began would have nothing to aim at)."""
    f = 1.0 if radius >= length else radius / length
    while f > 1e-9:
        piece = PathPiece(base, t_a, t_a + f * (t_b - t_a), x)
        chord = float(np.linalg.norm(piece.point(1.0) - x))
        if chord >= chord_ratio * arc_length(piece, samples=33):
            break
        f /= 2
    return f


def arc_length(path, columns=None, samples: int = 65) -> float:
    """The length of a path (in the given coordinate columns), from ``samples`` points."""
    P = path.points(np.linspace(0.0, 1.0, samples))
    if columns is not None:
        P = P[:, columns]
    return float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum())


class Tube:
    """Distances to a path in the coordinates it names (``columns``), as a polyline of ``count``
    points: ``deviation(X)`` is the largest distance of the rows of X to their nearest point."""

    def __init__(self, path, columns, count: int = 4097):
        self.columns = list(columns)
        self.t = np.linspace(0.0, 1.0, count)
        self.P = path.points(self.t)[:, self.columns]
        span = self.P.max(axis=0) - self.P.min(axis=0) if len(self.P) else np.zeros(0)
        #: the largest extent of the path over its coordinates
        self.extent = float(span.max()) if span.size else 0.0
        self._blocks = {}  # (lo, hi) -> the SegmentBlocks of that window of the polyline

    def deviation(self, X, t0: float = 0.0, t1: float = 1.0) -> float:
        """Largest distance of the states X (rows) to the part of the path with t in [t0, t1]."""
        X = np.atleast_2d(np.asarray(X, float))[:, self.columns]
        lo = max(0, int(np.searchsorted(self.t, t0, side="right")) - 2)
        hi = min(len(self.t), int(np.searchsorted(self.t, t1)) + 2)
        if hi - lo < 2:
            return float(np.linalg.norm(X - self.P[lo], axis=1).max())
        if (lo, hi) not in self._blocks:
            if len(self._blocks) > 256:
                self._blocks.clear()
            self._blocks[lo, hi] = SegmentBlocks(self.P[lo:hi - 1], self.P[lo + 1:hi])
        blocks = self._blocks[lo, hi]
        worst = 0.0
        for start in range(0, len(X), 4096):
            worst = max(worst, float(blocks.distances(X[start:start + 4096]).max()))
        return worst


class SegmentBlocks:
    """The segments [A[k], B[k]] of a polyline in blocks of ``size``, each inside a ball (centre c,
    radius r), for exact distances to it (:meth:`distances`)."""

    def __init__(self, A, B, size: int = 32):
        K = len(A)
        count = -(-K // size)
        members = np.minimum(np.arange(count * size), K - 1).reshape(count, size)  # the last one repeated
        AB = B - A
        self.A, self.AB = A[members], AB[members]  # (blocks, size, d)
        self.lengths = np.maximum(np.einsum("kd,kd->k", AB, AB), 1e-300)[members]
        ends = np.concatenate([self.A, B[members]], axis=1)
        self.centres = 0.5 * (ends.max(axis=1) + ends.min(axis=1))
        self.radii = np.linalg.norm(ends - self.centres[:, None, :], axis=2).max(axis=1)

    def distances(self, X):
        """The distance of each row of X to the nearest point of the segments: exact. Some end point
        lies within min_b (|x - c_b| + r_b) of x, and no point of block b is nearer than |x - c_b| - r_b,
        so only the blocks below that bound are measured (a few of a tube window's 30 to 130; measuring
        every segment was half of a tube plan's time)."""
        to_centre = np.linalg.norm(X[:, None, :] - self.centres[None, :, :], axis=2)  # (m, blocks)
        bound = (to_centre + self.radii).min(axis=1)
        rows, near = np.nonzero(to_centre - self.radii <= bound[:, None] * (1 + 1e-12) + 1e-300)
        Y = X[rows][:, None, :] - self.A[near]  # (pairs, size, d)
        AB = self.AB[near]
        s = np.clip(np.einsum("mkd,mkd->mk", Y, AB) / self.lengths[near], 0.0, 1.0)
        dist = np.linalg.norm(Y - s[:, :, None] * AB, axis=2).min(axis=1)
        out = np.full(len(X), np.inf)  # a row that is not finite has no block: it is in no tube
        if len(rows):
            first = np.flatnonzero(np.r_[True, rows[1:] != rows[:-1]])  # rows come sorted
            out[rows[first]] = np.minimum.reduceat(dist, first)
        return out


def polyline_distances(X, A, B):
    """The distance of each row of X to the nearest point of the segments [A[k], B[k]] (exact)."""
    return SegmentBlocks(np.asarray(A, float), np.asarray(B, float)).distances(np.atleast_2d(np.asarray(X, float)))
