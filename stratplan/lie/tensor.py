"""The truncated tensor algebra on m letters up to degree k, where the free nilpotent group lives:
products, exp and log (so BCH products), and the group elements of moves.

A truncated tensor is one flat numpy array: level d (the m**d words of length d, lexicographic) is
the slice ``level(d)``. The product is a fixed bilinear map, tabulated once as index triples.
Products are read left to right in time (ERRATA): ``e^{aX} e^{bY}`` flows along X, then along Y.
"""
from __future__ import annotations

from math import factorial

import numpy as np

__all__ = ["TruncatedTensorAlgebra"]


class TruncatedTensorAlgebra:
    """Tensors over m letters truncated above degree k."""

    def __init__(self, m: int, k: int):
        self.m, self.k = m, k
        self.offsets = np.cumsum([0] + [m**d for d in range(k + 1)])
        self.size = int(self.offsets[-1])  # entries of a truncated tensor
        self._products = self._product_table()

    def level(self, d: int) -> slice:
        return slice(int(self.offsets[d]), int(self.offsets[d + 1]))

    def _product_table(self):
        out_idx, a_idx, b_idx, cuts = [], [], [], []
        for top in range(self.k + 1):  # pairs sorted by the level of the product
            for a in range(top + 1):
                b = top - a
                ia, ib = np.meshgrid(np.arange(self.m**a), np.arange(self.m**b), indexing="ij")
                a_idx.append((self.offsets[a] + ia).ravel())
                b_idx.append((self.offsets[b] + ib).ravel())
                out_idx.append((self.offsets[top] + ia * self.m**b + ib).ravel())
            cuts.append(sum(len(x) for x in out_idx))
        return np.concatenate(out_idx), np.concatenate(a_idx), np.concatenate(b_idx), cuts

    def zero(self):
        return np.zeros(self.size)

    def one(self):
        t = self.zero()
        t[0] = 1.0
        return t

    def multiply(self, x, y, top: int | None = None):
        """Product in the truncated tensor algebra (levels above ``top`` are left zero)."""
        out_idx, a_idx, b_idx, cuts = self._products
        c = cuts[self.k if top is None else top]
        return np.bincount(out_idx[:c], weights=x[a_idx[:c]] * y[b_idx[:c]], minlength=self.size)

    def exp(self, t, terms: int | None = None):
        """exp of a tensor without constant term: sum_n t^n / n!, n up to ``terms`` (default k; a
        tensor whose lowest level is d needs only k // d)."""
        out, power = self.one(), self.one()
        for n in range(1, (self.k if terms is None else terms) + 1):
            power = self.multiply(power, t)
            out = out + power / factorial(n)
        return out

    def log(self, g, top: int | None = None):
        """log of a group-like tensor with constant term 1: sum (-1)^{n+1} (g-1)^n / n (levels up
        to ``top``; the others are left zero)."""
        top = self.k if top is None else top
        y = np.array(g, dtype=float)
        y[0] -= 1.0
        out, power = self.zero(), self.one()
        for n in range(1, top + 1):
            power = self.multiply(power, y, top)
            out = out + (1.0 if n % 2 else -1.0) * power / n
        return out

    def exp_generator(self, i: int, a: float):
        """Group element of one move: flow along generator i for amplitude a."""
        out = self.zero()
        out[0] = 1.0
        word = 0
        for d in range(1, self.k + 1):
            word = word * self.m + i
            out[self.offsets[d] + word] = a**d / factorial(d)
        return out

    def inverse(self, g):
        return self.exp(-self.log(g))

    def moves_to_group(self, moves):
        """Product, in time order, of moves given as (generator, amplitude) pairs."""
        g = self.one()
        for i, a in moves:
            g = self.multiply(g, self.exp_generator(i, a))
        return g
