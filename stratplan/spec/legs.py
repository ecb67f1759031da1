"""The ``legs:`` section: a leg template (per-leg coordinates, contact, stance and air fields, and the
rule of which sets of legs may be down) instead of listing every stratum."""
from __future__ import annotations

import sympy

from .expressions import parameter_value
from .templates import LegTemplate
from .validate import Validator, excerpt
from .yaml_nodes import LocatedList, LocatedMap
from ..errors import SpecError

__all__ = ["read_legs", "LEG_KEYS"]

LEG_KEYS = {"names": True, "parameters": False, "coordinates": True, "contact": True, "inputs": True,
            "allowed": True, "description": False}


def read_legs(r: Validator, value, mark, body_state, parameters, parameter_symbols, contacts, order):
    """Parse a leg template; extends parameters, parameter_symbols and contacts in place and returns
    (template, full state, full state symbols)."""
    t = r.mapping(value, mark, "legs")
    r.check_keys(t, LEG_KEYS, "legs")
    tm = t.value_marks
    names_list = r.sequence(t["names"], tm["names"], "legs: names")
    legs = []
    for item, m in zip(names_list, names_list.marks):
        leg = r.name(item, m, "leg name")
        if leg in legs:
            raise r.err(f"leg {leg!r} is listed twice", m)
        legs.append(leg)
    if not legs:
        raise r.err("legs: names must list at least one leg", tm["names"])
    template_symbols = {}
    leg_parameters = {}
    if t.get("parameters") is not None:
        pm = r.mapping(t["parameters"], tm["parameters"], "legs: parameters")
        for key, vals in pm.items():
            base = r.name(key, pm.key_marks[key], "leg parameter name")
            vl = r.sequence(vals, pm.value_marks[key], f"leg parameter {base!r}")
            if len(vl) != len(legs):
                raise r.err(f"leg parameter {base!r} has {len(vl)} values for {len(legs)} legs; give one per leg",
                            pm.value_marks[key])
            try:
                leg_parameters[base] = tuple(parameter_value(v, f"leg parameter {base!r}") for v in vl)
            except SpecError as exc:
                raise r.err(exc.message, pm.value_marks[key]) from None
            template_symbols[base] = sympy.Symbol(base, real=True)
    coord_list = r.sequence(t["coordinates"], tm["coordinates"], "legs: coordinates")
    coordinates = []
    for item, m in zip(coord_list, coord_list.marks):
        c = r.name(item, m, "leg coordinate name")
        if c in coordinates or c in template_symbols:
            raise r.err(f"leg coordinate {c!r} is defined twice", m)
        coordinates.append(c)
        template_symbols[c] = sympy.Symbol(c, real=True)
    for base in template_symbols:
        if base in body_state or base in parameters:
            raise r.err(f"leg name {base!r} clashes with a body coordinate or parameter; rename it", mark)
    state = list(body_state)
    for c in coordinates:
        for leg in legs:
            full = f"{c}_{leg}"
            if full in state or full in parameters:
                raise r.err(f"the per-leg coordinate {full!r} clashes with another name; rename it", mark)
            state.append(full)
    state_symbols = tuple(sympy.Symbol(x, real=True) for x in state)
    for base, vals in leg_parameters.items():
        for leg, v in zip(legs, vals):
            full = f"{base}_{leg}"
            if full in parameters or full in state:
                raise r.err(f"the per-leg parameter {full!r} clashes with another name; rename it", mark)
            parameters[full] = v
            parameter_symbols[full] = sympy.Symbol(full, real=True)
    symbols = {k: v for k, v in parameter_symbols.items() if k in parameters and not any(
        k == f"{b}_{leg}" for b in leg_parameters for leg in legs)}
    symbols.update({x: sympy.Symbol(x, real=True) for x in body_state})
    symbols.update(template_symbols)
    contact_expr = r.expr(t["contact"], symbols, tm["contact"], "legs: contact")
    if not any(contact_expr.has(template_symbols[c]) for c in coordinates):
        raise r.err("legs: contact must depend on the leg's coordinates (it is 0 while the leg touches)",
                    tm["contact"])
    inputs = {}
    im = r.mapping(t["inputs"], tm["inputs"], "legs: inputs")
    targets = list(body_state) + coordinates
    for kind, forms in im.items():
        kind = r.name(kind, im.key_marks[kind], "leg input name")
        fm = r.mapping(forms, im.value_marks[kind], f"leg input {kind!r}")
        r.check_keys(fm, {"stance": False, "air": False}, f"leg input {kind!r}")
        parsed = {"stance": None, "air": None}
        for phase in ("stance", "air"):
            if fm.get(phase) is None:
                continue
            field_map = r.mapping(fm[phase], fm.value_marks[phase], f"leg input {kind!r}, {phase}")
            out = {}
            for target, e in field_map.items():
                r.member(target, targets, field_map.key_marks[target],
                         f"leg input {kind!r}, {phase}: {target!r} is not a body or leg coordinate", "allowed")
                out[target] = r.expr(e, symbols, field_map.value_marks[target], f"leg input {kind!r}, {phase}, {target}")
            parsed[phase] = out
        if parsed["stance"] is None and parsed["air"] is None:
            raise r.err(f"leg input {kind!r} needs a stance or an air field", im.value_marks[kind])
        inputs[kind] = parsed
    if not inputs:
        raise r.err("legs: inputs must define at least one input", tm["inputs"])
    min_down, allowed_sets = None, None
    allowed = t["allowed"]
    if isinstance(allowed, LocatedMap):
        r.check_keys(allowed, {"min_down": True}, "legs: allowed")
        min_down = r.integer(allowed["min_down"], allowed.value_marks["min_down"], "legs: allowed: min_down",
                             0, len(legs))
    elif isinstance(allowed, LocatedList):
        sets = []
        for item, m in zip(allowed, allowed.marks):
            down = r.sequence(item, m, "each allowed set of legs down")
            for g, gm in zip(down, down.marks):
                if g not in legs:
                    raise r.err(f"allowed set names unknown leg {excerpt(g)} (legs: {', '.join(legs)})", gm)
            if frozenset(down) in sets:
                raise r.err("this allowed set of legs is listed twice", m)
            sets.append(frozenset(down))
        if frozenset(legs) not in sets:
            sets.insert(0, frozenset(legs))  # all legs down is always allowed
        allowed_sets = tuple(sets)
    else:
        raise r.err("legs: allowed must be {min_down: K} or a list of the sets of legs that may be down",
                    tm["allowed"])
    for leg in legs:
        sub = {}
        for base, sym in template_symbols.items():
            sub[sym] = state_symbols[state.index(f"{base}_{leg}")] if base in coordinates \
                else parameter_symbols[f"{base}_{leg}"]
        contacts[leg] = contact_expr.subs(sub, simultaneous=True)
    template = LegTemplate(tuple(legs), tuple(coordinates), leg_parameters, inputs, template_symbols,
                           tuple(state), state_symbols, parameter_symbols, min_down, allowed_sets, order, t.mark)
    return template, state, state_symbols
