"""Backward P. Hall coordinates along a path: h(1) from h' = A(h) v (paper Eq. 7), with the fictitious
inputs v(t) of Eq. 4, by spectral Picard sweeps (DOP853 as the fallback and the reference)."""
from __future__ import annotations

import numpy as np

from ..chebyshev import NODE_COUNTS, cumulative_integral, resolved
from ..chebyshev import nodes as cheb_nodes
from ..errors import PlanningError
from ..replay import MAX_EVALUATIONS, _Budget, _counted, _OutOfTime, _Undefined, past_deadline
from .extended import ExtendedSystem


def _solve_ivp():
    """scipy's solve_ivp, imported when a flow first needs it (scipy.integrate takes 0.4 s to import)."""
    from scipy.integrate import solve_ivp

    return solve_ivp


__all__ = ["backward_coordinates", "COORD_RTOL", "COORD_ATOL"]

#: tolerances for integrating h' = A(h) v
COORD_RTOL = 1e-12
COORD_ATOL = 1e-13
#: node counts tried on a piece of the path, when the whole is not resolved, before it is halved
PIECE_NODES = NODE_COUNTS[:3]
#: at most this many halvings of the path (pieces of 1/64) before DOP853 takes a piece
MAX_HALVINGS = 6
#: field evaluations DOP853 may take on such a piece (1/64 of the path): a kink of the inputs takes
#: a few tens (26 on the ball's pieces), a pole of a field on the piece takes as many as it is given
#: (a plan of the rolling ball spent its 30 s on one)
PIECE_EVALUATIONS = 1000
OUT_OF_TIME = ("the time limit ran out while integrating the P. Hall coordinates: the fictitious inputs are stiff "
               "along this path. Try more --segments or another path")


def backward_coordinates(ext: ExtendedSystem, gamma, degree: int | None = None, method: str = "spectral",
                         sizes=None) -> list:
    """h(1) per stratum: integrate h' = A(h) v (Eq. 7) with the fictitious inputs v(t) of Eq. 4
    along gamma (on the fields of degree <= ``degree``); every coordinate is integrated, also those
    whose input is zero.

    ``method="spectral"`` (default): v is sampled at Chebyshev nodes (17, 33, ... until resolved) and
    h is found by Picard sweeps of spectral quadrature. The rate of a degree-d coordinate depends only
    on coordinates of lower degree (nilpotency), so sweep d makes degree d exact and k sweeps give
    h(1) to the quadrature's accuracy. If no node count resolves v and the rates, the path is cut in
    halves (up to 64 pieces), each solved from where the one before ended, and a piece still not
    resolved is integrated with DOP853, as is the whole path with ``method="ode"``. ``sizes``: the generators' lengths
    per block (:meth:`.ExtendedSystem.generator_sizes`), for inputs that do not depend on their units."""
    scale = None if sizes is None else ext.column_scales(sizes)
    lengths = ext.basis_lengths(sizes)  # resolution and tolerances are judged in the state's units
    if method == "spectral":
        return _spectral_coordinates(ext, gamma, degree, scale, lengths)
    if method != "ode":
        raise ValueError(f"method must be 'spectral' or 'ode', not {method!r}")
    return _ode_coordinates(ext, gamma, degree, scale, lengths)


def _spectral_coordinates(ext: ExtendedSystem, gamma, degree, scale, lengths):
    """h(1) on the whole path, or else on halves of it, each from where the one before ended
    (:func:`_pieces`, where DOP853 takes a piece that is still not resolved)."""
    whole = _spectral_piece(ext, gamma, degree, scale, lengths, 0.0, 1.0, None, NODE_COUNTS)
    if whole is not None:
        return whole
    return _pieces(ext, gamma, degree, scale, lengths, 0.0, 1.0, [np.zeros(d) for d in ext.block_dims], 1)


def _pieces(ext, gamma, degree, scale, lengths, a, b, H0, halvings):
    """h at t = b from h(a) = H0, on the halves of [a, b] in turn, each halved again
    where not resolved (at most :data:`MAX_HALVINGS` times) and integrated by DOP853 there at last.
    h' = A(h) v is an ODE in h, so pieces joined end to start are its solution; a kink of the
    fictitious inputs (a graded solve changing degree along the path) is then resolved about it."""
    mid = 0.5 * (a + b)
    for lo, hi in ((a, mid), (mid, b)):
        if past_deadline():  # up to 64 pieces, each of up to three node counts: seconds on a large algebra
            raise PlanningError(OUT_OF_TIME)
        H = _spectral_piece(ext, gamma, degree, scale, lengths, lo, hi, H0, PIECE_NODES)
        if H is None:
            H = (_pieces(ext, gamma, degree, scale, lengths, lo, hi, H0, halvings + 1) if halvings < MAX_HALVINGS
                 else _ode_coordinates(ext, gamma, degree, scale, lengths, lo, hi, H0, PIECE_EVALUATIONS))
        H0 = H
    return H0


def _spectral_piece(ext, gamma, degree, scale, lengths, a, b, H0, counts):
    """h(b) from h(a) = H0 (None: 0 at a = 0 of b = 1) by Picard sweeps on Chebyshev nodes of [a, b];
    None when no node count in ``counts`` resolves the fictitious inputs and the rates."""
    algebras = ext.algebras
    for N in counts:
        t = cheb_nodes(N) if H0 is None else a + (b - a) * cheb_nodes(N)
        X, Xdot = gamma.points(t), gamma.velocities(t)
        V, bad = ext.fictitious_inputs_many(X, Xdot, degree, scale)
        if bad is not None:
            raise PlanningError(ext.rank_message(X[bad], float(t[bad])))
        out = []
        blocks = ext.split_many(V)
        if not all(resolved(Vb * Lb) for Vb, Lb in zip(blocks, lengths)):
            continue
        for b_, (alg, Vb, Lb) in enumerate(zip(algebras, blocks, lengths)):
            H = np.zeros_like(Vb) if H0 is None else np.repeat(H0[b_][None, :], N, axis=0)
            for _ in range(alg.k):
                R = alg.backward_rates_many(H, Vb)
                if H0 is None:  # from 0 on the whole path: the sums as they always were
                    H = cumulative_integral(R)
                else:  # on [a, b], from H0
                    R = (b - a) * R
                    H = H0[b_][None, :] + cumulative_integral(R)
            if not resolved(R * Lb):
                break
            out.append(H[-1].copy())
        else:
            return out
    return None


def _ode_coordinates(ext: ExtendedSystem, gamma, degree, scale, lengths, a=0.0, b=1.0, H0=None, budget=None):
    """h(b) from h(a) = H0 (None: 0) by DOP853, in at most ``budget`` evaluations of the rates
    (default :data:`.replay.MAX_EVALUATIONS`)."""
    dims = ext.block_dims
    offsets = np.cumsum([0] + dims)
    algebras = ext.algebras

    def rates(t, H):
        v = ext.split(ext.fictitious_inputs(gamma.point(t), gamma.velocity(t), t, degree, scale))
        return np.concatenate([algebras[b].backward_rates(H[offsets[b]:offsets[b + 1]], v[b])
                               for b in range(len(dims))])

    try:
        start = np.zeros(offsets[-1]) if H0 is None else np.concatenate(H0)
        sol = _solve_ivp()(_counted(rates, budget), (a, b), start, method="DOP853",
                        rtol=COORD_RTOL, atol=COORD_ATOL / np.concatenate(lengths))
    except _OutOfTime:
        raise PlanningError(OUT_OF_TIME) from None
    except _Undefined:
        raise PlanningError("the P. Hall coordinates' rates are NaN or infinite on this path: the fictitious inputs "
                            "are not defined there. Try more --segments or another path") from None
    except _Budget:
        where = f" on t in [{a:.4g}, {b:.4g}]" if budget else ""
        raise PlanningError(f"integrating the P. Hall coordinates needs more than {budget or MAX_EVALUATIONS} "
                            f"evaluations{where}: the fictitious inputs are stiff along this path (a field's pole "
                            "or a rank lost near it). Try more --segments or another path") from None
    if not sol.success:
        raise PlanningError(f"integrating the P. Hall coordinates failed: {sol.message}")
    H = sol.y[:, -1]
    return [H[offsets[b]:offsets[b + 1]] for b in range(len(dims))]
