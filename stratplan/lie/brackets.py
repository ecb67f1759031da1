"""Lie brackets of vector fields and the P. Hall basis evaluated on a stratum.

``[f, g] = (dg/dx) f - (df/dx) g`` (paper Section 2, ERRATA conventions), computed symbolically once
per robot. Hall elements whose field vanishes identically are marked zero, and brackets containing a
zero element are not computed.
"""
from __future__ import annotations

import contextlib
import contextvars
import math
import signal
import threading
import time

import numpy as np
import sympy

from .algebra import format_element, free_nilpotent_algebra, hall_basis

__all__ = ["lie_bracket", "derivative", "jacobian", "entries", "simplify_field", "display_field", "is_zero_field", "bracket_is_zero",
           "HallFields", "bracket_deadline", "preparation_deadline"]

_SIMPLIFY_OPS = 60
#: a bracket component with more terms than this is refused (symbolic blow-up)
MAX_BRACKET_TERMS = 4000
#: a bracket whose two operands have more expression nodes than this (their largest components) is
#: refused before it is computed: rational fields grow about 4 times a degree in nodes (not in terms),
#: and one sympy call took 17 s on operands of 9,600 nodes, 136 s on 40,000, past any time limit
#: (measured on a 2-core machine); the library's largest operands have 107 nodes
MAX_BRACKET_NODES = 5000
#: seconds one robot's brackets may take before the work is refused
BRACKET_BUDGET_SECONDS = 300.0
#: perf_counter() time after which no further bracket is computed (:func:`bracket_deadline`)
_DEADLINE = contextvars.ContextVar("stratplan_bracket_deadline", default=math.inf)
#: seconds between the deadline's alarms after the first (:func:`_interrupted_at`)
ALARM_REPEAT = 0.1


class _PastDeadline(BaseException):
    """Raised by the timer of :func:`_interrupted_at` inside a sympy call that ran past the deadline (a
    BaseException, as KeyboardInterrupt is, so that no ``except Exception`` inside sympy swallows it)."""


@contextlib.contextmanager
def _interrupted_at(deadline: float):
    """Within the block, a SIGALRM timer raises _PastDeadline once ``deadline`` (perf_counter) passes:
    one sympy call on a bracket of sqrt and log fields took 25 s, so a check between brackets alone
    overshot a plan's limit by that much. Sympy's caches keep only finished results. Only in the main
    thread (signals are delivered there) and where the platform has timers; else nothing. The timer
    fires again every :data:`ALARM_REPEAT` s until the block ends: an exception raised while the main
    thread runs a finalizer (a ``__del__``, a weakref callback) is printed and dropped by Python, and
    the interrupted sympy call went on (seen once in a soak of the test suite on a loaded machine)."""
    left = deadline - time.perf_counter()
    if not math.isfinite(left) or threading.current_thread() is not threading.main_thread() \
            or not hasattr(signal, "setitimer"):
        yield
        return

    active = [True]

    def stop(signum, frame):
        if active[0]:
            raise _PastDeadline

    previous = signal.signal(signal.SIGALRM, stop)
    started = time.perf_counter()
    timer = signal.setitimer(signal.ITIMER_REAL, max(left, 1e-3), ALARM_REPEAT)
    try:
        yield
    finally:
        active[0] = False
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        if timer[0] > 0:  # someone else's timer: set again (what it had left, less this block's time)
            signal.setitimer(signal.ITIMER_REAL, max(timer[0] - (time.perf_counter() - started), 1e-3), timer[1])


@contextlib.contextmanager
def preparation_deadline(what: str):
    """Within the block, the deadline of :func:`bracket_deadline` interrupts any symbolic work (the
    compiling and the relations of an extended system's hundreds of fields, not only its brackets:
    a merged algebra of 15 states spent 20 s in lambdify past a plan's limit): OutOfTime (a
    PlanningError) naming ``what``. Nested with the brackets' own timers (each restores the one around it)."""
    deadline = _DEADLINE.get()
    if not math.isfinite(deadline):
        yield
        return
    try:
        if time.perf_counter() > deadline:
            raise _PastDeadline
        with _interrupted_at(deadline):
            yield
    except _PastDeadline:
        from ..errors import OutOfTime

        raise OutOfTime(f"the time limit ran out in the symbolic preparation, {what}: lower --order (--order auto "
                            "takes the smallest that spans), or raise --time-limit") from None


@contextlib.contextmanager
def bracket_deadline(at: float | None):
    """Within the block, a bracket asked for after ``at`` (a ``time.perf_counter`` value; None: no
    deadline) raises PlanningError: a plan's time limit bounds its symbolic preparation too (order 8
    of a two-input field of rational functions took minutes inside a plan limited to 30 s)."""
    token = _DEADLINE.set(math.inf if at is None else at)
    try:
        yield
    finally:
        _DEADLINE.reset(token)


def derivative(e, x):
    """d e / d x, away from the kinks: the delta functions that differentiating ``sign`` (and
    ``Abs`` twice) produces are dropped. The fields are then right everywhere but on a set of measure
    zero, where the robot file's own field is not differentiable anyway."""
    d = sympy.diff(e, x)
    if d.has(sympy.DiracDelta):
        d = d.replace(sympy.DiracDelta, lambda *args: sympy.Integer(0))
    return d


def jacobian(rows, xs):
    """The matrix of :func:`derivative` of each expression in ``rows`` by each symbol in ``xs``."""
    return sympy.Matrix([[derivative(e, x) for x in xs] for e in rows])


def lie_bracket(f, g, x):
    """The Lie bracket [f, g] = (dg/dx) f - (df/dx) g of two column fields over symbols x.

    Computed on the non-zero components only (fields of legged robots are sparse)."""
    f, g = entries(f), entries(g)
    fs = [(x[j], f[j]) for j in range(len(x)) if f[j] != 0]
    gs = [(x[j], g[j]) for j in range(len(x)) if g[j] != 0]
    out = []
    for gi, fi in zip(g, f):
        a = sum((derivative(gi, xj) * fj for xj, fj in fs if gi.has(xj)), sympy.Integer(0)) if gi != 0 else 0
        b = sum((derivative(fi, xj) * gj for xj, gj in gs if fi.has(xj)), sympy.Integer(0)) if fi != 0 else 0
        out.append(sympy.expand(a - b))
    return sympy.Matrix(out)


def entries(v) -> list:
    """The components of a field (a Matrix or a list), as a list: ``Matrix.flat()``, since iterating
    a sympy Matrix reads it an entry at a time (5 times slower; a third of the octopod's first check)."""
    return (v if isinstance(v, sympy.MatrixBase) else sympy.Matrix(v)).flat()


def simplify_field(v):
    """Componentwise expansion: cheap, and enough for polynomial and trigonometric fields to cancel.

    Zero tests do not rely on it (:func:`is_zero_field`); :func:`display_field` simplifies for print.
    """
    return sympy.Matrix([sympy.expand(e) for e in v])


def display_field(v, memo: dict | None = None):
    """Componentwise simplification for printing (full simplify on small expressions only).

    ``memo`` (expression -> simplified) is shared between calls: the fields of a leg template's
    strata repeat (13,528 components of the octopod's Hall elements are 8 expressions)."""
    memo = {} if memo is None else memo
    out = []
    for e in sympy.Matrix(v):
        if e not in memo:
            memo[e] = sympy.simplify(e) if sympy.count_ops(e) <= _SIMPLIFY_OPS else e
        out.append(memo[e])
    return out


def _sample_points(n, count=4, seed=7):
    rng = np.random.default_rng(seed)
    return rng.uniform(-1.3, 1.3, size=(count, n))


#: a value found at 30 digits is evaluated again at 60: a true value stays (the two agree to about
#: 1e-30), the rounding of a zero that does not simplify falls by about 1e-30, and a fall below
#: ``ZERO_DROP`` of the 30-digit value is a zero. So the test is relative, at both ends: a bracket of
#: three fields 1e-4 long (1e-12) is not zero, nor is a field written in units where it is 1e-30
#: long (a cut at 1e-25 made it zero, and plan crashed), and a zero whose terms are 1e30 is zero.
ZERO_DROP = 1e-15


def _value(e, x, p, digits: int) -> float:
    return abs(complex(e.xreplace({xi: sympy.Float(pi, digits) for xi, pi in zip(x, p)}).evalf(digits)))


def is_zero_field(v, x) -> bool:
    """Whether the field vanishes identically: symbolic zero, else zero at random points
    (an analytic function that vanishes at random points is zero with probability one)."""
    comps = [e for e in entries(v) if e != 0]
    if not comps:
        return True
    x = list(x)
    for p in _sample_points(len(x)):
        for e in comps:
            try:
                value = _value(e, x, p, 30)
                if value > 0:  # a value, or the rounding of a zero: 60 digits tell which
                    value = value if _value(e, x, p, 60) > ZERO_DROP * value else 0.0
            except (TypeError, ValueError):
                return all(sympy.simplify(c) == 0 for c in comps)
            if not np.isfinite(value):
                return all(sympy.simplify(c) == 0 for c in comps)
            if value > 0:
                return False
    return True


def bracket_is_zero(f, g, x, memo=None, key=None) -> bool:
    """Whether [f, g] vanishes identically; memoised in ``memo`` under ``key`` (a
    :class:`~stratplan.model.cache.SymbolicCache` and a name for the pair) when both are given."""
    if memo is None or key is None:
        return is_zero_field(lie_bracket(f, g, x), x)
    return memo.get("bracket_zero", key, lambda: is_zero_field(lie_bracket(f, g, x), x))


class HallFields:
    """The P. Hall basis of a stratum's inputs up to degree k, evaluated as vector fields.

    Degrees are computed on demand (:meth:`extend_to`), so analysis can stop early.
    """

    def __init__(self, fields, x, k: int, input_names, upto: int | None = None, reuse=None, memo=None,
                 memo_key=None):
        self.x = list(x)
        # memo (a SymbolicCache) and memo_key (a name for these generators, e.g. their stratum and
        # inputs): the fields of element i are stored under (memo_key, i), valid for any k
        self.memo = memo if memo is not None else (reuse.memo if reuse is not None else None)
        self.memo_key = memo_key if memo_key is not None else (reuse.memo_key if reuse is not None else None)
        self.k = k
        self.generators = [sympy.Matrix(f) for f in fields]
        self.basis = hall_basis(len(self.generators), min(k, upto) if upto is not None else k)
        self.input_names = tuple(input_names)
        self.fields: list = [None] * len(self.basis)
        self.zero = np.zeros(len(self.basis), dtype=bool)
        self._nodes: dict = {}  # element index -> expression nodes of its largest component
        self.computed_degree = 0
        if reuse is not None:  # the basis up to a lower degree is a prefix of this one
            d = min(reuse.computed_degree, k)
            n = sum(1 for b in self.basis if b.degree <= d)
            self.fields[:n] = reuse.fields[:n]
            self.zero[:n] = reuse.zero[:n]
            self.computed_degree = d
        self.extend_to(k if upto is None else upto)

    def truncated(self, k: int) -> "HallFields":
        """The same fields up to degree k (no new brackets when k <= the computed degree)."""
        return HallFields(self.generators, self.x, k, self.input_names, reuse=self)

    def extend_to(self, degree: int):
        """Compute the fields of all Hall elements up to ``degree`` (at most k).

        Raises :class:`~stratplan.errors.PlanningError` when the brackets blow up (a component with
        more than :data:`MAX_BRACKET_TERMS` terms, or more than :data:`BRACKET_BUDGET_SECONDS`), and
        when a bracket is asked for past the :func:`bracket_deadline`."""
        started = time.perf_counter()
        degree = min(degree, self.k)
        if len(self.basis) < len(hall_basis(len(self.generators), degree)):
            self.basis = hall_basis(len(self.generators), degree)
            self.fields += [None] * (len(self.basis) - len(self.fields))
            self.zero = np.concatenate([self.zero, np.zeros(len(self.basis) - len(self.zero), dtype=bool)])
        for b in self.basis:
            if b.degree <= self.computed_degree or b.degree > degree:  # done, or not asked for
                continue
            if self.memo is not None and self.memo_key is not None:
                v, zero = self.memo.get("hall", (self.memo_key, b.index), lambda: self._element(b, started))
            else:
                v, zero = self._element(b, started)
            self.fields[b.index], self.zero[b.index] = v, zero
        self.computed_degree = max(self.computed_degree, min(degree, self.k))

    def _element(self, b, started):
        """(field, vanishes) of the Hall element b, from the fields of its children."""
        from ..errors import OutOfTime, PlanningError

        if b.is_generator:
            v = self.generators[b.generator]
        elif self.zero[b.left] or self.zero[b.right]:
            return None, True
        else:
            # strata of one robot share many fields (a leg in stance has the same field on every
            # stratum where it stands): brackets of equal fields are computed once per robot
            scratch = self.memo.scratch if self.memo is not None else None
            if scratch is not None:
                key = (tuple(entries(self.fields[b.left])), tuple(entries(self.fields[b.right])))
                if key in scratch:
                    return scratch[key]
            size = self.nodes(b.left) + self.nodes(b.right)
            if size > MAX_BRACKET_NODES:
                raise PlanningError(
                    f"the Lie brackets of degree {b.degree} of {', '.join(self.input_names)} grow too large (a bracket's "
                    f"operands have {size} expression nodes, more than {MAX_BRACKET_NODES}); lower --order or "
                    "--depth, or simplify the fields")
            try:
                if time.perf_counter() > _DEADLINE.get():
                    raise _PastDeadline
                with _interrupted_at(_DEADLINE.get()):  # the bracket and its zero test (which may simplify)
                    v = lie_bracket(self.fields[b.left], self.fields[b.right], self.x)
                    terms = max(len(e.args) if e.is_Add else 1 for e in v.flat())
                    if terms > MAX_BRACKET_TERMS or time.perf_counter() - started > BRACKET_BUDGET_SECONDS:
                        raise PlanningError(
                            f"the Lie brackets of degree {b.degree} of {', '.join(self.input_names)} grow too "
                            f"large ({terms} terms, {time.perf_counter() - started:.0f} s); lower --order or "
                            "--depth, or simplify the fields")
                    found = (v, is_zero_field(v, self.x))
            except _PastDeadline:
                done = sum(1 for f in self.fields if f is not None)
                raise OutOfTime(
                    f"the time limit ran out in the symbolic preparation, at the Lie brackets of degree {b.degree} "
                    f"of {', '.join(self.input_names)} ({done} of the {len(self.basis)} fields of order {self.k} "
                    "computed): lower --order (--order auto takes the smallest that spans), or raise --time-limit"
                ) from None
            if scratch is not None:
                scratch[key] = found
            return found
        return v, is_zero_field(v, self.x)

    def nodes(self, i: int) -> int:
        """Expression nodes of the largest component of element i (the size a bracket of it grows by)."""
        if i not in self._nodes:
            field = self.fields[i]  # None: a zero element
            self._nodes[i] = 0 if field is None else max(
                (sum(1 for _ in sympy.preorder_traversal(e)) for e in entries(field)), default=0)
        return self._nodes[i]

    def indices_of_degree(self, d: int):
        return [b.index for b in self.basis if b.degree == d]

    @property
    def algebra(self):
        """The free nilpotent Lie algebra these elements are the basis of."""
        return free_nilpotent_algebra(len(self.generators), self.k)

    def label(self, i: int) -> str:
        return format_element(self.basis, i, self.input_names)
