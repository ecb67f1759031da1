"""Robot files: read and validate the YAML format (README, "Robot file format").

The spec knows names and expressions, nothing of brackets or planning. Every error names the file,
line and column, what is wrong and how to fix it.
"""
from __future__ import annotations

import hashlib

import difflib
from dataclasses import dataclass, field
from pathlib import Path

import sympy

from .errors import SpecError
from .expressions import parse_expression, to_number, validate_name
from .yaml_nodes import LocatedList, LocatedMap, load_located

__all__ = ["RobotSpec", "StratumSpec", "TaskSpec", "load_spec", "parse_spec", "PATH_VARIABLE",
           "RESERVED_COLUMNS", "MAX_ORDER"]

PATH_VARIABLE = "t"
RESERVED_COLUMNS = {"segment", "move", "stratum", "t_start", "duration", "t"}
MAX_ORDER = 8

TOP_KEYS = {"name": True, "description": False, "parameters": False, "state": True,
            "contacts": False, "order": False, "strata": False, "legs": False, "inputs": False,
            "drawing": False, "tasks": False}
LEG_KEYS = {"names": True, "parameters": False, "coordinates": True, "contact": True, "inputs": True,
            "allowed": True, "description": False}
STRATUM_KEYS = {"name": True, "contacts": False, "fields": True, "order": False, "description": False}
TASK_KEYS = {"start": False, "goal": False, "path": False, "segments": False, "order": False,
             "iterations": False, "tol": False, "description": False}


@dataclass
class StratumSpec:
    name: str
    contacts: tuple[str, ...]
    fields: dict  # input name -> tuple of sympy expressions over state and parameter symbols
    order: int | None
    mark: tuple


@dataclass
class TaskSpec:
    name: str
    start: dict  # state name -> sympy expression over parameters
    goal: dict
    path: dict  # state name -> sympy expression over parameters and t
    segments: int | None
    order: int | None
    iterations: int | None
    tol: float | None
    description: str = ""


@dataclass
class RobotSpec:
    source: str
    name: str
    description: str
    parameters: dict  # name -> sympy number
    state: tuple[str, ...]
    contacts: dict  # contact name -> sympy expression
    order: int
    strata: list
    tasks: dict
    inputs: tuple[str, ...]
    state_symbols: tuple = field(default=())
    parameter_symbols: dict = field(default_factory=dict)
    template: object = None  # a LegTemplate when the file describes legs instead of strata
    drawing: dict = field(default_factory=dict)  # contact -> (x expr, y expr) for the animation
    digest: str = ""  # sha256 of the file's text (names the symbolic cache)

    @property
    def symbols(self) -> dict:
        out = dict(self.parameter_symbols)
        out.update(zip(self.state, self.state_symbols))
        return out


class _Reader:
    def __init__(self, source: str):
        self.source = source

    def err(self, message, mark=None):
        line, col = mark if mark else (None, None)
        return SpecError(message, self.source, line, col)

    def check_keys(self, mapping, allowed: dict, where: str):
        for key in mapping:
            if key not in allowed:
                close = difflib.get_close_matches(key, list(allowed), n=1)
                hint = f"; did you mean {close[0]!r}?" if close else f"; allowed keys: {', '.join(allowed)}"
                raise self.err(f"unknown key {key!r} in {where}{hint}", mapping.key_marks[key])
        for key, required in allowed.items():
            if required and key not in mapping:
                raise self.err(f"{where} is missing the required key {key!r}", mapping.mark)

    def member(self, name, allowed, mark, message, listing=None):
        """Raise ``message`` with a "did you mean" hint (else the list of allowed names) unless
        ``name`` is in ``allowed``."""
        if name in allowed:
            return name
        close = difflib.get_close_matches(str(name), list(allowed), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else (f" ({listing}: {', '.join(allowed)})" if listing else "")
        raise self.err(message + hint, mark)

    def mapping(self, value, mark, what):
        if not isinstance(value, LocatedMap):
            raise self.err(f"{what} must be a mapping (key: value), got {_kind(value)}", mark)
        return value

    def sequence(self, value, mark, what):
        if not isinstance(value, LocatedList):
            raise self.err(f"{what} must be a list, got {_kind(value)}", mark)
        return value

    def name(self, value, mark, what):
        try:
            return validate_name(value, what)
        except SpecError as exc:
            raise self.err(exc.message, mark) from None

    def expr(self, value, symbols, mark, what):
        try:
            return parse_expression(value, symbols)
        except SpecError as exc:
            raise self.err(f"{what}: {exc.message}", mark) from None

    def integer(self, value, mark, what, low=1, high=None):
        if isinstance(value, bool) or not isinstance(value, int) or value < low or (high and value > high):
            rng = f"between {low} and {high}" if high else f"at least {low}"
            raise self.err(f"{what} must be an integer {rng}, got {value!r}", mark)
        return value

    def positive(self, value, mark, what):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
            raise self.err(f"{what} must be a positive number, got {value!r}", mark)
        return float(value)


def _kind(value):
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return "a list"
    if value is None:
        return "nothing"
    return f"{type(value).__name__} {value!r}"


def load_spec(path) -> RobotSpec:
    """Read and validate a robot file."""
    path = Path(path)
    source = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SpecError("no such file; check the path", source) from None
    except IsADirectoryError:
        raise SpecError("is a directory, not a robot file", source) from None
    except UnicodeDecodeError:
        raise SpecError("is not UTF-8 text", source) from None
    except OSError as exc:
        raise SpecError(f"cannot read: {exc.strerror}", source) from None
    return parse_spec(text, source)


def parse_spec(text: str, source: str = "<robot>") -> RobotSpec:
    """Validate robot-file text (see :func:`load_spec`)."""
    r = _Reader(source)
    doc = load_located(text, source)
    if not isinstance(doc, LocatedMap):
        raise r.err(f"a robot file must be a mapping with name, state and strata, got {_kind(doc)}",
                    getattr(doc, "mark", (1, 1)))
    r.check_keys(doc, TOP_KEYS, "the robot file")
    vm = doc.value_marks

    name = doc["name"]
    if not isinstance(name, str) or not name.strip():
        raise r.err("name must be a non-empty string", vm["name"])
    if not all(c.isalnum() or c in "-_." for c in name) or name.startswith("."):
        raise r.err("name may use letters, digits, '-', '_' and '.' (it names the output folder)", vm["name"])
    description = doc.get("description") or ""
    if not isinstance(description, str):
        raise r.err("description must be text", vm["description"])

    parameters, parameter_symbols = {}, {}
    if "parameters" in doc and doc["parameters"] is not None:
        params = r.mapping(doc["parameters"], vm["parameters"], "parameters")
        for key, value in params.items():
            pname = r.name(key, params.key_marks[key], "parameter name")
            if pname == PATH_VARIABLE:
                raise r.err(f"parameter name {PATH_VARIABLE!r} is reserved for the path variable",
                            params.key_marks[key])
            try:
                parameters[pname] = to_number(value, f"parameter {pname!r}")
            except SpecError as exc:
                raise r.err(exc.message, params.value_marks[key]) from None
            parameter_symbols[pname] = sympy.Symbol(pname, real=True)

    states = r.sequence(doc["state"], vm["state"], "state")
    if not states:
        raise r.err("state must list at least one coordinate", vm["state"])
    state = []
    for item, mark in zip(states, states.marks):
        sname = r.name(item, mark, "state name")
        if sname in state:
            raise r.err(f"state coordinate {sname!r} is listed twice", mark)
        if sname in parameters:
            raise r.err(f"{sname!r} is both a parameter and a state coordinate; rename one", mark)
        if sname in RESERVED_COLUMNS:
            raise r.err(f"state name {sname!r} is reserved (output column); rename it", mark)
        state.append(sname)
    state_symbols = tuple(sympy.Symbol(s, real=True) for s in state)
    symbols = dict(parameter_symbols)
    symbols.update(zip(state, state_symbols))

    contacts = {}
    if doc.get("contacts") is not None:
        cmap = r.mapping(doc["contacts"], vm["contacts"], "contacts")
        for key, value in cmap.items():
            cname = r.name(key, cmap.key_marks[key], "contact name")
            contacts[cname] = r.expr(value, symbols, cmap.value_marks[key], f"contact {cname!r}")
            if not any(contacts[cname].has(s) for s in state_symbols):
                raise r.err(f"contact {cname!r} does not depend on the state; give the expression "
                            "that is 0 while the contact touches", cmap.value_marks[key])

    order = 2
    if "order" in doc:
        order = r.integer(doc["order"], vm["order"], "order", 1, MAX_ORDER)

    if ("strata" in doc) == ("legs" in doc):
        raise r.err("give either 'strata' (every stratum listed) or 'legs' (a leg template), not "
                    + ("both" if "strata" in doc else "neither"), doc.mark)
    strata, inputs, template = [], [], None
    if "legs" in doc:
        if contacts:
            raise r.err("with a leg template the contacts are the legs; remove 'contacts'", vm["contacts"])
        template, state, state_symbols = _read_legs(r, doc["legs"], vm["legs"], state, parameters,
                                                           parameter_symbols, contacts, order)
        inputs = [f"{kind}_{leg}" for leg in template.legs for kind in template.inputs]
    else:
        strata_list = r.sequence(doc["strata"], vm["strata"], "strata")
        if not strata_list:
            raise r.err("strata must list at least one stratum", vm["strata"])
        seen_contact_sets = {}
        for item, mark in zip(strata_list, strata_list.marks):
            st = r.mapping(item, mark, "each stratum")
            r.check_keys(st, STRATUM_KEYS, "a stratum")
            sname = r.name(st["name"], st.value_marks["name"], "stratum name")
            if any(s.name == sname for s in strata):
                raise r.err(f"stratum {sname!r} is defined twice", st.value_marks["name"])
            ccs = []
            if st.get("contacts") is not None:
                cl = r.sequence(st["contacts"], st.value_marks["contacts"], f"contacts of stratum {sname!r}")
                for c, cmark in zip(cl, cl.marks):
                    if not isinstance(c, str) or c not in contacts:
                        known = ", ".join(contacts) or "none declared"
                        raise r.err(f"stratum {sname!r} names unknown contact {c!r} (contacts: {known}); "
                                    "declare it under 'contacts'", cmark)
                    if c in ccs:
                        raise r.err(f"contact {c!r} listed twice in stratum {sname!r}", cmark)
                    ccs.append(c)
            key = frozenset(ccs)
            if key in seen_contact_sets:
                raise r.err(f"strata {seen_contact_sets[key]!r} and {sname!r} have the same contacts; "
                            "a stratum is defined by which contacts touch", st.mark)
            seen_contact_sets[key] = sname
            fields_map = r.mapping(st["fields"], st.value_marks["fields"], f"fields of stratum {sname!r}")
            if not fields_map:
                raise r.err(f"stratum {sname!r} has no fields", st.value_marks["fields"])
            fields = {}
            for iname, fval in fields_map.items():
                iname = r.name(iname, fields_map.key_marks[iname], "input name")
                if iname in symbols or iname in RESERVED_COLUMNS or iname in contacts:
                    raise r.err(f"input name {iname!r} clashes with a state, parameter, contact or "
                                "output column name; rename the input", fields_map.key_marks[iname])
                fmark = fields_map.value_marks[iname]
                what = f"field {iname!r} of stratum {sname!r}"
                if isinstance(fval, LocatedList):
                    if len(fval) != len(state):
                        raise r.err(f"{what} has {len(fval)} components but the state has {len(state)} "
                                    f"({', '.join(state)}); give one per coordinate", fmark)
                    comps = tuple(r.expr(v, symbols, m, f"{what}, component {state[i]}")
                                  for i, (v, m) in enumerate(zip(fval, fval.marks)))
                elif isinstance(fval, LocatedMap):
                    for k in fval:
                        r.member(k, state, fval.key_marks[k], f"{what} names {k!r}, which is not a state coordinate")
                    comps = tuple(r.expr(fval[s], symbols, fval.value_marks[s], f"{what}, component {s}")
                                  if s in fval else sympy.Integer(0) for s in state)
                else:
                    raise r.err(f"{what} must be a list over the state or a mapping state: expression, "
                                f"got {_kind(fval)}", fmark)
                fields[iname] = comps
                if iname not in inputs:
                    inputs.append(iname)
            sorder = None
            if "order" in st:
                sorder = r.integer(st["order"], st.value_marks["order"], f"order of stratum {sname!r}", 1, MAX_ORDER)
            strata.append(StratumSpec(sname, tuple(ccs), fields, sorder, st.mark))

    if doc.get("inputs") is not None:  # optional: the order of the inputs (controls.csv columns)
        il = r.sequence(doc["inputs"], vm["inputs"], "inputs")
        if sorted(map(str, il)) != sorted(inputs) or len(set(map(str, il))) != len(il):
            raise r.err(f"inputs must list each input of the strata once ({', '.join(inputs)})", vm["inputs"])
        inputs = [str(i) for i in il]

    drawing = _read_drawing(r, doc, symbols if template is None else None, contacts, template)

    tasks = {}
    if doc.get("tasks") is not None:
        tmap = r.mapping(doc["tasks"], vm["tasks"], "tasks")
        for tname, tval in tmap.items():
            tname = r.name(tname, tmap.key_marks[tname], "task name")
            tasks[tname] = _read_task(r, tname, tval, tmap.value_marks[tname], state, parameter_symbols)

    return RobotSpec(source, name, description, parameters, tuple(state), contacts, order, strata,
                     tasks, tuple(inputs), tuple(state_symbols), parameter_symbols, template, drawing,
                     hashlib.sha256(text.encode("utf-8")).hexdigest())


def _read_drawing(r: _Reader, doc, symbols, contacts, template) -> dict:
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
            raise r.err(f"drawing names unknown contact {c!r}", fm.key_marks[c])
        out[c] = pair(value, fm.value_marks[c], symbols, f"drawing of {c}")
    return out


def _read_legs(r: _Reader, value, mark, body_state, parameters, parameter_symbols, contacts, order):
    """Parse a leg template; extends parameters, parameter_symbols and contacts in place and returns
    (template, full state, full state symbols)."""
    from .templates import LegTemplate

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
                leg_parameters[base] = tuple(to_number(v, f"leg parameter {base!r}") for v in vl)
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
                    raise r.err(f"allowed set names unknown leg {g!r} (legs: {', '.join(legs)})", gm)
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


def _read_task(r: _Reader, name, value, mark, state, parameter_symbols) -> TaskSpec:
    t = r.mapping(value, mark, f"task {name!r}")
    r.check_keys(t, TASK_KEYS, f"task {name!r}")
    path_symbols = dict(parameter_symbols)
    path_symbols[PATH_VARIABLE] = sympy.Symbol(PATH_VARIABLE, real=True)
    parts = {}
    for key in ("start", "goal", "path"):
        if t.get(key) is None:
            parts[key] = {}
            continue
        m = r.mapping(t[key], t.value_marks[key], f"{key} of task {name!r}")
        out = {}
        for coord, expr in m.items():
            r.member(coord, state, m.key_marks[coord], f"task {name!r}: {coord!r} is not a state coordinate", "state")
            syms = path_symbols if key == "path" else parameter_symbols
            out[coord] = r.expr(expr, syms, m.value_marks[coord], f"task {name!r}, {key} of {coord}")
        parts[key] = out
    if parts["path"] and parts["goal"]:
        raise r.err(f"task {name!r} has both a path and a goal; a path fixes the goal (its value at t=1)",
                    t.key_marks["goal"])
    if not parts["path"] and not parts["goal"]:
        raise r.err(f"task {name!r} needs a goal or a path", t.mark)
    segments = r.integer(t["segments"], t.value_marks["segments"], f"segments of task {name!r}", 1, 100000) \
        if "segments" in t else None
    order = None
    if "order" in t:
        order = "auto" if t["order"] == "auto" else \
            r.integer(t["order"], t.value_marks["order"], f"order of task {name!r} (or auto)", 1, MAX_ORDER)
    iterations = r.integer(t["iterations"], t.value_marks["iterations"], f"iterations of task {name!r}", 1, 1000) \
        if "iterations" in t else None
    tol = r.positive(t["tol"], t.value_marks["tol"], f"tol of task {name!r}") if "tol" in t else None
    desc = t.get("description") or ""
    return TaskSpec(name, parts["start"], parts["goal"], parts["path"], segments, order, iterations, tol,
                    str(desc))
