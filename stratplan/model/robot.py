"""The robot model: strata with their control vector fields (paper Eq. 8), parameters substituted.

Symbolic work happens here once per robot; numeric functions are compiled (:mod:`.compile`) for the
planner and the replay. Only sympy objects built by :mod:`stratplan.spec.expressions` reach ``lambdify``.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import sympy

from ..errors import SpecError, UsageError
from ..lie.brackets import jacobian
from ..spec.expressions import excerpt, number_problem, parameter_value
from .cache import SymbolicCache
from .compile import compile_rows, compile_vector
from .flows import FieldFlow, flow_structure
from ..spec import RobotSpec, load_spec
from ..spec.reader import rule_value

__all__ = ["Stratum", "Robot", "load_robot", "build_robot", "CONTACT_TOL"]

#: a contact touches when its expression is within this of 0
CONTACT_TOL = 1e-9
@dataclass
class Stratum:
    """One stratum S_I: where exactly the contacts in ``contacts`` touch.

    ``fields[i]`` is the control vector field g_{S_I, i} of input ``inputs[i]`` (an n x 1 Matrix).
    """

    name: str
    index: int
    contacts: tuple[str, ...]
    inputs: tuple[str, ...]
    fields: list
    order: int
    _matrix_fn: object = field(default=None, repr=False)
    _field_fns: list = field(default_factory=list, repr=False)
    flows: list = field(default_factory=list, repr=False)  # flows[i]: a FieldFlow (stratplan.model.flows) or None

    @property
    def m(self) -> int:
        return len(self.inputs)

    def field_matrix(self, x) -> np.ndarray:
        """n x m matrix whose columns are the stratum's fields at x."""
        return self._matrix_fn(x)

    def field_vector(self, i: int, x) -> np.ndarray:
        """The field of input number i at x."""
        return self._field_fns[i](x).ravel()

    def field_values(self, i: int, X) -> np.ndarray:
        """The field of input number i at the rows of X, shape (len(X), n)."""
        return self._field_fns[i].many(X).reshape(len(X), -1)

    def combined_flow(self, u):
        """The flow of x' = G(x) u (several inputs at once, a polished row) when the sum of the
        fields is a cascade (:mod:`.flows`), as a :class:`FieldFlow` to run with input 1; else None
        (the replay integrates adaptively)."""
        if "_combined" not in self.__dict__:
            # the dependencies of a generic combination: weights no two fields can cancel
            weights = [sympy.Rational(1, 2 ** k + 1) for k in range(self.m)]
            g = sum((w * f for w, f in zip(weights, self.fields)), sympy.zeros(len(self.fields[0]), 1))
            structure = flow_structure(g, self._symbols)
            self._combined = structure if structure is not None and structure.is_cascade else None
        if self._combined is None:
            return None
        u = np.asarray(u, dtype=float)
        many = self._matrix_fn.many
        return FieldFlow(self._combined, lambda X: np.einsum("kij,j->ki", many(X), u), None)


class Robot:
    """A robot model: state, contacts, strata and tasks, with parameters substituted."""

    def __init__(self, spec: RobotSpec, parameters: dict, cache: SymbolicCache | None = None):
        self.spec = spec
        #: memo of the symbolic work (:mod:`stratplan.model.cache`); ``save_cache()`` writes it to disk
        self.cache = cache if cache is not None else SymbolicCache()
        self.source = spec.source
        self.name = spec.name
        self.description = spec.description
        self.state = spec.state
        self.n = len(spec.state)
        self.x = spec.state_symbols
        self.parameters = dict(parameters)
        subs = {spec.parameter_symbols[k]: v for k, v in self.parameters.items()}
        self.subs = subs
        self.contacts = {c: e.subs(subs) for c, e in spec.contacts.items()}
        for c, e in self.contacts.items():
            self._check_defined(e, f"contact {c!r}")
        self.inputs = spec.inputs
        self.order = spec.order
        self.tasks = spec.tasks
        self.template = spec.template
        self._built: dict = {}  # frozenset of contacts -> Stratum
        if self.template is None:
            for i, st in enumerate(spec.strata):
                self._build(st, i)
        names = list(self.contacts)
        self._contact_fn = compile_vector([self.contacts[c] for c in names], self.x) if names else None
        self._contact_names = names
        self.limits = {k: tuple(self._bound(k, b, side) for b, side in zip(v, (-np.inf, np.inf)))
                       for k, v in spec.limits.items()}
        if self.template is None:
            for st in self._built.values():
                self._check_fields_keep_contacts(st)

    # ---- strata, built when first needed ---------------------------------------------------------
    def _build(self, st, index):
        if not st.fields:
            raise SpecError(f"stratum {st.name!r} has no fields (no input acts there); give its legs a "
                            "stance or air field, or disallow it", self.source, *st.mark)
        subs = self.subs
        fields = [sympy.Matrix([c.xreplace(subs) for c in comps]) for comps in st.fields.values()]
        for (name, comps), g in zip(st.fields.items(), fields):
            for coordinate, original, component in zip(self.state, comps, g):
                self._check_defined(component, f"field {name!r} of stratum {st.name!r}, component {coordinate}",
                                    st.mark, original)
        stratum = Stratum(st.name, index, tuple(st.contacts), tuple(st.fields), fields,
                          st.order if st.order is not None else self.spec.order)
        stratum._matrix_fn = compile_vector(sympy.Matrix.hstack(*fields), self.x)
        stratum._field_fns = [compile_vector(g, self.x) for g in fields]
        stratum.flows = [self._field_flow(g, fn) for g, fn in zip(fields, stratum._field_fns)]
        stratum._spec_mark = st.mark
        stratum._symbols = self.x
        stratum._field_marks = st.field_marks or {}
        self._built[frozenset(st.contacts)] = stratum
        return stratum

    def _field_flow(self, g, fn):
        """How the field's flow is computed (:mod:`.flows`): its levels, and for each block the
        derivatives of its rates by its own coordinates; None to integrate adaptively."""
        structure = flow_structure(g, self.x)
        if structure is None:
            return None
        rates, jacobians = [], []
        for block in structure.blocks:
            rows = sympy.Matrix([g[i] for i in block])
            used = tuple(i for i in range(self.n) if rows.has(self.x[i]))
            rates.append((used, compile_rows(list(rows), [self.x[i] for i in used])))
            entries = list(jacobian(list(rows), [self.x[i] for i in block]))  # row by row
            jacobians.append(compile_rows(entries, [self.x[i] for i in used]))
        return FieldFlow(structure, fn.many, fn.rows, rates, jacobians)

    def _template_stratum(self, down):
        from ..spec import StratumSpec
        from ..spec.templates import stratum_name

        down = frozenset(down)
        if down not in self._built:
            t = self.template
            spec = StratumSpec(stratum_name(t.legs, down), tuple(g for g in t.legs if g in down),
                               t.stratum_fields(down), None, t.mark)
            self._check_fields_keep_contacts(self._build(spec, t.sort_key(down)))
        return self._built[down]

    @property
    def strata(self) -> list:
        """Every stratum (for a leg template: every allowed one, built now)."""
        if self.template is not None:
            for down in self.template.all_sets():
                self._template_stratum(down)
        return sorted(self._built.values(), key=lambda s: s.index)

    def stratum_count(self) -> int:
        return len(self._built) if self.template is None else self.template.count()

    def stratum(self, name: str) -> Stratum:
        for s in self._built.values():
            if s.name == name:
                return s
        if self.template is not None:
            for s in self.strata:
                if s.name == name:
                    return s
        names = ", ".join(s.name for s in self._built.values())
        raise UsageError(f"unknown stratum {name!r} (strata: {names})")

    def lowest_containing(self, touching) -> Stratum | None:
        """The stratum with the most contacts down among those whose contacts include ``touching``."""
        touching = frozenset(touching)
        if self.template is not None:
            down = self.template.lowest_containing(touching)
            return None if down is None else self._template_stratum(down)
        below = [s for s in self._built.values() if set(s.contacts) >= touching]
        return max(below, key=lambda s: (len(s.contacts), -s.index)) if below else None

    def strata_within(self, touching, max_lifted: int | None = None) -> list:
        """The strata whose contacts all touch (are in ``touching``), most contacts first."""
        touching = frozenset(touching)
        if self.template is not None:
            found = [self._template_stratum(d) for d in self.template.subsets(touching, max_lifted)]
        else:
            found = [s for s in self._built.values() if set(s.contacts) <= touching and
                     (max_lifted is None or len(touching) - len(s.contacts) <= max_lifted)]
        return sorted(found, key=lambda s: (-len(s.contacts), s.index))

    # ---- contacts ------------------------------------------------------------------------------

    def _check_defined(self, expr, what, mark=(None, None), original=None):
        """With the parameters substituted, an expression must stay defined and real, its numbers at
        most 1e300 in size (``1/l`` with ``l: 0`` is not)."""
        problem = number_problem(expr) if expr.is_number else None
        if problem is None and expr.has(sympy.zoo, sympy.nan, sympy.oo, -sympy.oo, sympy.I):
            problem = "is undefined or not real"
        if problem is None:
            problem = next((number_problem(a) for a in expr.atoms(sympy.Number) if number_problem(a)), None)
        if problem is not None:
            values = ", ".join(f"{k} = {float(v):g}" for k, v in self.parameters.items()) or "no parameters"
            raise SpecError(f"{what}: {excerpt(str(original if original is not None else expr))} {problem} with "
                            f"{values}; change the parameters or the expression", self.source, *mark)

    # ---- limits -----------------------------------------------------------------------------
    def _bound(self, name, expr, open_side):
        if expr is None:
            return float(open_side)
        value = complex(expr.xreplace(self.subs).evalf()) if expr.free_symbols <= set(self.subs) else None
        if value is None or value.imag or not np.isfinite(value.real):
            raise SpecError(f"the limit of {name} ({expr}) is not a finite real number with these parameters",
                            self.source)
        return value.real

    def with_limits(self, limits: dict) -> dict:
        """The robot file's limits updated by ``{state name: (low, high)}`` (numbers; None or inf for
        an open side); checked: known names, low < high."""
        out = dict(self.limits)
        for name, bounds in mapping(limits, "--limit", "{coordinate: (low, high)}").items():
            if name not in self.state:
                raise UsageError(f"--limit names {name!r}, which is not a state coordinate of {self.name} "
                                 f"(state: {', '.join(self.state)})")
            try:
                lo, hi = bounds
                lo = -np.inf if lo is None else float(lo)
                hi = np.inf if hi is None else float(hi)
            except (TypeError, ValueError):
                raise UsageError(f"--limit {name}: give (low, high), two numbers (None for an open side), not "
                                 f"{bounds!r:.60}") from None
            if np.isnan(lo) or np.isnan(hi) or not lo < hi:
                raise UsageError(f"--limit {name}: the low bound {lo:g} must be below the high bound {hi:g}")
            out[name] = (lo, hi)
        return out

    def limit_violation(self, X, limits: dict | None = None, tol: float = 1e-9, contacts: bool = True):
        """The first violation among the rows of X (states): a coordinate outside its limits or (with
        ``contacts``) a contact below the ground (negative), as (row, what, value, bound); None when
        all hold."""
        X = np.atleast_2d(np.asarray(X, float))
        limits = self.limits if limits is None else limits
        for name, (lo, hi) in limits.items():
            col = X[:, self.state.index(name)]
            bad = np.flatnonzero((col < lo - tol) | (col > hi + tol) | np.isnan(col))
            if len(bad):
                k = int(bad[0])
                return k, name, float(col[k]), lo if col[k] < lo else hi
        if contacts and self._contact_fn is not None:
            C = self._contact_fn.many(X).reshape(len(X), -1)
            bad = np.argwhere(C < -CONTACT_TOL)
            if len(bad):
                k, c = map(int, bad[0])
                return k, f"contact {self._contact_names[c]}", float(C[k, c]), 0.0
        return None

    def as_named(self, values, what: str = "the state"):
        """{coordinate: value} as given (or None), or from one value per state coordinate (a list, a
        tuple, an array: ``start=np.zeros(robot.n)`` from a notebook), its length checked."""
        if values is None or isinstance(values, Mapping):
            return None if values is None else dict(values)
        if isinstance(values, (str, bytes)) or not hasattr(values, "__len__"):
            raise UsageError(f"{what}: give {{coordinate: value}} or one value per state coordinate "
                             f"({', '.join(self.state)}), not {type(values).__name__}")
        values = list(np.ravel(np.asarray(values, dtype=object)))
        if len(values) != self.n:
            raise UsageError(f"{what}: {len(values)} values for the {self.n} state coordinates ({', '.join(self.state)})")
        return dict(zip(self.state, values))

    def discontinuous_fields(self, strata) -> list:
        """``stratum.input`` of each field of these strata that uses sign(), which jumps where its
        argument is 0: there the flow is not unique and a replay goes where round-off sends it.
        Asked once per set of strata (a symbolic test; every plan asks it)."""
        memo = self.__dict__.setdefault("_discontinuous", {})
        key = tuple(s.name for s in strata)
        if key not in memo:
            memo[key] = [f"{s.name}.{name}" for s in strata for name, g in zip(s.inputs, s.fields)
                         if any(e.has(sympy.sign) for e in g)]
        return list(memo[key])

    def contact_symbols(self) -> frozenset:
        """The state symbols some contact expression uses (moving one of them lifts or sinks a foot)."""
        return frozenset(s for e in self.contacts.values() for s in e.free_symbols)

    def contact_values(self, x) -> dict:
        if self._contact_fn is None:
            return {}
        return dict(zip(self._contact_names, self._contact_fn(np.asarray(x, float)).ravel()))

    def contact_functions(self, names):
        """(c, J) for these contacts: ``c(X)`` their values at the rows of X (a row each), ``J(X)``
        their Jacobians (rows: contacts, columns: coordinates), differentiated and compiled when
        first called (a plan on flat ground never calls it)."""
        memo = self.__dict__.setdefault("_contact_functions", {})
        names = tuple(names)
        if names not in memo:
            columns = [self._contact_names.index(c) for c in names]
            compiled = []

            def values(X):
                return self._contact_fn.many(X).reshape(len(X), -1)[:, columns]

            def jacobians(X):
                if not compiled:
                    cs = [self.contacts[c] for c in names]
                    compiled.append(compile_vector(jacobian(cs, self.x), self.x))
                return compiled[0].many(X)

            memo[names] = (values, jacobians)
        return memo[names]

    def save_cache(self) -> bool:
        """Store the symbolic work done so far in the disk cache (if the robot has one)."""
        return self.cache.save()

    def touching(self, x, tol: float = CONTACT_TOL) -> frozenset:
        """The contacts whose expression is 0 (within tol) at x."""
        return frozenset(c for c, v in self.contact_values(x).items() if abs(v) <= tol)

    def stratum_with(self, contacts) -> Stratum | None:
        """The stratum whose contacts are exactly ``contacts``, or None."""
        contacts = frozenset(contacts)
        if self.template is not None and self.template.allowed(contacts):
            return self._template_stratum(contacts)
        return self._built.get(contacts)

    def bottom_stratum(self, x, tol: float = CONTACT_TOL, what: str = "this state") -> Stratum:
        """The stratum whose contacts are exactly those touching at x (the paper's bottom stratum)."""
        touching = self.touching(x, tol)
        found = self.stratum_with(touching)
        if found is None:
            names = ", ".join(sorted(touching)) or "none"
            heights = ", ".join(f"{c}={float(v):.4g}" for c, v in self.contact_values(x).items())
            kept = " (a goal keeps the start's value of a coordinate it does not name)" if what == "the goal" else ""
            raise UsageError(f"no stratum of {self.name} has exactly the contacts touching at {what} ({names}; "
                             f"{heights}); add that stratum or move the start/goal onto a listed one{kept}")
        return found

    def strata_around(self, bottom: Stratum, max_lifted: int | None = None) -> list:
        """The bottom stratum and the higher strata that contain it (at most ``max_lifted`` of the
        bottom's contacts lifted), bottom first, then by decreasing number of contacts."""
        inside = self.strata_within(bottom.contacts, max_lifted)
        return sorted(inside, key=lambda s: (s is not bottom, -len(s.contacts), s.index))

    # ---- load-time check ----------------------------------------------------------------------
    def _check_fields_keep_contacts(self, s):
        """Every field of a stratum keeps that stratum's contacts touching: L_g c = 0 where c = 0."""
        if s.contacts:
            self.cache.get("keeps_contacts", s.name, lambda: self._fields_keep_contacts(s))

    def _fields_keep_contacts(self, s):
        rng = np.random.default_rng(12345)
        cs = [self.contacts[c] for c in s.contacts]
        jac = jacobian(cs, self.x)
        c_fn = compile_vector(cs, self.x)
        jac_fn = compile_vector(jac, self.x)
        derivs = compile_vector(jac * sympy.Matrix.hstack(*s.fields), self.x)
        points = [_project_onto(c_fn, jac_fn, rng.uniform(-0.8, 0.8, self.n)) for _ in range(6)]
        points = [p for p in points if p is not None]
        if not points:
            raise SpecError(f"the contacts {', '.join(s.contacts)} of stratum {s.name!r} cannot all "
                            "be 0 at once; check the contact expressions", self.source)
        for p in points:
            with np.errstate(all="ignore"):
                rates = derivs(p)  # (contacts, inputs): L_g c
            for name, val in zip(s.inputs, rates.T):
                bad = [c for c, v in zip(s.contacts, val) if np.isfinite(v) and abs(v) > 1e-7]
                if bad:
                    raise SpecError(
                        f"field {name!r} of stratum {s.name!r} moves contact {bad[0]!r}, which touches "
                        f"on that stratum; a field there must keep {bad[0]!r} at 0 (move it to a "
                        f"stratum without {bad[0]!r})", self.source, *s._field_marks.get(name, s._spec_mark))


def _project_onto(c_fn, jac_fn, x, iterations=50):
    """Newton projection of x onto {c(x) = 0}; None if it does not converge."""
    with np.errstate(all="ignore"):
        for _ in range(iterations):
            c = c_fn(x).ravel()
            if not np.all(np.isfinite(c)):
                return None
            if np.abs(c).max() < 1e-12:
                return x
            J = jac_fn(x).reshape(len(c), -1)
            if not np.all(np.isfinite(J)):
                return None
            x = x - np.linalg.lstsq(J, c, rcond=None)[0]
    return None


def _parameter(value, name):
    """A parameter override as an exact real number: a number, or a string such as "pi/8"."""
    try:
        return parameter_value(value, f"parameter {name!r}")
    except SpecError as exc:
        raise UsageError(exc.message) from None


def mapping(values, what: str, form: str) -> dict:
    """``values`` as a dict (None: empty); anything but a mapping is a UsageError naming ``what``
    and the ``form`` expected (a notebook's ``limits="x=0:1"``, an AttributeError before)."""
    if values is None:
        return {}
    if not isinstance(values, Mapping):
        raise UsageError(f"{what}: give a mapping {form}, not {type(values).__name__}")
    return dict(values)


def build_robot(spec: RobotSpec, params: dict | None = None, cache: bool | str | Path = False) -> Robot:
    """Robot model from a spec, with parameter overrides ``{name: number}``.

    ``cache``: False (default here) keeps the symbolic memo in memory only; True uses the disk
    cache in :func:`stratplan.model.cache.cache_directory`; a path uses that folder."""
    values = dict(spec.parameters)
    given = mapping(params, "parameters", "{name: number}")
    for k, v in given.items():
        if k not in spec.parameters:
            known = ", ".join(spec.parameters) or "none"
            raise UsageError(f"unknown parameter {k!r} for {spec.name} (parameters: {known})")
        values[k] = v if isinstance(v, sympy.Basic) else _parameter(v, k)
    for k, rule in spec.parameter_rules.items():  # half: L/2 follows --param L=2, unless given itself
        if k not in given:
            try:
                values[k] = rule_value(rule, values, spec.parameter_symbols, f"parameter {k!r}")
            except SpecError as exc:
                raise UsageError(f"{exc.message}; change the parameters") from None
    memo = SymbolicCache.for_robot(spec.digest, spec.name, values,
                                   None if cache is True else Path(cache) if cache else None, bool(cache),
                                   dict(zip(spec.state, spec.state_symbols)))
    return Robot(spec, values, memo)


def load_robot(path, params: dict | None = None, cache: bool | str | Path = True) -> Robot:
    """Load a robot file (``params`` overrides its parameters), e.g. ``load_robot("robots/hexapod.yaml")``.

    The symbolic preparation is memoised on disk by default (``cache=False`` to keep it in memory,
    or a folder); call ``robot.save_cache()`` after the work to store what was computed."""
    return build_robot(load_spec(Path(path)), params, cache)
