"""The free nilpotent Lie algebra and group on m generators, truncated at degree k.

Conventions (``shared/paper/ERRATA.md``):

* bracket ``[A, B] = AB - BA`` in the tensor algebra, which matches the vector-field bracket
  ``[f, g] = (dg/dx) f - (df/dx) g`` when fields act as derivations;
* products are read left to right in time: ``e^{aX} e^{bY}`` flows along X, then along Y;
* backward P. Hall coordinates: ``S = e^{h_s B_s} ... e^{h_1 B_1}`` (B_s executed first),
  forward coordinates: ``S = e^{g_1 B_1} ... e^{g_s B_s}`` (B_1 executed first),
  coordinates of the first kind: ``S = exp(sum_i c_i B_i)``.

The P. Hall basis is built degree by degree (paper Section 2, rule 3); inside one degree the new
elements are ordered by the pair (index of B_i, index of B_j). For m = 2 and degree 4 this gives
X, Y, [X,Y], [X,[X,Y]], [Y,[X,Y]], [X,[X,[X,Y]]], [Y,[X,[X,Y]]], [Y,[Y,[X,Y]]].

Elements of the truncated tensor algebra are flat numpy arrays; the slice ``level(d)`` holds the
coefficients of the m**d words of length d in lexicographic order.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from math import factorial

import numpy as np

__all__ = [
    "HallElement",
    "hall_basis",
    "witt_dimension",
    "nilpotent_dimension",
    "FreeNilpotentLieAlgebra",
    "free_nilpotent_algebra",
]


@dataclass(frozen=True)
class HallElement:
    """A formal bracket: a generator index (``left is None``) or ``[left, right]`` by basis index."""

    index: int
    degree: int
    generator: int | None = None
    left: int | None = None
    right: int | None = None

    @property
    def is_generator(self) -> bool:
        return self.generator is not None


def witt_dimension(m: int, d: int) -> int:
    """Dimension of the degree-d part of the free Lie algebra on m generators (Witt's formula)."""
    total = 0
    for e in range(1, d + 1):
        if d % e == 0:
            total += _moebius(e) * m ** (d // e)
    return total // d


def nilpotent_dimension(m: int, k: int) -> int:
    """Dimension of the free nilpotent Lie algebra of step k on m generators (Witt's formula summed
    over the degrees 1..k): the number of its P. Hall basis elements."""
    return sum(witt_dimension(m, d) for d in range(1, k + 1))


def _moebius(n: int) -> int:
    result, p = 1, 2
    while p * p <= n:
        if n % p == 0:
            n //= p
            if n % p == 0:
                return 0
            result = -result
        p += 1
    return -result if n > 1 else result


@lru_cache(maxsize=None)
def hall_basis(m: int, k: int) -> tuple[HallElement, ...]:
    """The P. Hall basis of the free Lie algebra on m generators up to degree k (formal words)."""
    if m < 1 or k < 1:
        raise ValueError("hall_basis needs m >= 1 generators and degree k >= 1")
    if k == 1:
        return tuple(HallElement(i, 1, generator=i) for i in range(m))
    basis = list(hall_basis(m, k - 1))  # the basis up to k-1 is a prefix
    by_degree: dict = {}
    for b in basis:
        by_degree.setdefault(b.degree, []).append(b)
    new = []
    for a in range(1, k // 2 + 1):
        for bi in by_degree.get(a, []):
            for bj in by_degree.get(k - a, []):
                if bi.index < bj.index and (bj.is_generator or bj.left <= bi.index):
                    new.append((bi.index, bj.index))
    for i, j in sorted(new):
        basis.append(HallElement(len(basis), k, left=i, right=j))
    return tuple(basis)


def format_element(basis, index: int, names) -> str:
    """Human-readable bracket, e.g. ``[u1,[u1,u2]]``."""
    e = basis[index]
    if e.is_generator:
        return str(names[e.generator])
    return f"[{format_element(basis, e.left, names)},{format_element(basis, e.right, names)}]"


class FreeNilpotentLieAlgebra:
    """Free nilpotent Lie algebra of step k on m generators, with its group in the tensor algebra.

    Build one with :func:`free_nilpotent_algebra` (cached per (m, k)).
    """

    def __init__(self, m: int, k: int):
        self.m, self.k = m, k
        self.basis = hall_basis(m, k)
        self.dim = len(self.basis)
        self.degrees = np.array([b.degree for b in self.basis])
        self._by_degree = [[b.index for b in self.basis if b.degree == d] for d in range(k + 1)]
        self.offsets = np.cumsum([0] + [m**d for d in range(k + 1)])
        self.size = int(self.offsets[-1])  # entries of a truncated tensor
        self._products = self._product_table()
        self.expansions: list[np.ndarray] = []
        for b in self.basis:  # children come before their brackets
            self.expansions.append(self._expand(b))
        # projection of a homogeneous Lie polynomial of degree d onto the Hall elements of degree d
        self._projectors = [None]
        for d in range(1, k + 1):
            cols = np.array([self.expansions[i] for i in self._by_degree[d]]).T
            self._projectors.append(np.linalg.pinv(cols))
        self.structure_constants = self._structure_constants()
        # views, not copies (the constants are dense, dim^3): ad[i][l, j] = c_ij^l, and for row
        # vectors w @ structure_constants[i] = (ad[i] w^T)^T
        self.structure_constants.setflags(write=False)
        self.ad = np.transpose(self.structure_constants, (0, 2, 1))
        self._adT = self.structure_constants

    # ---- tensor algebra -------------------------------------------------------------------
    # A truncated tensor is one flat array: level d (the m**d words of length d, lexicographic) is
    # the slice level(d). The product is a fixed bilinear map, tabulated once as index triples.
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

    def _expand(self, b: HallElement):
        """Level-``degree`` tensor coefficients of a Hall element (a homogeneous Lie polynomial)."""
        if b.is_generator:
            v = np.zeros(self.m)
            v[b.generator] = 1.0
            return v
        x, y = self.expansions[b.left], self.expansions[b.right]
        return np.outer(x, y).ravel() - np.outer(y, x).ravel()

    def lie_to_tensor(self, coefficients):
        """Tensor of the Lie polynomial ``sum_i c_i B_i`` (no constant term)."""
        t = self.zero()
        for i, c in enumerate(coefficients):
            if c:
                t[self.level(self.basis[i].degree)] += c * self.expansions[i]
        return t

    def tensor_to_lie(self, t, check: bool = False):
        """Hall coordinates of a Lie polynomial given as a tensor (levels 1..k)."""
        c = np.zeros(self.dim)
        for d in range(1, self.k + 1):
            idx = self._by_degree[d]
            c[idx] = self._projectors[d] @ t[self.level(d)]
            if check:
                back = np.array([self.expansions[i] for i in idx]).T @ c[idx]
                lvl = t[self.level(d)]
                if not np.allclose(back, lvl, atol=1e-9 * (1 + np.abs(lvl).max())):
                    raise ValueError(f"level {d} of the tensor is not a Lie polynomial")
        return c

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

    def exp_element(self, i: int, h: float):
        """Group element e^{h B_i}."""
        b = self.basis[i]
        if b.is_generator:
            return self.exp_generator(b.generator, h)
        t = self.zero()
        t[self.level(b.degree)] = h * self.expansions[i]
        return self.exp(t, self.k // b.degree)  # t^n lives at level n * degree

    def inverse(self, g):
        return self.exp(-self.log(g))

    # ---- group in Hall coordinates -------------------------------------------------------------
    def moves_to_group(self, moves):
        """Product, in time order, of moves given as (generator, amplitude) pairs."""
        g = self.one()
        for i, a in moves:
            g = self.multiply(g, self.exp_generator(i, a))
        return g

    def bch(self, x, y):
        """First-kind coordinates of e^X e^Y, for X, Y given by Hall coordinates."""
        g = self.multiply(self.exp(self.lie_to_tensor(x)), self.exp(self.lie_to_tensor(y)))
        return self.tensor_to_lie(self.log(g))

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

    def first_kind(self, g, degree: int | None = None):
        """Coordinates of the first kind: ``g = exp(sum c_i B_i)`` (with ``degree``: only those of
        that degree are computed, the others are 0)."""
        if degree is None:
            return self.tensor_to_lie(self.log(g))
        c = np.zeros(self.dim)
        c[self._by_degree[degree]] = self._projectors[degree] @ self.log(g, degree)[self.level(degree)]
        return c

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

    # ---- structure constants and h' = A(h) v ----------------------------------------------------
    def _structure_constants(self):
        c = np.zeros((self.dim, self.dim, self.dim))
        for i, bi in enumerate(self.basis):
            for j, bj in enumerate(self.basis):
                d = bi.degree + bj.degree
                if d > self.k or i == j:
                    continue
                x, y = self.expansions[i], self.expansions[j]
                c[i, j, self._by_degree[d]] = self._projectors[d] @ (np.outer(x, y).ravel() - np.outer(y, x).ravel())
        c[np.abs(c) < 1e-12] = 0.0
        return c

    def bracket(self, x, y):
        """Bracket of two Lie elements in Hall coordinates."""
        return np.einsum("i,j,ijl->l", x, y, self.structure_constants)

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
        """h' = A(h) v for the backward P. Hall coordinates (paper Eq. 7)."""
        from scipy.linalg import solve_triangular

        return solve_triangular(self.M(h), v, lower=True, unit_diagonal=True, check_finite=False)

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

    def elements_of_degree(self, d: int) -> list[int]:
        return list(self._by_degree[d]) if d <= self.k else []


@lru_cache(maxsize=32)
def free_nilpotent_algebra(m: int, k: int) -> FreeNilpotentLieAlgebra:
    """The (cached) free nilpotent Lie algebra on m generators, step k."""
    return FreeNilpotentLieAlgebra(m, k)
