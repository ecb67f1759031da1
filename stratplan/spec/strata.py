"""The ``strata:`` section of a robot file: each stratum's contacts and control vector fields
(paper Eq. 8), one list or mapping over the state per input."""
from __future__ import annotations

from dataclasses import dataclass

import sympy

from .validate import MAX_ORDER, RESERVED_COLUMNS, SPLIT_HINT, Validator, excerpt, kind, split_by_yaml
from .yaml_nodes import LocatedList, LocatedMap

__all__ = ["StratumSpec", "read_strata", "STRATUM_KEYS"]

STRATUM_KEYS = {"name": True, "contacts": False, "fields": True, "order": False, "description": False}


@dataclass
class StratumSpec:
    name: str
    contacts: tuple[str, ...]
    fields: dict  # input name -> tuple of sympy expressions over state and parameter symbols
    order: int | None
    mark: tuple
    field_marks: dict = None  # input name -> (line, column) of its field


def read_strata(r: Validator, value, mark, state, symbols, contacts) -> tuple[list, list]:
    """(strata, input names in order of first appearance) from the ``strata:`` list."""
    strata_list = r.sequence(value, mark, "strata")
    if not strata_list:
        raise r.err("strata must list at least one stratum", mark)
    strata, inputs, seen_contact_sets = [], [], {}
    for item, item_mark in zip(strata_list, strata_list.marks):
        st = r.mapping(item, item_mark, "each stratum")
        r.check_keys(st, STRATUM_KEYS, "a stratum")
        sname = r.name(st["name"], st.value_marks["name"], "stratum name")
        if any(s.name == sname for s in strata):
            raise r.err(f"stratum {sname!r} is defined twice", st.value_marks["name"])
        ccs = _stratum_contacts(r, st, sname, contacts)
        key = frozenset(ccs)
        if key in seen_contact_sets:
            raise r.err(f"strata {seen_contact_sets[key]!r} and {sname!r} have the same contacts; "
                        "a stratum is defined by which contacts touch", st.mark)
        seen_contact_sets[key] = sname
        fields, marks = _stratum_fields(r, st, sname, state, symbols, contacts)
        inputs += [i for i in fields if i not in inputs]
        sorder = None
        if "order" in st:
            sorder = r.integer(st["order"], st.value_marks["order"], f"order of stratum {sname!r}", 1, MAX_ORDER)
        strata.append(StratumSpec(sname, tuple(ccs), fields, sorder, st.mark, marks))
    return strata, inputs


def _stratum_contacts(r: Validator, st, sname, contacts) -> list:
    ccs = []
    if st.get("contacts") is not None:
        cl = r.sequence(st["contacts"], st.value_marks["contacts"], f"contacts of stratum {sname!r}")
        for c, cmark in zip(cl, cl.marks):
            if not isinstance(c, str) or c not in contacts:
                known = ", ".join(contacts) or "none declared"
                raise r.err(f"stratum {sname!r} names unknown contact {excerpt(c)} (contacts: {known}); "
                            "declare it under 'contacts'", cmark)
            if c in ccs:
                raise r.err(f"contact {excerpt(c)} listed twice in stratum {sname!r}", cmark)
            ccs.append(c)
    return ccs


def _stratum_fields(r: Validator, st, sname, state, symbols, contacts) -> dict:
    fields_map = r.mapping(st["fields"], st.value_marks["fields"], f"fields of stratum {sname!r}")
    if not fields_map:
        raise r.err(f"stratum {sname!r} has no fields", st.value_marks["fields"])
    fields, marks = {}, {}
    for iname, fval in fields_map.items():
        iname = r.name(iname, fields_map.key_marks[iname], "input name")
        if iname in symbols or iname in RESERVED_COLUMNS or iname in contacts:
            raise r.err(f"input name {iname!r} clashes with a state, parameter, contact or "
                        "output column name; rename the input", fields_map.key_marks[iname])
        fmark = fields_map.value_marks[iname]
        what = f"field {iname!r} of stratum {sname!r}"
        if isinstance(fval, LocatedList):
            if len(fval) != len(state):
                hint = f"; some components' {SPLIT_HINT}" if split_by_yaml(*fval) else "; give one per coordinate"
                raise r.err(f"{what} has {len(fval)} components but the state has {len(state)} "
                            f"({', '.join(state)}){hint}", fmark)
            comps = tuple(r.expr(v, symbols, m, f"{what}, component {state[i]}")
                          for i, (v, m) in enumerate(zip(fval, fval.marks)))
        elif isinstance(fval, LocatedMap):
            parsed = {}
            for k in fval:  # in the file's order: a value cut at a comma is met before its rest
                r.member(k, state, fval.key_marks[k], f"{what} names {k!r}, which is not a state coordinate")
                parsed[k] = r.expr(fval[k], symbols, fval.value_marks[k], f"{what}, component {k}")
            comps = tuple(parsed.get(s, sympy.Integer(0)) for s in state)
        else:
            raise r.err(f"{what} must be a list over the state or a mapping state: expression, "
                        f"got {kind(fval)}", fmark)
        fields[iname] = comps
        marks[iname] = fields_map.key_marks[iname]
    return fields, marks
