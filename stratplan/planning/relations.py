"""Constant-coefficient relations between the extended fields of a block (which Hall elements'
fields repeat or combine others, the moves' reduction) and equal fields across blocks (ERRATA
Section 5), both found by comparing the fields' values at random points."""
from __future__ import annotations

import numpy as np
import sympy

from ..lie.brackets import HallFields, _sample_points
from ..model.compile import compile_vector

__all__ = ["field_relations"]


def field_relations(hf: HallFields, n: int, seed: int = 11) -> dict:
    """Per degree d, the independent Hall elements (pivots, greedily in basis order) and the matrix
    T that rewrites any combination of degree-d elements on them with the same vector field.

    Fields are compared as functions, by their values at random points (enough points that the
    sample matrix has more rows than columns), so only constant-coefficient relations count."""
    out = {}
    rng = np.random.default_rng(seed)
    for d in range(1, hf.k + 1):
        idx = hf.indices_of_degree(d)
        live = [i for i in idx if not hf.zero[i]]
        if not live:
            out[d] = ([], np.zeros((0, len(idx))))
            continue
        count = 2 * len(live) // n + 4
        pts = rng.uniform(-1.3, 1.3, size=(count, n))
        f = compile_vector(sympy.Matrix.hstack(*[hf.fields[i] for i in live]), hf.x, cse=False)
        with np.errstate(all="ignore"):
            F = np.concatenate([f(p) for p in pts], axis=0)  # (count * n, live)
        if not np.all(np.isfinite(F)):
            out[d] = (live, np.eye(len(idx))[[idx.index(i) for i in live]])
            continue
        scale = np.abs(F).max(axis=0)
        pivots = []
        for j in range(len(live)):
            trial = F[:, pivots + [j]] / np.maximum(scale[pivots + [j]], 1e-300)
            sv = np.linalg.svd(trial, compute_uv=False)
            if sv[-1] > 1e-9 * sv[0]:
                pivots.append(j)
        unit = np.maximum(scale, 1e-300)
        P = F[:, pivots] / unit[pivots]  # unit columns: lstsq's cut of small singular values would
        T = np.zeros((len(pivots), len(idx)))  # drop a field 1e20 times shorter than another
        for j, i in enumerate(live):
            r = np.linalg.lstsq(P, F[:, j] / unit[j], rcond=None)[0]
            r[np.abs(r) < 1e-12] = 0.0  # rounding, judged in the fields' sizes
            T[:, idx.index(i)] = r * unit[j] / unit[pivots]
        out[d] = ([live[p] for p in pivots], T)
    return out


def _trivial(reduction, hf) -> bool:
    return all(list(pivots) == hf.indices_of_degree(d) and np.allclose(T, np.eye(len(pivots)), rtol=0, atol=1e-12)
               for d, (pivots, T) in reduction.items())


def _first_equal(fields, robot):
    """For each field, the index of the first equal one (itself if none), comparing fingerprints at
    random points (the same test as :func:`~stratplan.lie.brackets.is_zero_field`)."""
    finger = compile_vector(sympy.Matrix.hstack(*fields), robot.x, cse=False)
    with np.errstate(all="ignore"):
        prints = np.array([finger(p) for p in _sample_points(robot.n)])  # (pts, n, cols)
    first, reps = [], []  # reps: the representatives so far, ascending
    for j in range(len(fields)):
        mine = prints[:, :, j]
        same = j
        if reps and np.all(np.isfinite(mine)):
            with np.errstate(all="ignore"):  # np.allclose(prints[.., i], mine) for every representative i at once
                # relative to the field's size, so two different fields 1e-12 long are not "equal"
                close = np.abs(prints[:, :, reps] - mine[:, :, None]) <= 1e-10 * (np.abs(mine).max() + np.abs(mine))[:, :, None]
            hits = np.flatnonzero(close.all(axis=(0, 1)))
            if len(hits):
                same = reps[hits[0]]
        if same == j:
            reps.append(j)
        first.append(same)
    return first
