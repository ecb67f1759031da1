"""Analysis of a stratified robot: controllability (paper Eq. 9) and strata decoupling (Section 4)."""
from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass, field

import numpy as np
import sympy

from .lie.algebra import leaf_product
from .lie.brackets import (HallFields, bracket_deadline, bracket_is_zero, display_field, entries, lie_bracket,
                           preparation_deadline)
from .errors import OutOfTime, PlanningError, UsageError
from .model.compile import compile_vector
from .model.robot import Robot
from .model.start import nominal_start

__all__ = ["ControllabilityReport", "StratumClosure", "check_controllability", "DecouplingReport",
           "check_decoupling", "field_owners", "rank", "rank_margin", "directions", "normalized_columns",
           "describe_direction", "computable", "MAX_BRACKETS", "LARGEST_VALUE", "NOT_COMPUTABLE"]

#: analysis stops adding brackets past this many non-zero ones per stratum
MAX_BRACKETS = 3000
#: check-decoupling looks at every stratum up to this many; past it, at the strata with one contact lifted
MAX_DECOUPLING_STRATA = 256


#: a vector shorter than this fraction of the longest one at the same point counts as zero
ZERO_FRACTION = 1e-12
#: a field or bracket with a component past this size is treated as not defined there: its square (a
#: norm, a least-squares solve) would overflow; rescaling the robot's units brings it back
LARGEST_VALUE = 1e150
#: what the messages say of a value that is not :func:`computable`
NOT_COMPUTABLE = f"infinite, undefined or past {LARGEST_VALUE:.0e} in size there"


def computable(a, axis=None):
    """Whether the values ``a`` are finite and below :data:`LARGEST_VALUE` in size (along ``axis``)."""
    return np.all(np.abs(a) < LARGEST_VALUE, axis=axis)  # NaN compares False, without a warning


def directions(vectors, n: int) -> np.ndarray:
    """The non-zero vectors scaled to unit length, one row each: rank decisions then do not depend
    on how the fields are scaled (a field k e_z with k = 1e9 is one direction, as with k = 1).
    ValueError when a vector is not finite (the fields are not defined there)."""
    a = np.array(vectors, dtype=float).reshape(-1, n)
    if not np.all(np.isfinite(a)):
        raise ValueError("not finite")
    norms = np.linalg.norm(a, axis=1)
    keep = norms > ZERO_FRACTION * (norms.max() if len(norms) else 0.0)
    return a[keep] / norms[keep, None] if keep.any() else np.zeros((0, n))


def normalized_columns(E: np.ndarray, units: np.ndarray | None = None) -> np.ndarray:
    """The columns of each matrix in a batch (k, n, p) scaled to unit length, the ones shorter than
    :data:`ZERO_FRACTION` of the longest at that point set to zero (finite input expected). With
    ``units`` (p,), a column kept by the same rule in its own unit (the product of its
    generators' typical lengths, beside 1; see :func:`_units`) is kept too."""
    norms = np.sqrt(np.einsum("kij,kij->kj", E, E))
    keep = norms > ZERO_FRACTION * norms.max(axis=1, keepdims=True)
    if units is not None:  # nonzero by either rule (see _units)
        keep |= _long_in_units(norms, units)
    return np.where(keep[:, None, :], E / np.where(keep, norms, 1.0)[:, None, :], 0.0)


def _singular_values(vectors, n):
    a = directions(vectors, n)
    return np.linalg.svd(a, compute_uv=False) if len(a) else np.zeros(0)


def rank(vectors, n: int, rtol: float = 1e-9) -> int:
    """Rank of the span of the vectors, judged on their unit directions."""
    s = _singular_values(vectors, n)
    return int((s > rtol * s[0]).sum()) if len(s) else 0


def rank_margin(vectors, n: int) -> float:
    """How far the vectors are from failing to span R^n: the n-th singular value of their unit
    directions over the largest (0 when they do not span; near 0, nearly rank-deficient)."""
    s = _singular_values(vectors, n)
    return float(s[n - 1] / s[0]) if len(s) >= n and s[0] > 0 else 0.0


def complement(vectors, n: int, rtol: float = 1e-9):
    """Orthonormal basis of the directions not spanned by ``vectors``."""
    a = directions(vectors, n)
    if len(a) == 0:
        return np.eye(n)
    if len(a) > n:  # the same singular values and right vectors from R of a = QR, n x n (a full SVD of
        a = np.linalg.qr(a, mode="r")  # 76,104 directions of a 16-leg template allocated U: 43 GB)
    _, s, vt = np.linalg.svd(a)
    r = int((s > rtol * s[0]).sum())
    return _echelon(vt[r:])


def _echelon(C):
    """The same subspace in reduced row echelon form, rows scaled to unit length: coordinate
    directions come out as themselves (``y``, ``theta``) rather than as an arbitrary rotation."""
    C = np.array(C, dtype=float)
    rows, col = 0, 0
    while rows < len(C) and col < C.shape[1]:
        pivot = rows + int(np.argmax(np.abs(C[rows:, col])))
        if abs(C[pivot, col]) < 1e-9:
            col += 1
            continue
        C[[rows, pivot]] = C[[pivot, rows]]
        C[rows] /= C[rows, col]
        for i in range(len(C)):
            if i != rows:
                C[i] -= C[i, col] * C[rows]
        rows, col = rows + 1, col + 1
    C[np.abs(C) < 1e-12] = 0.0
    return C / np.linalg.norm(C, axis=1, keepdims=True)


def describe_direction(v, names) -> str:
    """A direction as a combination of state coordinates, e.g. ``0.707*x - 0.707*y``."""
    v = np.asarray(v, float)
    j = int(np.argmax(np.abs(v)))
    v = v * np.sign(v[j])
    terms = []
    for c, name in zip(v, names):
        if abs(c) < 1e-9:
            continue
        if abs(abs(c) - 1) < 1e-9:
            terms.append(("-" if c < 0 else "+") + f" {name}")
        else:
            terms.append(("-" if c < 0 else "+") + f" {abs(c):.4g}*{name}")
    text = " ".join(terms)
    return text[2:] if text.startswith("+ ") else text


@dataclass
class StratumClosure:
    stratum: str
    contacts: tuple
    rank: int
    degree: int
    brackets: int
    complete: bool  # the closure is exact (nilpotent or full rank), not cut by depth
    vectors: list = field(repr=False, default_factory=list)


@dataclass
class ControllabilityReport:
    robot: str
    point: dict
    dimension: int
    strata: list
    rank: int
    missing: list  # directions (as text) not spanned by the sum of the closures
    margin: float = 0.0  # the n-th singular value of the unit directions over the largest: near 0, nearly deficient
    stopped: str | None = None  # why the check ended undecided (its time limit), with the strata done so far

    @property
    def controllable(self) -> bool:
        return self.rank == self.dimension

    def to_dict(self):
        return {"robot": self.robot, "point": self.point, "dimension": self.dimension,
                "rank": self.rank, "controllable": self.controllable, "missing": self.missing,
                "margin": self.margin,
                "strata": [{"stratum": s.stratum, "contacts": list(s.contacts), "rank": s.rank,
                            "depth": s.degree, "brackets": s.brackets, "complete": s.complete}
                           for s in self.strata], **({"stopped": self.stopped} if self.stopped else {})}


def _point(robot: Robot, at) -> np.ndarray:
    x0 = nominal_start(robot)  # the robot file's start:, under --at
    for k, v in (at or {}).items():
        if k not in robot.state:
            raise UsageError(f"--at names {k!r}, which is not a state coordinate of {robot.name} "
                             f"(state: {', '.join(robot.state)})")
        x0[robot.state.index(k)] = float(v)
        if not np.isfinite(x0[robot.state.index(k)]):
            raise UsageError(f"--at {k}: the value must be finite")
    return x0


def _check_defined_at(robot: Robot, stratum, at: dict, x0):
    """A field with a pole at the point (``tan(phi)`` at phi = pi/2, given exactly) has no rank there."""
    exact = {robot.x[robot.state.index(k)]: v if isinstance(v, sympy.Basic) else sympy.Float(float(v))
             for k, v in (at or {}).items()}
    exact.update({x: sympy.Integer(0) for x in robot.x if x not in exact})
    for name, g in zip(stratum.inputs, stratum.fields):
        if any(e.xreplace(exact).has(sympy.zoo, sympy.nan, sympy.oo, -sympy.oo) for e in g):
            state = ", ".join(f"{k}={v:.4g}" for k, v in zip(robot.state, x0))
            raise PlanningError(f"the field {name} of stratum {stratum.name!r} is not defined at this point "
                                f"({state}): it has a pole there, so no rank can be given; choose another point "
                                "with --at")


def zero_within_degree(norms, degrees, fields: float | None = None) -> np.ndarray:
    """Which of the brackets with lengths ``norms`` (at one point) and bracket ``degrees`` are zero: no
    longer than ZERO_FRACTION of the longest of their degree or of the longest field (degree 1, or
    ``fields`` when given). Rounding in a bracket of degree d is relative to the brackets of degree d;
    relative to the longest over all degrees, a unit field of a car steered near pi/2 was called zero
    beside brackets of size sec(phi)^8, and the check said the steering direction was missing."""
    norms, degrees = np.asarray(norms, float), np.asarray(degrees)
    if fields is None:
        fields = norms[degrees == 1].max(initial=0.0)
    longest = {d: max(norms[degrees == d].max(), fields) for d in np.unique(degrees)}
    return norms <= ZERO_FRACTION * np.array([longest[d] for d in degrees])


def _longest(batch) -> float:
    return float(np.linalg.norm(batch, axis=1).max()) if len(batch) else 0.0


def _long_in_units(norms, units) -> np.ndarray:
    """Which lengths (last axis) are longer than ZERO_FRACTION of the longest there, each measured
    in its own unit, and of 1; a unit of 0 (a field nowhere finite at the sample points) is never."""
    units = np.asarray(units, float)
    has = units > 0
    rel = np.where(has, norms / np.where(has, units, 1.0), 0.0)
    return has & (rel > ZERO_FRACTION * np.maximum(rel.max(axis=-1, keepdims=True), 1.0))


def _units(batch, degree: int, scales, fields: float) -> list:
    """The brackets of one degree at a point as unit directions, the zero ones dropped. Zero takes
    both rules: no longer than ZERO_FRACTION of the longest of the degree or of the longest field
    (``fields``; :func:`zero_within_degree`), and the same measured in each bracket's own unit
    (``scales``: the product of its generators' typical lengths, beside 1, a generator's own). The
    second keeps the test free of the inputs' units (fields 1e-30 long made [drive, turn], 1e-60,
    zero by the first, and the unicycle "not controllable"); the first keeps a unit field beside
    brackets of sec(phi)^8 (the car near its pole), whose size no product of lengths predicts.
    ``scales`` None (no field finite at the generic points): the first rule alone."""
    if len(batch) == 0:
        return []
    norms = np.linalg.norm(batch, axis=1)
    keep = ~zero_within_degree(norms, np.full(len(norms), degree), fields)
    if scales is not None:
        keep |= _long_in_units(norms, scales)
    return list(batch[keep] / norms[keep, None])


def _scales(hf, rows, lengths):
    return None if lengths is None else [leaf_product(hf.basis, i, lengths) for i in rows]


def _compiled_degree(robot: Robot, stratum, d: int, hf, new):
    """The stratum's nonzero brackets of degree d as one compiled function, built once per robot: a
    diagnosis checks several states (:func:`check_controllability` at each), and compiling every
    bracket again at each cost a broken octopod a minute."""
    memo = robot.__dict__.setdefault("_closure_functions", {})
    key = (stratum.name, tuple(stratum.inputs), d, tuple(new))
    if key not in memo:
        memo[key] = _compiled_entries(sympy.Matrix.hstack(*[hf.fields[i] for i in new]), robot.x)
    return memo[key]


def _compiled_entries(matrix, x):
    """x -> the matrix's values: its distinct entries compiled once each and put in their places.
    The brackets of legged robots repeat a few entries (the octopod's 2,000 brackets of degree 4
    hold 26 distinct ones), and printing the whole matrix was most of a first check; each entry is
    printed as it would be in the matrix, so the values are the same."""
    where = {}  # each distinct entry -> its place among them, in the order met
    index = np.array([where.setdefault(e, len(where)) for e in entries(matrix)]).reshape(matrix.shape)
    values = compile_vector(list(where), x, cse=False)
    return lambda at: np.asarray(values(at), float).ravel()[index]


def closure_at(robot: Robot, stratum, x0, depth: int, deadline: float | None = None) -> StratumClosure:
    """Rank at x0 of the involutive closure of the stratum's distribution, from its P. Hall basis
    degree by degree up to ``depth``. Stops early, with the closure complete, when the rank is full,
    when a whole degree vanishes (nilpotent), or when a degree adds no direction at x0 nor at random
    points and x0 has the rank of the random points (the distribution spanned so far is then
    involutive there). TimeoutError past ``deadline`` (a ``time.perf_counter`` value)."""
    hf = HallFields(stratum.fields, robot.x, depth, stratum.inputs, upto=1, memo=robot.cache,
                    memo_key=tuple((stratum.name, i) for i in stratum.inputs))
    generic = np.random.default_rng(3).uniform(-1.1, 1.1, size=(3, robot.n))
    vectors, at_generic, count, complete, d = [], [[] for _ in generic], 0, False, 1
    lengths = None  # the generators' typical lengths: the units of the brackets' zero test
    field_scale, generic_scale = 0.0, [0.0] * len(generic)  # the longest field (degree 1) there
    ranks = (0, (0,) * len(generic))
    for d in range(1, depth + 1):
        if deadline is not None and time.perf_counter() > deadline:
            raise TimeoutError(f"the closure of {stratum.name} was cut at degree {d}")
        hf.extend_to(d)
        new = [i for i in hf.indices_of_degree(d) if not hf.zero[i]]
        if not new:
            complete = True
            d -= 1
            break
        f = _compiled_degree(robot, stratum, d, hf, new)
        with np.errstate(all="ignore"):
            here = np.asarray(f(x0), float).T
        bad = [i for i, v in zip(new, here) if not computable(v)]
        if bad:
            state = ", ".join(f"{k}={v:.4g}" for k, v in zip(robot.state, x0))
            raise PlanningError(f"the field {hf.label(bad[0])} of stratum {stratum.name!r} is not defined at "
                                f"this point ({state}): it is {NOT_COMPUTABLE}, so no rank can be given; choose "
                                "another point with --at, or rescale the robot's units")
        with np.errstate(all="ignore"):
            values = [np.asarray(f(p), float).T for p in generic]
        ok = [[j for j, v in enumerate(vals) if computable(v)] for vals in values]
        if d == 1:  # each generator's typical length: its longest at the generic points
            typical = np.zeros(len(hf.generators))
            for vals, keep in zip(values, ok):
                for j in keep:
                    g = hf.basis[new[j]].generator
                    typical[g] = max(typical[g], float(np.linalg.norm(vals[j])))
            lengths = typical if typical.max() > 0 else None
            field_scale = _longest(here)
        vectors += _units(here, d, _scales(hf, new, lengths), field_scale)
        for k, (vs, vals, keep) in enumerate(zip(at_generic, values, ok)):
            there, rows = vals[keep].reshape(-1, robot.n), [new[j] for j in keep]
            if d == 1:
                generic_scale[k] = _longest(there)
            vs += _units(there, d, _scales(hf, rows, lengths), generic_scale[k])
        count += len(new)
        now = (rank(vectors, robot.n), tuple(rank(vs, robot.n) for vs in at_generic))
        # a degree that adds nothing anywhere ends the closure, unless x0 is a singular point of the
        # distribution (lower rank there than around it): deeper brackets may still add there
        if now[0] == robot.n or (d > 1 and now == ranks and now[0] >= max(now[1], default=0)):
            complete = True
            break
        ranks = now
        if count > MAX_BRACKETS:
            break
    return StratumClosure(stratum.name, stratum.contacts, rank(vectors, robot.n), d, count, complete, vectors)


def check_controllability(robot: Robot, at: dict | None = None, depth: int | None = None,
                          deadline: float | None = None, partial: bool = False) -> ControllabilityReport:
    """Eq. 9: the involutive closures of the strata at a point must together span the tangent space.

    ``at`` gives state values (default all zeros); ``depth`` the largest bracket degree (default the
    dimension of the state). The strata considered are those whose contacts all touch at the point.
    ``deadline`` (a ``time.perf_counter`` value): TimeoutError past it (between bracket degrees, and a
    bracket or compile running then is interrupted); with ``partial`` the report of the strata done
    so far instead, its ``stopped`` saying why (a rank short of full is then undecided, not a no).
    """
    at = robot.as_named(at, "--at")
    x0 = _point(robot, at)
    depth = robot.n if depth is None else int(depth)
    if depth < 1:
        raise UsageError("--depth must be at least 1")
    touching = robot.touching(x0)
    # level by level (one more contact lifted each time) until the sum is full or all are in
    closures, done, stopped, current = [], set(), None, None
    try:
        with bracket_deadline(deadline) if deadline is not None else contextlib.nullcontext(), \
                preparation_deadline("checking the closures"):
            for lifted in range(len(touching) + 1):
                for s in robot.strata_within(touching, lifted):
                    if s.name not in done:
                        done.add(s.name)
                        current = s.name
                        _check_defined_at(robot, s, at, x0)
                        closures.append(closure_at(robot, s, x0, depth, deadline))
                if rank([v for c in closures for v in c.vectors], robot.n) == robot.n:
                    break
    except (TimeoutError, OutOfTime) as exc:
        if not partial:
            raise TimeoutError(str(exc)) from None
        stopped = f"the time limit ran out closing {current}, after {len(closures)} strata closed"
    if not closures and stopped is None:
        raise UsageError(f"no stratum of {robot.name} is defined at this point (touching contacts: "
                         f"{', '.join(sorted(touching)) or 'none'})")
    allv = [v for c in closures for v in c.vectors]
    total = rank(allv, robot.n)
    missing = [describe_direction(v, robot.state) for v in complement(allv, robot.n)]
    point = {name: float(v) for name, v in zip(robot.state, x0)}
    return ControllabilityReport(robot.name, point, robot.n, closures, total, missing,
                                 rank_margin(allv, robot.n) if allv else 0.0, stopped)


@dataclass
class DecouplingReport:
    robot: str
    owners: dict  # (stratum, input) -> (owner stratum, owner input)
    couplings: list  # (stratum_a, input_a, stratum_b, input_b, bracket as list of str)

    @property
    def decoupled(self) -> bool:
        return not self.couplings

    def to_dict(self):
        return {"robot": self.robot, "decoupled": self.decoupled,
                "merged": [{"field": f"{s}.{i}", "owner": f"{o}.{oi}"}
                           for (s, i), (o, oi) in self.owners.items() if (s, i) != (o, oi)],
                "couplings": [{"a": f"{a}.{ia}", "b": f"{b}.{ib}", "bracket": expr}
                              for a, ia, b, ib, expr in self.couplings]}


def field_owners(robot: Robot, strata) -> dict:
    """Merge equal fields: each field belongs to the stratum with the most contacts that has the
    same field (ERRATA Section 5: g_S12,1 = g_S1,1 belongs to S12). Returns (stratum, input) -> owner.

    Fields are compared by their values at random points (the test of :func:`is_zero_field`).
    Memoised per set of strata in the robot's symbolic cache."""
    return robot.cache.get("field_owners", tuple(s.name for s in strata), lambda: _field_owners(robot, strata))


def _field_owners(robot: Robot, strata) -> dict:
    from .lie.brackets import _sample_points

    points = _sample_points(robot.n)
    prints = {}
    with np.errstate(all="ignore"):
        for s in strata:
            values = np.array([s.field_matrix(p) for p in points])  # (points, n, m)
            for j, name in enumerate(s.inputs):
                prints[(s.name, name)] = values[:, :, j]
    ranked = sorted(strata, key=lambda s: (-len(s.contacts), s.index))
    owners = {}
    for s in strata:
        for name in s.inputs:
            mine = prints[(s.name, name)]
            owner = (s.name, name)
            if np.all(np.isfinite(mine)):
                for r in ranked:
                    hit = next((rn for rn in r.inputs
                                if np.allclose(prints[(r.name, rn)], mine, rtol=1e-10, atol=1e-12)), None)
                    if hit is not None:
                        owner = (r.name, hit)
                        break
            owners[(s.name, name)] = owner
    return owners


def check_decoupling(robot: Robot, strata=None, describe: bool = True) -> DecouplingReport:
    """Strata decoupling: brackets between fields owned by different strata must vanish.

    ``describe=False`` answers only whether they do: it stops at the first coupling and does not
    simplify its bracket for printing (the planner's question). ``strata``: strata or their names
    (default: every stratum, or for a large leg template those around its lowest)."""
    if strata is None:
        strata = robot.strata if robot.stratum_count() <= MAX_DECOUPLING_STRATA else \
            robot.strata_within(robot.lowest_containing(()).contacts, 1)
    strata = [robot.stratum(s) if isinstance(s, str) else s for s in strata]
    owners = field_owners(robot, strata)
    owned = []  # unique fields after the merge, with their owning stratum
    for s in strata:
        for name, g in zip(s.inputs, s.fields):
            if owners[(s.name, name)] == (s.name, name):
                owned.append((s.name, name, g))
    couplings, shown = [], {}
    for i, (sa, ia, ga) in enumerate(owned):
        for sb, ib, gb in owned[i + 1:]:
            if sa == sb:
                continue
            if not bracket_is_zero(ga, gb, robot.x, robot.cache, (sa, ia, sb, ib)):
                if not describe:
                    return DecouplingReport(robot.name, owners, [(sa, ia, sb, ib, [])])
                br = lie_bracket(ga, gb, robot.x)
                couplings.append((sa, ia, sb, ib, [str(e) for e in display_field(br, shown)]))
    return DecouplingReport(robot.name, owners, couplings)
