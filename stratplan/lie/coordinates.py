"""Coordinates on the free nilpotent group: backward and forward P. Hall coordinates, ``Ad``, and the
matrix A(h) of h' = A(h) v (paper Eqs. 6-7; METHOD-NOTES, "Backward P. Hall coordinates").

Backward coordinates: ``S = e^{h_s B_s} ... e^{h_1 B_1}`` (B_s executed first); forward coordinates:
``S = e^{g_1 B_1} ... e^{g_s B_s}`` (B_1 executed first). :class:`PHallCoordinates` is a part of
:class:`~stratplan.lie.algebra.FreeNilpotentLieAlgebra`, which supplies the basis, the structure
constants (``ad``) and the group operations it uses.
"""
from __future__ import annotations

import numpy as np

__all__ = ["PHallCoordinates"]


class PHallCoordinates:
    """Coordinates of the first and second kind of a free nilpotent group (a mixin: needs ``dim``,
    ``k``, ``basis``, ``degrees``, ``ad``, ``_adT``, ``one``, ``multiply``, ``exp_element`` and
    ``first_kind``)."""

    def from_backward(self, h):
        """Group element ``e^{h_s B_s} ... e^{h_1 B_1}``."""
        g = self.one()
        for i in reversed(range(self.dim)):
            if h[i]:
                g = self.multiply(g, self.exp_element(i, h[i]))
        return g

    def from_forward(self, g_coords):
        """Group element ``e^{g_1 B_1} ... e^{g_s B_s}``."""
        g = self.one()
        for i in range(self.dim):
            if g_coords[i]:
                g = self.multiply(g, self.exp_element(i, g_coords[i]))
        return g

    def to_backward(self, g):
        """Backward coordinates of a group element, peeling off B_1 first (from the right)."""
        return self._peel(g, backward=True)

    def to_forward(self, g):
        """Forward coordinates of a group element, peeling off B_1 first (from the left)."""
        return self._peel(g, backward=False)

    def _peel(self, g, backward: bool):
        # e^{h_i B_i} is determined, degree by degree, by the B_i coefficient of log of the
        # remainder once the factors B_1..B_{i-1} are removed: lower-degree coordinates are exact
        # and those of equal degree commute modulo higher degree.
        coords = np.zeros(self.dim)
        rest = g
        for i in range(self.dim):
            c = self.first_kind(rest)[i]
            coords[i] = c
            factor_inv = self.exp_element(i, -c)
            rest = self.multiply(rest, factor_inv) if backward else self.multiply(factor_inv, rest)
        return coords

    def Ad_exp(self, i: int, h: float):
        """Matrix of Ad(e^{h B_i}) = exp(h ad_{B_i}) acting on Hall coordinates (ad is nilpotent)."""
        a = self.ad[i] * h
        out = np.eye(self.dim)
        term = np.eye(self.dim)
        for p in range(1, self.k // self.basis[i].degree + 1):
            term = term @ a / p
            out = out + term
        return out

    def M(self, h):
        """The matrix with v = M(h) h' (METHOD-NOTES): column j = Ad(e^{-h_1 B_1})...Ad(e^{-h_{j-1} B_{j-1}}) e_j.

        M is unit lower triangular (the basis is ordered by degree), so A(h) = M(h)^{-1} is a
        polynomial in h (paper Eqs. 6-7).
        """
        out = np.zeros((self.dim, self.dim))
        q = np.eye(self.dim)
        for j in range(self.dim):
            out[:, j] = q[:, j]
            if h[j]:
                q = q @ self.Ad_exp(j, -h[j])
        return out

    def backward_rates(self, h, v):
        """h' = A(h) v for the backward P. Hall coordinates (paper Eq. 7), by the forward substitution
        of :meth:`backward_rates_many`: O(dim^3) a point, where forming M(h) is O(dim^4) (a merged
        algebra of 285 elements took seconds a call, and a DOP853 fallback minutes a step)."""
        return self.backward_rates_many(np.asarray(h, float)[None, :], np.asarray(v, float)[None, :])[0]

    def backward_rates_many(self, H, V):
        """h' = A(h) v at many points at once (rows of H and V), without forming M(h).

        Since v = sum_j h'_j Ad(e^{-h_1 B_1})...Ad(e^{-h_{j-1} B_{j-1}}) B_j and each Ad adds only
        elements of higher degree, h'_j is read off as coordinate j of w, after which
        w <- Ad(e^{h_j B_j}) (w - h'_j B_j) for the next j (forward substitution in M(h))."""
        H = np.atleast_2d(np.asarray(H, float))
        W = np.array(np.atleast_2d(V), dtype=float)
        out = np.empty_like(W)
        for j in range(self.dim):
            out[:, j] = W[:, j]
            W[:, j] = 0.0
            # ad_j^p raises degrees by p * deg_j and the lowest degree is 1, so p <= (k - 1) / deg_j
            powers = (self.k - 1) // int(self.degrees[j])
            h = H[:, j]
            if powers == 0 or not h.any():
                continue
            term = W
            for p in range(1, powers + 1):
                term = (term @ self._adT[j]) * (h / p)[:, None]
                W = W + term
        return out

    def A(self, h):
        """The matrix A(h) = M(h)^{-1} of Eq. 7."""
        from scipy.linalg import solve_triangular

        return solve_triangular(self.M(h), np.eye(self.dim), lower=True, unit_diagonal=True)
