"""Backward P. Hall coordinates along a path: h(1) from h' = A(h) v (paper Eq. 7), with the fictitious
inputs v(t) of Eq. 4, by spectral Picard sweeps (DOP853 as the fallback and the reference)."""
from __future__ import annotations

import numpy as np

from ..chebyshev import NODE_COUNTS, cumulative_integral, resolved
from ..chebyshev import nodes as cheb_nodes
from ..errors import PlanningError
from ..replay import MAX_EVALUATIONS, _Budget, _counted, _OutOfTime
from .extended import ExtendedSystem


def _solve_ivp():
    """scipy's solve_ivp, imported when a flow first needs it (scipy.integrate takes 0.4 s to import)."""
    from scipy.integrate import solve_ivp

    return solve_ivp


__all__ = ["backward_coordinates", "COORD_RTOL", "COORD_ATOL"]

#: tolerances for integrating h' = A(h) v
COORD_RTOL = 1e-12
COORD_ATOL = 1e-13


def backward_coordinates(ext: ExtendedSystem, gamma, degree: int | None = None, method: str = "spectral",
                         sizes=None) -> list:
    """h(1) per stratum: integrate h' = A(h) v (Eq. 7) with the fictitious inputs v(t) of Eq. 4
    along gamma (on the fields of degree <= ``degree``); every coordinate is integrated, also those
    whose input is zero.

    ``method="spectral"`` (default): v is sampled at Chebyshev nodes (17, 33, ... until resolved) and
    h is found by Picard sweeps of spectral quadrature. The rate of a degree-d coordinate depends only
    on coordinates of lower degree (nilpotency), so sweep d makes degree d exact and k sweeps give
    h(1) to the quadrature's accuracy. If no node count resolves v and the rates, or with
    ``method="ode"``, h' = A(h) v is integrated with DOP853. ``sizes``: the generators' lengths
    per block (:meth:`.ExtendedSystem.generator_sizes`), for inputs that do not depend on their units."""
    scale = None if sizes is None else ext.column_scales(sizes)
    lengths = ext.basis_lengths(sizes)  # resolution and tolerances are judged in the state's units
    if method == "spectral":
        h = _spectral_coordinates(ext, gamma, degree, scale, lengths)
        if h is not None:
            return h
    elif method != "ode":
        raise ValueError(f"method must be 'spectral' or 'ode', not {method!r}")
    return _ode_coordinates(ext, gamma, degree, scale, lengths)


def _spectral_coordinates(ext: ExtendedSystem, gamma, degree, scale, lengths):
    algebras = ext.algebras
    for N in NODE_COUNTS:
        t = cheb_nodes(N)
        X, Xdot = gamma.points(t), gamma.velocities(t)
        V, bad = ext.fictitious_inputs_many(X, Xdot, degree, scale)
        if bad is not None:
            raise PlanningError(ext.rank_message(X[bad], float(t[bad])))
        out = []
        blocks = ext.split_many(V)
        if not all(resolved(Vb * Lb) for Vb, Lb in zip(blocks, lengths)):
            continue
        for alg, Vb, Lb in zip(algebras, blocks, lengths):
            H = np.zeros_like(Vb)
            for _ in range(alg.k):
                R = alg.backward_rates_many(H, Vb)
                H = cumulative_integral(R)
            if not resolved(R * Lb):
                break
            out.append(H[-1].copy())
        else:
            return out
    return None


def _ode_coordinates(ext: ExtendedSystem, gamma, degree, scale, lengths):
    dims = ext.block_dims
    offsets = np.cumsum([0] + dims)
    algebras = ext.algebras

    def rates(t, H):
        v = ext.split(ext.fictitious_inputs(gamma.point(t), gamma.velocity(t), t, degree, scale))
        return np.concatenate([algebras[b].backward_rates(H[offsets[b]:offsets[b + 1]], v[b])
                               for b in range(len(dims))])

    try:
        sol = _solve_ivp()(_counted(rates), (0.0, 1.0), np.zeros(offsets[-1]), method="DOP853",
                        rtol=COORD_RTOL, atol=COORD_ATOL / np.concatenate(lengths))
    except _OutOfTime:
        raise PlanningError("the time limit ran out while integrating the P. Hall coordinates: the fictitious "
                            "inputs are stiff along this path. Try more --segments or another path") from None
    except _Budget:
        raise PlanningError(f"integrating the P. Hall coordinates needs more than {MAX_EVALUATIONS} steps: the "
                            "fictitious inputs are stiff along this path. Try more --segments or another path") from None
    if not sol.success:
        raise PlanningError(f"integrating the P. Hall coordinates failed: {sol.message}")
    H = sol.y[:, -1]
    return [H[offsets[b]:offsets[b + 1]] for b in range(len(dims))]
