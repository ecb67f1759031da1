"""``stratplan expand``: the explicit robot file (every stratum listed) equivalent to a leg template."""
from __future__ import annotations

import yaml

from .expressions import to_number
from .reader import RobotSpec
from .templates import stratum_name

__all__ = ["expand_spec"]


def _value(e):
    """A YAML value our expression parser reads back to the same sympy object."""
    if isinstance(e, (int, float)):
        return e
    if e.is_Integer:
        return int(e)
    return str(e)


def _parameter(spec: RobotSpec, name: str):
    """A parameter as the file can give it and read back the same: its rule (``half: L/2``, so it
    still follows ``--param L=...``), a number when its decimal is exact (0.1), else the exact text
    (``1/3``, ``2*pi``: a float would change the symbolic model)."""
    if name in spec.parameter_rules:
        return str(spec.parameter_rules[name])
    v = spec.parameters[name]
    if v.is_Integer:
        return int(v)
    if v.is_Rational and to_number(float(v)) == v:
        return float(v)
    return str(v)


def _field(spec_state, comps):
    return {name: _value(c) for name, c in zip(spec_state, comps) if c != 0} or {spec_state[0]: 0}


def expand_spec(spec: RobotSpec) -> str:
    """YAML text of the robot in the explicit format: parameters, state, contacts, every stratum
    (most contacts first, as the template orders them), and the same tasks."""
    doc = {"name": spec.name}
    if spec.description:
        doc["description"] = spec.description
    if spec.parameters:
        doc["parameters"] = {k: _parameter(spec, k) for k in spec.parameters}
    doc["state"] = list(spec.state)
    if spec.contacts:
        doc["contacts"] = {k: _value(v) for k, v in spec.contacts.items()}
    doc["order"] = spec.order
    if spec.limits:
        doc["limits"] = {k: [None if b is None else _value(b) for b in v] for k, v in spec.limits.items()}
    if spec.input_limits:
        doc["input_limits"] = {k: _value(v) for k, v in spec.input_limits.items()}
    if spec.move_duration != 1.0:
        doc["move_duration"] = spec.move_duration
    if spec.drawing:
        doc["drawing"] = {"feet": {k: [_value(e) for e in xy] for k, xy in spec.drawing.items()}}
    doc["inputs"] = list(spec.inputs)
    strata = []
    if spec.template is not None:
        t = spec.template
        for down in t.all_sets():
            strata.append({"name": stratum_name(t.legs, down), "contacts": [g for g in t.legs if g in down],
                           "fields": {i: _field(spec.state, f) for i, f in t.stratum_fields(down).items()}})
    else:
        for st in spec.strata:
            entry = {"name": st.name, "contacts": list(st.contacts)}
            if st.order is not None:
                entry["order"] = st.order
            entry["fields"] = {i: _field(spec.state, f) for i, f in st.fields.items()}
            strata.append(entry)
    doc["strata"] = strata
    if spec.tasks:
        tasks = {}
        for name, task in spec.tasks.items():
            entry = {}
            if task.description:
                entry["description"] = task.description
            for key in ("start", "goal", "path"):
                values = getattr(task, key)
                if values:
                    entry[key] = {k: _value(v) for k, v in values.items()}
            for key in ("segments", "fixed_segments", "order", "iterations", "tol", "tube", "profile"):
                if getattr(task, key) is not None:
                    entry[key] = getattr(task, key)
            tasks[name] = entry
        doc["tasks"] = tasks
    header = f"# expanded by stratplan from {spec.source}: every stratum listed explicitly\n"
    return header + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=100)
