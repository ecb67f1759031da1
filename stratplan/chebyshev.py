"""Spectral quadrature on Chebyshev-Lobatto nodes of [0, 1].

A smooth function sampled at N = 2^q + 1 nodes is represented by its Chebyshev interpolant; its
cumulative integral from 0 at the same nodes is one matrix product (Clenshaw-Curtis), exact for
polynomials of degree < N and spectrally accurate for analytic functions. Whether N samples resolve
a function is read from the decay of its Chebyshev coefficients.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.polynomial import chebyshev as C

__all__ = ["nodes", "cumulative_integral", "quadrature_matrix", "resolved", "interpolate", "NODE_COUNTS", "RESOLUTION_TOL"]

#: node counts tried in turn (nested: each contains the nodes of the one before)
NODE_COUNTS = (17, 33, 65, 129, 257)
#: a function is resolved when its trailing Chebyshev coefficients are below this (relative)
RESOLUTION_TOL = 1e-13


@lru_cache(maxsize=None)
def _tables(N: int):
    x = -np.cos(np.pi * np.arange(N) / (N - 1))  # ascending on [-1, 1]
    V = C.chebvander(x, N - 1)  # V[k, j] = T_j(x_k)
    Vinv = np.linalg.inv(V)
    Vint = np.empty_like(V)
    for j in range(N):
        e = np.zeros(N)
        e[j] = 1.0
        Vint[:, j] = C.chebval(x, C.chebint(e, lbnd=-1.0)) / 2.0  # dt = dx / 2
    Q = Vint @ Vinv
    for a in (x, Vinv, Q):
        a.setflags(write=False)
    return (x + 1.0) / 2.0, Vinv, Q


def nodes(N: int) -> np.ndarray:
    """The N Chebyshev-Lobatto nodes of [0, 1], ascending (0 and 1 included)."""
    return _tables(N)[0]


def cumulative_integral(values: np.ndarray) -> np.ndarray:
    """int_0^t f at the nodes, for f sampled at the nodes (axis 0 runs over the nodes)."""
    return _tables(values.shape[0])[2] @ values


def quadrature_matrix(N: int) -> np.ndarray:
    """The matrix Q of :func:`cumulative_integral` for N nodes (read-only)."""
    return _tables(N)[2]


def resolved(values: np.ndarray, tol: float = RESOLUTION_TOL) -> bool:
    """True when the samples (axis 0: nodes) are resolved: the last eighth of every column's
    Chebyshev coefficients is below ``tol`` times the column's size (and 1)."""
    N = values.shape[0]
    flat = values.reshape(N, -1)
    tail = np.abs(_tail_rows(N) @ flat).max(axis=0)  # NaN or inf in the samples propagates here
    size = np.abs(flat).max(axis=0)
    np.maximum(size, 1.0, out=size)
    return bool((tail <= tol * size).all())


@lru_cache(maxsize=None)
def _tail_rows(N: int) -> np.ndarray:
    """The rows of the values -> coefficients map that give the last eighth of the coefficients."""
    rows = _tables(N)[1][-max(2, N // 8):].copy()
    rows.setflags(write=False)
    return rows


@lru_cache(maxsize=64)
def _interpolation_matrix(N: int, s: tuple) -> np.ndarray:
    B = C.chebvander(2.0 * np.asarray(s) - 1.0, N - 1) @ _tables(N)[1]
    B.setflags(write=False)
    return B


def interpolate(values: np.ndarray, s) -> np.ndarray:
    """The interpolant of samples at the N nodes (axis 0), evaluated at the points ``s`` of [0, 1]."""
    return _interpolation_matrix(values.shape[0], tuple(float(v) for v in s)) @ values
