"""A replay of controls.csv written for the tests only: it shares no code with the planner.

The true equations come from the robot file through ``yaml.safe_load`` and a tiny evaluator of its
own (math functions on the whitelisted names), integrated with scipy at tolerances tighter than the
planner's (rtol 1e-13, atol 1e-14), so a bug in the planner's model, compilation or replay cannot
cancel out. (LSODA was tried first: at 1e-12 it is itself off by ~1e-10 on degree-3 polynomial fields.)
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


#: controls.csv's columns that are not inputs
_ROW_KEYS = ("segment", "move", "stratum", "t_start", "duration", "profile")


def _compile(node, funcs=None, number=float):
    """A closure env -> value for a whitelisted expression tree (built here, nothing executed): the
    same arithmetic as :func:`_evaluate`, without walking the tree at every call. ``funcs`` and
    ``number`` (the functions and the constants' type): math's and float, or mpmath's."""
    funcs = _FUNCS if funcs is None else funcs
    if isinstance(node, ast.Expression):
        return _compile(node.body, funcs, number)
    if isinstance(node, ast.Constant):
        value = number(float(node.value))  # the double the file's number reads as, in either case
        return lambda env: value
    if isinstance(node, ast.Name):
        name = node.id
        if name in ("pi", "E"):
            value = number(math.pi if name == "pi" else math.e)
            return lambda env: value
        return lambda env: env[name]
    if isinstance(node, ast.UnaryOp):
        inner = _compile(node.operand, funcs, number)
        return (lambda env: -inner(env)) if isinstance(node.op, ast.USub) else inner
    if isinstance(node, ast.BinOp):
        a, b = _compile(node.left, funcs, number), _compile(node.right, funcs, number)
        op = {ast.Add: lambda x, y: x + y, ast.Sub: lambda x, y: x - y, ast.Mult: lambda x, y: x * y,
              ast.Div: lambda x, y: x / y, ast.Pow: lambda x, y: x ** y}[type(node.op)]
        return lambda env: op(a(env), b(env))
    if isinstance(node, ast.Call):
        fn = funcs[node.func.id]
        args = [_compile(a, funcs, number) for a in node.args]
        return lambda env: fn(*[g(env) for g in args])
    raise ValueError(node)


def _parse(text: str):
    """A robot file's expression as a tree; ``^`` is a power, as the format allows."""
    return ast.parse(text.replace("^", "**"), mode="eval")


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


class _TemplateFields(dict):
    """{stratum: {input: f}} for a leg template, built from the stratum's name (down_all, up_A_B)."""

    def __init__(self, doc, values):
        super().__init__()
        legs = doc["legs"]
        self.names = legs["names"]
        self.coords = legs["coordinates"]
        self.leg_params = legs.get("parameters") or {}
        self.inputs = legs["inputs"]
        self.body = doc["state"]
        self.state = self.body + [f"{c}_{g}" for c in self.coords for g in self.names]
        self.values = values
        self.contact = legs["contact"]
        self._contact = _compile(_parse(str(self.contact)))

    def leg_env(self, leg, x):
        env = dict(self.values)
        env.update(zip(self.state, x))
        k = self.names.index(leg)
        env.update({c: env[f"{c}_{leg}"] for c in self.coords})
        env.update({p: _number(v[k], {}) for p, v in self.leg_params.items()})
        return env

    def __missing__(self, stratum):
        lifted = [] if stratum == "down_all" else stratum[3:].split("_")
        fields = {}
        for leg in self.names:
            for kind, forms in self.inputs.items():
                form = forms.get("air" if leg in lifted else "stance")
                if form is None:
                    continue

                rates = [(self.state.index(f"{target}_{leg}" if target in self.coords else target),
                          _compile(_parse(str(e)))) for target, e in form.items()]

                def f(x, leg=leg, rates=rates):
                    env = self.leg_env(leg, x)
                    out = np.zeros(len(self.state))
                    for k, rate in rates:
                        out[k] = rate(env)
                    return out

                fields[f"{kind}_{leg}"] = f
        self[stratum] = fields
        return fields

    def contacts(self, x):
        return {leg: self._contact(self.leg_env(leg, x)) for leg in self.names}


def contact_function(robot_text: str, params=None):
    """x -> {contact: value}, the contact expressions evaluated independently of the planner (the
    file read once: reading it for each of a plan's thousands of move starts took 16 s a plan)."""
    doc = yaml.safe_load(robot_text)
    values = _parameters(doc, params)
    if "legs" in doc:
        return _TemplateFields(doc, values).contacts
    state = doc["state"]
    rates = {c: _compile(_parse(str(e))) for c, e in (doc.get("contacts") or {}).items()}

    def contacts(x):
        env = dict(values)
        env.update(zip(state, x))
        return {c: g(env) for c, g in rates.items()}
    return contacts


def stratum_contacts(robot_text: str) -> dict:
    """{stratum name: contacts} for an explicit file; for templates derived from the name."""
    doc = yaml.safe_load(robot_text)
    if "legs" in doc:
        names = doc["legs"]["names"]

        class _D(dict):
            def __missing__(self, s):
                lifted = [] if s == "down_all" else s[3:].split("_")
                return [g for g in names if g not in lifted]
        return _D()
    return {st["name"]: st.get("contacts") or [] for st in doc["strata"]}


def true_fields(robot_text: str, params: dict | None = None):
    """{stratum: {input: f(x) -> array}} from the text of a robot file."""
    doc = yaml.safe_load(robot_text)
    values = _parameters(doc, params)
    if "legs" in doc:
        t = _TemplateFields(doc, values)
        return t.state, t
    state = doc["state"]
    out = {}
    for stratum, name, comps in _field_components(doc):
        rates = [_compile(_parse(str(c))) for c in comps]

        def f(x, rates=rates):
            env = dict(values)
            env.update(zip(state, x))
            return np.array([g(env) for g in rates])

        out.setdefault(stratum, {})[name] = f
    return state, out


def _field_components(doc):
    """(stratum, input, components in the state's order) of every field of a file of explicit strata."""
    for st in doc["strata"]:
        for name, comps in st["fields"].items():
            yield st["name"], name, ([comps.get(c, 0) for c in doc["state"]] if isinstance(comps, dict) else comps)


def replay_controls(controls_text: str, robot_text: str, x0, params=None, samples: int = 0, dense=None):
    """Final state and the state at the start of each move, replaying every row from x0. With
    ``samples`` > 0, ``dense`` (a list) receives the states at that many instants inside each move."""
    state, fields = true_fields(robot_text, params)
    rows = list(csv.DictReader(io.StringIO(controls_text)))
    x = np.array(x0, dtype=float)
    starts = []
    # a controller plays the rows at their t_start: each must begin where the one before ended (the
    # rows given may be a slice of a plan, a segment's, so the clock starts at the first)
    clock = float(rows[0]["t_start"]) if rows else 0.0
    for row in rows:
        assert abs(float(row["t_start"]) - clock) <= 1e-9 * (1.0 + clock), \
            f"row {row['move']} starts at {row['t_start']} s, not at the end of the rows before it ({clock:.12g} s)"
        clock += float(row["duration"])
        starts.append((row["stratum"], x.copy()))
        inputs = {k: float(v) for k, v in row.items()
                  if k not in _ROW_KEYS and float(v) != 0.0}
        f = fields[row["stratum"]]
        assert set(inputs) <= set(f), f"row {row['move']} drives inputs not defined on {row['stratum']}"
        T = float(row["duration"])
        smooth = row.get("profile", "constant") == "smooth"
        assert row.get("profile", "constant") in ("constant", "smooth")

        def rhs(t, y, inputs=inputs, f=f, T=T, smooth=smooth):
            shape = 1 - math.cos(2 * math.pi * t / T) if smooth else 1.0  # u(s) = a (1 - cos(2 pi s / T))
            return sum(shape * u * f[name](y) for name, u in inputs.items()) if inputs else np.zeros_like(y)

        t_eval = np.linspace(0.0, T, samples + 1) if samples else None
        sol = solve_ivp(rhs, (0.0, T), x, method="DOP853", rtol=1e-13, atol=1e-14, t_eval=t_eval)
        assert sol.success
        if samples:
            dense.extend(sol.y.T)
        x = sol.y[:, -1]
    return x, starts


def _parameters(doc, params) -> dict:
    """The file's parameters in order (numbers, or expressions of numbers and of the parameters
    before them, such as 2*pi or L/2), each given by the test taking its place."""
    params, values = dict(params or {}), {}
    for k, v in (doc.get("parameters") or {}).items():
        values[k] = params.pop(k) if k in params else _number(v, values)
    return {**values, **params}


def _number(value, env) -> float:
    return float(value) if isinstance(value, (int, float)) else _evaluate(_parse(str(value)), env)


def requested_problem(robot_text: str, params=None, task=None, start=None, goal=None, path=None):
    """(state names, start, goal) that a test asked for: its own start/goal/path (dicts of numbers or
    expressions) over a task of the robot file and its start:, by the rules of the README (coordinates
    not named keep their start value; a path fixes start and goal), evaluated here, never read from a
    planner's output."""
    doc = yaml.safe_load(robot_text)
    values = _parameters(doc, params)
    state = _TemplateFields(doc, values).state if "legs" in doc else list(doc["state"])
    spec = (doc.get("tasks") or {})[task] if task else {}
    start_v = {**(doc.get("start") or {}), **(spec.get("start") or {}), **(start or {})}  # file, task, test
    goal_v, path_v = (goal or {}, path or {}) if (goal or path) else (spec.get("goal") or {}, spec.get("path") or {})
    x0 = np.zeros(len(state))
    for k, v in start_v.items():
        x0[state.index(k)] = _number(v, values)
    x1 = x0.copy()
    for k, v in path_v.items():
        x0[state.index(k)] = _number(v, {**values, "t": 0.0})
        x1[state.index(k)] = _number(v, {**values, "t": 1.0})
    for k, v in goal_v.items():
        x1[state.index(k)] = _number(v, values)
    assert goal_v or path_v, "the test must say what it asked for"
    return state, x0, x1


def replay_pieces(robot_text: str, x0, pieces, params=None, rtol=1e-13):
    """Controls of other planners: pieces (stratum, duration, u0, u1), the inputs {name: value}
    varying linearly from u0 to u1 over the piece. Returns (final state, the largest |contact| of a
    piece's stratum when it begins). ``rtol``: DOP853's (atol a tenth of it)."""
    _, fields = true_fields(robot_text, params)
    owned = stratum_contacts(robot_text)
    contacts = contact_function(robot_text, params)
    x = np.array(x0, dtype=float)
    worst = 0.0
    for stratum, duration, u0, u1 in pieces:
        if owned[stratum]:
            values = contacts(x)
            worst = max(worst, max(abs(values[c]) for c in owned[stratum]))
        if duration <= 0:
            continue
        f = fields[stratum]
        names = [k for k in set(u0) | set(u1) if u0.get(k, 0.0) or u1.get(k, 0.0)]

        def rhs(t, y, f=f, names=names, u0=u0, u1=u1, T=duration):
            out = np.zeros_like(y)
            for k in names:
                a = u0.get(k, 0.0)
                out += (a + (u1.get(k, 0.0) - a) * t / T) * f[k](y)
            return out

        sol = solve_ivp(rhs, (0.0, duration), x, method="DOP853", rtol=rtol, atol=rtol / 10)
        x = sol.y[:, -1] if sol.success else np.full_like(x, np.nan)
    return x, worst


def precise_pieces(robot_text: str, x0, pieces, params=None, digits: int = 30):
    """The final state of :func:`replay_pieces`'s pieces, integrated in ``digits`` decimal digits
    (mpmath) by Gragg's midpoint rule and Richardson extrapolation (Bulirsch-Stoer), each piece
    split until three successive extrapolations agree to 10^-(digits - 6) relative: a reference
    that resolves what DOP853 in doubles cannot (its rtol stops at 2.2e-14, and its error on a
    plan of thousands of moves adds up past 1e-12). The file's numbers and parameters are the
    doubles the planner reads, so only the integration differs. Files of explicit strata only."""
    def legs(mp, mpmath):
        for stratum, duration, u0, u1 in pieces:
            T = mp(float(duration))
            inputs = []
            for k in sorted(set(u0) | set(u1)):  # one order of the sum, run to run
                a, b = mp(float(u0.get(k, 0.0))), mp(float(u1.get(k, 0.0)))
                if a or b:
                    inputs.append((k, lambda t, a=a, b=b, T=T: a + (b - a) * t / T))
            yield stratum, T, inputs
    return _precise(robot_text, x0, legs, params, digits)


def precise_controls(controls_text: str, robot_text: str, x0, params=None, digits: int = 30):
    """The final state of controls.csv's rows by the integrator of :func:`precise_pieces`, a row of
    the ``smooth`` profile driving u(s) = a (1 - cos(2 pi s / T)) as :func:`replay_controls` does."""
    rows = list(csv.DictReader(io.StringIO(controls_text)))

    def legs(mp, mpmath):
        for row in rows:
            T = mp(float(row["duration"]))
            smooth = row.get("profile", "constant") == "smooth"
            inputs = []
            for k, v in row.items():
                if k in _ROW_KEYS or float(v) == 0.0:
                    continue
                a = mp(float(v))
                inputs.append((k, (lambda t, a=a, T=T: a * (1 - mpmath.cos(2 * mpmath.pi * t / T))) if smooth
                               else (lambda t, a=a: a)))
            yield row["stratum"], T, inputs
    return _precise(robot_text, x0, legs, params, digits)


def precise_reads(robot_text: str) -> bool:
    """Whether :func:`precise_pieces` and :func:`precise_controls` read the file: explicit strata,
    not a leg template."""
    return "legs" not in yaml.safe_load(robot_text)


def _precise(robot_text, x0, legs, params, digits):
    """Integrates legs(mp, mpmath) -> (stratum, duration, [(input, u(t))]) in turn from x0."""
    import mpmath

    if not precise_reads(robot_text):
        raise ValueError("the precise replay reads files of explicit strata, not leg templates")
    doc = yaml.safe_load(robot_text)
    with mpmath.workdps(digits):
        mp = mpmath.mpf
        funcs = {k: abs if k == "Abs" else getattr(mpmath, k) for k in _FUNCS}  # mpmath's, of the same names
        values = {k: mp(v) for k, v in _parameters(doc, params).items()}
        state = doc["state"]
        fields = {(stratum, name): [_compile(_parse(str(c)), funcs, mp) for c in comps]
                  for stratum, name, comps in _field_components(doc)}
        tol = mpmath.mpf(10) ** (6 - digits)
        x = [mp(float(v)) for v in x0]
        for stratum, T, inputs in legs(mp, mpmath):
            if T <= 0:
                continue
            terms = [(fields[stratum, k], u) for k, u in inputs]

            def rate(t, y, terms=terms):
                env = dict(values)
                env.update(zip(state, y))
                out = [mp(0)] * len(y)
                for rates, u in terms:
                    ut = u(t)
                    out = [o + ut * g(env) for o, g in zip(out, rates)]
                return out

            x = _extrapolated(rate, mp(0), T, x, tol, 0)
    return np.array([float(v) for v in x])


def _extrapolated(rate, t0, h, y, tol, depth):
    """y at t0 + h: Gragg's midpoint rule on 2, 4, 6, ... steps, extrapolated to step 0 (Aitken-
    Neville in h^2) until the last three extrapolations agree to ``tol``; halved when 16 rows do
    not."""
    table = []
    for j in range(1, 17):
        n = 2 * j
        k = h / n
        z0, z1 = list(y), [a + k * r for a, r in zip(y, rate(t0, y))]
        for i in range(1, n):
            z0, z1 = z1, [a + 2 * k * r for a, r in zip(z0, rate(t0 + i * k, z1))]
        row = [[(a + b + k * r) / 2 for a, b, r in zip(z0, z1, rate(t0 + h, z1))]]
        if table:
            for m in range(len(table[-1])):  # (n_j / n_(j-m-1))^2 - 1 = (j^2 - i^2) / i^2, i = j - m - 1
                i2 = (j - m - 1) ** 2
                row.append([a + (a - b) * i2 / (j * j - i2) for a, b in zip(row[m], table[-1][m])])
        table.append(row)
        if j >= 4:  # the last three extrapolations agree (two could by chance, on steps too long)
            best = [r[-1] for r in table[-3:]]
            size = max(abs(v) for v in best[-1]) + 1
            if all(max(abs(a - b) for a, b in zip(best[-1], e)) <= tol * size for e in best[:2]):
                return best[-1]
    if depth >= 20:
        raise ArithmeticError("the precise replay does not converge on a piece")
    mid = _extrapolated(rate, t0, h / 2, y, tol, depth + 1)
    return _extrapolated(rate, t0 + h / 2, h / 2, mid, tol, depth + 1)
