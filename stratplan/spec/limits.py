"""The optional ``limits:`` section: bounds on state coordinates (joint limits, a steering angle),
``limits: {phi: [-1.2, 1.2], h1: [0, 0.3]}``; ``null`` leaves a side open. Bounds are expressions
over the parameters. A plan's replayed trajectory must stay inside them at every sample."""
from __future__ import annotations

import sympy

from .expressions import names_infinity
from .validate import Validator

__all__ = ["read_limits"]


def read_limits(r: Validator, doc, state, parameter_symbols) -> dict:
    """{state name: (low, high)} with sympy expressions, or None for an open side."""
    if doc.get("limits") is None:
        return {}
    lm = r.mapping(doc["limits"], doc.value_marks["limits"], "limits")
    out = {}
    for name, value in lm.items():
        r.member(name, state, lm.key_marks[name], f"limits names {name!r}, which is not a state coordinate", "state")
        mark = lm.value_marks[name]
        pair = r.sequence(value, mark, f"limits of {name}")
        if len(pair) != 2:
            raise r.err(f"limits of {name} must be [low, high] (null for an open side)", mark)
        for v, m in zip(pair, pair.marks):  # -inf, .inf: what a user writes for an open side
            if names_infinity(v):
                raise r.err(f"limits of {name}: an open side is null ([null, 1.2]), not {v}", m)
        bounds = tuple(None if v is None else r.expr(v, parameter_symbols, m, f"limits of {name}")
                       for v, m in zip(pair, pair.marks))
        if all(b is None for b in bounds):
            raise r.err(f"limits of {name} bound neither side; give a number on one", mark)
        if all(b is not None and b.is_number for b in bounds) and not bool(sympy.Lt(bounds[0], bounds[1])):
            raise r.err(f"limits of {name}: the low bound {bounds[0]} must be below the high bound {bounds[1]}", mark)
        out[name] = bounds
    return out
