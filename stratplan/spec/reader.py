"""Robot files: read and validate the YAML format (README, "Robot file format").

:func:`load_spec` is the entry point. The top-level keys are read here; each larger section has its
module (:mod:`.strata`, :mod:`.legs`, :mod:`.tasks`, :mod:`.drawing`). The spec knows names and
expressions, nothing of brackets or planning.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
import sympy

from ..errors import SpecError
from .drawing import read_drawing
from .expressions import excerpt, number_problem, parameter_value
from ..files import read_text_file
from .legs import read_legs
from .limits import read_limits
from .strata import read_strata
from .tasks import read_task, read_values
from .validate import MAX_ORDER, PATH_VARIABLE, RESERVED_COLUMNS, Validator, kind
from .yaml_nodes import LocatedMap, load_located

__all__ = ["RobotSpec", "load_spec", "parse_spec", "TOP_KEYS"]

TOP_KEYS = {"name": True, "description": False, "parameters": False, "state": True,
            "contacts": False, "order": False, "strata": False, "legs": False, "inputs": False,
            "drawing": False, "limits": False, "input_limits": False, "move_duration": False, "start": False,
            "tasks": False}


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
    #: name -> expression over parameters listed before it (``half: L/2``), for the parameters
    #: that use others: recomputed when an override changes those (``--param L=2``)
    parameter_rules: dict = field(default_factory=dict)
    template: object = None  # a LegTemplate when the file describes legs instead of strata
    drawing: dict = field(default_factory=dict)  # contact -> (x expr, y expr) for the animation
    digest: str = ""  # sha256 of the file's text (names the symbolic cache)
    limits: dict = field(default_factory=dict)  # state name -> (low, high) expressions or None
    input_limits: dict = field(default_factory=dict)  # input name -> the largest |u|
    move_duration: float = 1.0  # the shortest duration of a move, seconds
    order_given: bool = True  # the file sets order: (at the top or for a stratum); else 2 is a default
    start: dict = field(default_factory=dict)  # state name -> expression over parameters: the nominal start

    @property
    def symbols(self) -> dict:
        out = dict(self.parameter_symbols)
        out.update(zip(self.state, self.state_symbols))
        return out


def load_spec(path) -> RobotSpec:
    """Read and validate a robot file."""
    return parse_spec(read_text_file(path, "robot file"), str(path))


def parse_spec(text: str, source: str = "<robot>") -> RobotSpec:
    """Validate robot-file text (see :func:`load_spec`)."""
    r = Validator(source)
    doc = load_located(text, source)
    if not isinstance(doc, LocatedMap):
        raise r.err(f"a robot file must be a mapping with name, state and strata, got {kind(doc)}",
                    getattr(doc, "mark", (1, 1)))
    r.check_keys(doc, TOP_KEYS, "the robot file")
    vm = doc.value_marks
    name, description = _read_name(r, doc)
    parameters, parameter_symbols, parameter_rules = _read_parameters(r, doc)
    state = _read_state(r, doc, parameters)
    state_symbols = tuple(sympy.Symbol(s, real=True) for s in state)
    symbols = dict(parameter_symbols)
    symbols.update(zip(state, state_symbols))
    contacts = _read_contacts(r, doc, symbols, state_symbols)
    order = r.integer(doc["order"], vm["order"], "order", 1, MAX_ORDER) if "order" in doc else 2

    if ("strata" in doc) == ("legs" in doc):
        raise r.err("give either 'strata' (every stratum listed) or 'legs' (a leg template), not "
                    + ("both" if "strata" in doc else "neither"), doc.mark)
    strata, template = [], None
    if "legs" in doc:
        if contacts:
            raise r.err("with a leg template the contacts are the legs; remove 'contacts'", vm["contacts"])
        template, state, state_symbols = read_legs(r, doc["legs"], vm["legs"], state, parameters,
                                                   parameter_symbols, contacts, order)
        inputs = [f"{kind_}_{leg}" for leg in template.legs for kind_ in template.inputs]
    else:
        strata, inputs = read_strata(r, doc["strata"], vm["strata"], state, symbols, contacts)
    inputs = _read_input_order(r, doc, inputs)
    _check_names_apart(r, doc, state, parameters, contacts, [st.name for st in strata], inputs)
    drawing = read_drawing(r, doc, symbols if template is None else None, contacts, template)
    limits = read_limits(r, doc, state, parameter_symbols)
    input_limits = _read_input_limits(r, doc, inputs)
    move_duration = r.positive(doc["move_duration"], vm["move_duration"], "move_duration") \
        if doc.get("move_duration") is not None else 1.0

    start = read_values(r, doc.get("start"), vm.get("start"), state, parameter_symbols, "the robot file", "start",
                        prefix="start:")
    tasks = {}
    if doc.get("tasks") is not None:
        tmap = r.mapping(doc["tasks"], vm["tasks"], "tasks")
        for tname, tval in tmap.items():
            tname = r.name(tname, tmap.key_marks[tname], "task name")
            tasks[tname] = read_task(r, tname, tval, tmap.value_marks[tname], state, parameter_symbols)

    return RobotSpec(source, name, description, parameters, tuple(state), contacts, order, strata,
                     tasks, tuple(inputs), tuple(state_symbols), parameter_symbols, parameter_rules, template,
                     drawing, hashlib.sha256(text.encode("utf-8")).hexdigest(), limits, input_limits, move_duration,
                     "order" in doc or any(st.order is not None for st in strata), start)


def _read_name(r: Validator, doc) -> tuple[str, str]:
    vm = doc.value_marks
    name = doc["name"]
    if not isinstance(name, str) or not name.strip():
        raise r.err("name must be a non-empty string", vm["name"])
    if not all(c.isalnum() or c in "-_." for c in name) or name.startswith("."):
        raise r.err("name may use letters, digits, '-', '_' and '.' (it names the output folder)", vm["name"])
    description = doc.get("description") or ""
    if not isinstance(description, str):
        raise r.err("description must be text", vm["description"])
    return name, description


def _read_parameters(r: Validator, doc) -> tuple[dict, dict, dict]:
    """(values, symbols, rules): a parameter is a number, a constant expression (``2*pi``), or an
    expression over the parameters listed before it (``half: L/2``, a rule)."""
    parameters, parameter_symbols, rules = {}, {}, {}
    if doc.get("parameters") is None:
        return parameters, parameter_symbols, rules
    params = r.mapping(doc["parameters"], doc.value_marks["parameters"], "parameters")
    for key, value in params.items():
        pname = r.name(key, params.key_marks[key], "parameter name")
        if pname == PATH_VARIABLE:
            raise r.err(f"parameter name {PATH_VARIABLE!r} is reserved for the path variable",
                        params.key_marks[key])
        try:
            parameters[pname], rule = _parameter(value, pname, parameters, parameter_symbols)
        except SpecError as exc:
            raise r.err(exc.message, params.value_marks[key]) from None
        if rule is not None:
            rules[pname] = rule
        parameter_symbols[pname] = sympy.Symbol(pname, real=True)
    return parameters, parameter_symbols, rules


def _parameter(value, pname, earlier: dict, symbols: dict):
    """(value, rule) of one parameter: the rule (an expression over ``earlier`` parameters) or None."""
    what = f"parameter {pname!r}"
    e = parameter_value(value, what, symbols)
    if e.free_symbols:
        return rule_value(e, earlier, symbols, what), e
    return e, None


def rule_value(rule, values: dict, symbols: dict, what: str):
    """A parameter's rule at these parameter values: an exact real number, else SpecError."""
    value = rule.xreplace({symbols[k]: v for k, v in values.items()})
    problem = number_problem(value) if value.is_number else "does not reduce to a number"
    if problem is not None:
        shown = ", ".join(f"{k} = {float(v):g}" for k, v in values.items() if symbols.get(k) in rule.free_symbols)
        raise SpecError(f"{what} = {excerpt(str(rule))} {problem} with {shown}")
    return value


def _read_state(r: Validator, doc, parameters) -> list:
    states = r.sequence(doc["state"], doc.value_marks["state"], "state")
    if not states:
        raise r.err("state must list at least one coordinate", doc.value_marks["state"])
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
    return state


def _read_contacts(r: Validator, doc, symbols, state_symbols) -> dict:
    contacts = {}
    if doc.get("contacts") is None:
        return contacts
    cmap = r.mapping(doc["contacts"], doc.value_marks["contacts"], "contacts")
    for key, value in cmap.items():
        cname = r.name(key, cmap.key_marks[key], "contact name")
        contacts[cname] = r.expr(value, symbols, cmap.value_marks[key], f"contact {cname!r}")
        if not any(contacts[cname].has(s) for s in state_symbols):
            raise r.err(f"contact {cname!r} does not depend on the state; give the expression "
                        "that is 0 while the contact touches", cmap.value_marks[key])
    return contacts


def _check_names_apart(r: Validator, doc, state, parameters, contacts, strata, inputs):
    """State coordinates, parameters, contacts, strata and inputs are told apart by name (and none
    is an output column of controls.csv), or the files and messages would be ambiguous."""
    seen = {name: "an output column" for name in RESERVED_COLUMNS}
    where = {"state coordinate": "state", "parameter": "parameters", "contact": "contacts",
             "stratum": "strata", "input": "legs" if "legs" in doc else "strata"}
    for what, names in (("state coordinate", state), ("parameter", parameters), ("contact", contacts),
                        ("stratum", strata), ("input", inputs)):
        for name in names:
            if name in seen and not (what == "state coordinate" and seen[name] == "an output column"):
                raise r.err(f"the {what} name {name!r} is also {seen[name]}; rename one of them",
                            doc.value_marks.get(where[what], doc.mark))
            seen.setdefault(name, f"a {what}")


def _read_input_limits(r: Validator, doc, inputs) -> dict:
    """``input_limits: {u1: 0.5}``: the largest |u| an input may take; moves are stretched in time to
    respect it."""
    if doc.get("input_limits") is None:
        return {}
    m = r.mapping(doc["input_limits"], doc.value_marks["input_limits"], "input_limits")
    out = {}
    for name, value in m.items():
        r.member(name, inputs, m.key_marks[name], f"input_limits names {name!r}, which is not an input", "inputs")
        out[name] = r.positive(value, m.value_marks[name], f"the input limit of {name}")
    return out


def _read_input_order(r: Validator, doc, inputs) -> list:
    """The optional ``inputs:`` list fixes the order of the inputs (the controls.csv columns)."""
    if doc.get("inputs") is None:
        return inputs
    il = r.sequence(doc["inputs"], doc.value_marks["inputs"], "inputs")
    if sorted(map(str, il)) != sorted(inputs) or len(set(map(str, il))) != len(il):
        raise r.err(f"inputs must list each input of the strata once ({', '.join(inputs)})",
                    doc.value_marks["inputs"])
    return [str(i) for i in il]
