"""Paths gamma(t), t in [0, 1], in state space: straight lines, expressions in t, and pieces of them.

Each has ``point(t)`` and ``velocity(t)``, and ``points(ts)`` / ``velocities(ts)`` for an array of
times (one row per time)."""
from __future__ import annotations

import numpy as np
import sympy

from ..model.robot import compile_vector

__all__ = ["StraightPath", "ExpressionPath", "PathPiece", "ShiftedPath"]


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
        self._vel = compile_vector(exprs.diff(t_symbol), [t_symbol])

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
