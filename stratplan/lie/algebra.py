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

The algebra is built on its two other parts: the truncated tensor algebra where its group lives
(:mod:`.tensor`: products, exp, log) and the coordinates on that group (:mod:`.coordinates`:
backward and forward P. Hall coordinates, Ad, A(h)). Entry point: :func:`free_nilpotent_algebra`.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .coordinates import PHallCoordinates
from .tensor import TruncatedTensorAlgebra

__all__ = [
    "HallElement",
    "hall_basis",
    "leaf_product",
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


def leaf_product(basis, index: int, lengths) -> float:
    """The product of ``lengths`` over the leaves of element ``index`` (with repeats): with each
    generator's field ``lengths[g]`` long, the scale of the element's bracket."""
    e = basis[index]
    if e.is_generator:
        return float(lengths[e.generator])
    return leaf_product(basis, e.left, lengths) * leaf_product(basis, e.right, lengths)


def format_element(basis, index: int, names) -> str:
    """Human-readable bracket, e.g. ``[u1,[u1,u2]]``."""
    e = basis[index]
    if e.is_generator:
        return str(names[e.generator])
    return f"[{format_element(basis, e.left, names)},{format_element(basis, e.right, names)}]"


class FreeNilpotentLieAlgebra(PHallCoordinates, TruncatedTensorAlgebra):
    """Free nilpotent Lie algebra of step k on m generators: its P. Hall basis, structure constants
    and first-kind coordinates, with its group in the truncated tensor algebra and the P. Hall
    coordinates on it.

    Build one with :func:`free_nilpotent_algebra` (cached per (m, k)).
    """

    def __init__(self, m: int, k: int):
        TruncatedTensorAlgebra.__init__(self, m, k)
        self.basis = hall_basis(m, k)
        self.dim = len(self.basis)
        self.degrees = np.array([b.degree for b in self.basis])
        self._by_degree = [[b.index for b in self.basis if b.degree == d] for d in range(k + 1)]
        self.expansions: list[np.ndarray] = []
        for b in self.basis:  # children come before their brackets
            self.expansions.append(self._expand(b))
        # projection of a homogeneous Lie polynomial of degree d onto the Hall elements of degree d
        self._projectors = [None]
        for d in range(1, k + 1):
            cols = np.array([self.expansions[i] for i in self._by_degree[d]]).reshape(-1, m**d).T
            self._projectors.append(np.linalg.pinv(cols))  # (0, m**d) when no element has degree d
        self.structure_constants = self._structure_constants()
        # views, not copies (the constants are dense, dim^3): ad[i][l, j] = c_ij^l, and for row
        # vectors w @ structure_constants[i] = (ad[i] w^T)^T
        self.structure_constants.setflags(write=False)
        self.ad = np.transpose(self.structure_constants, (0, 2, 1))
        self._adT = self.structure_constants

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

    def exp_element(self, i: int, h: float):
        """Group element e^{h B_i}."""
        b = self.basis[i]
        if b.is_generator:
            return self.exp_generator(b.generator, h)
        t = self.zero()
        t[self.level(b.degree)] = h * self.expansions[i]
        return self.exp(t, self.k // b.degree)  # t^n lives at level n * degree

    def bch(self, x, y):
        """First-kind coordinates of e^X e^Y, for X, Y given by Hall coordinates."""
        g = self.multiply(self.exp(self.lie_to_tensor(x)), self.exp(self.lie_to_tensor(y)))
        return self.tensor_to_lie(self.log(g))

    def first_kind(self, g, degree: int | None = None):
        """Coordinates of the first kind: ``g = exp(sum c_i B_i)`` (with ``degree``: only those of
        that degree are computed, the others are 0)."""
        if degree is None:
            return self.tensor_to_lie(self.log(g))
        c = np.zeros(self.dim)
        c[self._by_degree[degree]] = self._projectors[degree] @ self.log(g, degree)[self.level(degree)]
        return c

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

    def elements_of_degree(self, d: int) -> list[int]:
        return list(self._by_degree[d]) if d <= self.k else []


@lru_cache(maxsize=32)
def free_nilpotent_algebra(m: int, k: int) -> FreeNilpotentLieAlgebra:
    """The (cached) free nilpotent Lie algebra on m generators, step k."""
    return FreeNilpotentLieAlgebra(m, k)
