"""A replay of controls.csv written for the tests only: it shares no code with the planner.

The true equations come from the robot file through ``yaml.safe_load`` and a tiny evaluator of its
own (numpy functions on the whitelisted names), integrated with scipy's LSODA, not the planner's
DOP853, so a bug in the planner's model, compilation or replay cannot cancel out.
"""
from __future__ import annotations

import ast
import csv
import io
import math

import numpy as np
import yaml
from scipy.integrate import solve_ivp

_FUNCS = {"sin": math.sin, "cos": math.cos, "tan": math.tan, "asin": math.asin, "acos": math.acos,
          "atan": math.atan, "atan2": math.atan2, "sinh": math.sinh, "cosh": math.cosh, "tanh": math.tanh,
          "exp": math.exp, "log": math.log, "sqrt": math.sqrt, "Abs": abs,
          "sign": lambda v: float(np.sign(v))}


def _evaluate(node, env):
    if isinstance(node, ast.Expression):
        return _evaluate(node.body, env)
    if isinstance(node, ast.Constant):
        return float(node.value)
    if isinstance(node, ast.Name):
        return {"pi": math.pi, "E": math.e, **env}[node.id]
    if isinstance(node, ast.UnaryOp):
        v = _evaluate(node.operand, env)
        return -v if isinstance(node.op, ast.USub) else v
    if isinstance(node, ast.BinOp):
        a, b = _evaluate(node.left, env), _evaluate(node.right, env)
        return {ast.Add: lambda: a + b, ast.Sub: lambda: a - b, ast.Mult: lambda: a * b,
                ast.Div: lambda: a / b, ast.Pow: lambda: a ** b}[type(node.op)]()
    if isinstance(node, ast.Call):
        return _FUNCS[node.func.id](*[_evaluate(a, env) for a in node.args])
    raise ValueError(node)


def true_fields(robot_text: str, params: dict | None = None):
    """{stratum: {input: f(x) -> array}} from the text of a robot file."""
    doc = yaml.safe_load(robot_text)
    state = doc["state"]
    values = {**(doc.get("parameters") or {}), **(params or {})}
    out = {}
    for st in doc["strata"]:
        fields = {}
        for name, comps in st["fields"].items():
            if isinstance(comps, dict):
                comps = [comps.get(s, 0) for s in state]
            trees = [ast.parse(str(c), mode="eval") for c in comps]

            def f(x, trees=trees):
                env = dict(values)
                env.update(zip(state, x))
                return np.array([_evaluate(t, env) for t in trees])

            fields[name] = f
        out[st["name"]] = fields
    return state, out


def replay_controls(controls_text: str, robot_text: str, x0, params=None):
    """Final state and the state at the start of each move, replaying every row from x0."""
    state, fields = true_fields(robot_text, params)
    rows = list(csv.DictReader(io.StringIO(controls_text)))
    x = np.array(x0, dtype=float)
    starts = []
    for row in rows:
        starts.append((row["stratum"], x.copy()))
        inputs = {k: float(v) for k, v in row.items()
                  if k not in ("segment", "move", "stratum", "t_start", "duration") and float(v) != 0.0}
        f = fields[row["stratum"]]
        assert set(inputs) <= set(f), f"row {row['move']} drives inputs not defined on {row['stratum']}"

        def rhs(_t, y, inputs=inputs, f=f):
            return sum(u * f[name](y) for name, u in inputs.items()) if inputs else np.zeros_like(y)

        sol = solve_ivp(rhs, (0.0, float(row["duration"])), x, method="LSODA", rtol=1e-12, atol=1e-13)
        assert sol.success
        x = sol.y[:, -1]
    return x, starts
