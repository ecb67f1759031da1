"""The optional ``drawing:`` section: where the animation draws each contact, as expressions of the
state (or, with legs, of the leg's coordinates)."""
from __future__ import annotations

import sympy

from .validate import Validator, excerpt

__all__ = ["read_drawing"]


def read_drawing(r: Validator, doc, symbols, contacts, template) -> dict:
    """Optional ``drawing``: where the animation draws each contact, as [x, y] expressions of the
    state: ``feet: {A: [x + 0.3*cos(theta), ...]}``, or with legs ``foot: [..]`` in leg terms."""
    if doc.get("drawing") is None:
        return {}
    d = r.mapping(doc["drawing"], doc.value_marks["drawing"], "drawing")
    r.check_keys(d, {"feet": False, "foot": False}, "drawing")

    def pair(value, mark, syms, what):
        lst = r.sequence(value, mark, what)
        if len(lst) != 2:
            raise r.err(f"{what} must be [x, y]", mark)
        return tuple(r.expr(v, syms, m, what) for v, m in zip(lst, lst.marks))

    out = {}
    if template is not None:
        if "foot" not in d:
            raise r.err("with legs, drawing gives foot: [x, y] in the leg's terms", d.mark)
        syms = {k: sympy.Symbol(k, real=True) for k in template.state if k in doc["state"]}
        syms.update({k: v for k, v in template.parameter_symbols.items()})
        syms.update(template.template_symbols)
        ex, ey = pair(d["foot"], d.value_marks["foot"], syms, "drawing: foot")
        for leg in template.legs:
            sub = template.leg_subs(leg)
            out[leg] = (ex.subs(sub, simultaneous=True), ey.subs(sub, simultaneous=True))
        return out
    if "feet" not in d:
        raise r.err("drawing gives feet: {contact: [x, y]}", d.mark)
    fm = r.mapping(d["feet"], d.value_marks["feet"], "drawing: feet")
    for c, value in fm.items():
        if c not in contacts:
            raise r.err(f"drawing names unknown contact {excerpt(c)}", fm.key_marks[c])
        out[c] = pair(value, fm.value_marks[c], symbols, f"drawing of {c}")
    return out
