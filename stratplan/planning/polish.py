"""The effort polish (``--optimize effort``): from the exact plan, minimise the control effort
int |u|^2 dt with CasADi + IPOPT, replay the result on the true equations, and keep it only when
it reaches the goal within tol, inside the limits and the tube, with less effort.

The plan's sequence of strata is kept as a fixed mode schedule: consecutive moves on one stratum
form a phase. Every move is cut into :data:`INTERVALS_PER_MOVE` intervals of constant inputs (all
the phase's stratum's inputs free, the others 0); each phase's duration is free within
:data:`DURATION_RANGE` times the plan's, and the total time (per segment for a path) is the plan's.
Direct multiple shooting with RK4 (the fewest steps per interval, up to :data:`MAX_RK4_STEPS`,
whose error on the plan itself is below tol / 10); constraints: the start, the
goal (for a path also the states the plan reached at each segment's end), each phase beginning with
its stratum's contacts at 0, every contact >= 0 and the state limits at every node, |u| within the
input limits. The plan itself (its inputs and replayed states) is the initial guess, a feasible
point. RK4 leaves the replayed end a little off the target: the targets are then shifted by the
replayed miss and the problem solved again from its last solution (at most :data:`CORRECTIONS`).
"""
from __future__ import annotations

import copy
import itertools
import time
from dataclasses import asdict, dataclass, replace

import numpy as np
import sympy

from ..errors import PlanningError, UsageError
from ..replay import move_inputs, replay_moves
from .timing import effort

__all__ = ["ControlRow", "PolishReport", "polish_effort", "INTERVALS_PER_MOVE", "MAX_RK4_STEPS", "CORRECTIONS",
           "DURATION_RANGE"]

INTERVALS_PER_MOVE = 2
MAX_RK4_STEPS = 8
CORRECTIONS = 3
DURATION_RANGE = (0.25, 4.0)
MAX_ITERATIONS = 1000
#: at least this many intervals in all (a plan of few moves gets more per move)
MIN_INTERVALS = 40
#: a coordinate a field is singular in stays within the plan's range widened by this fraction of it
SINGULAR_MARGIN = 0.1


@dataclass
class ControlRow:
    """One row of a polished controls.csv: the inputs ``values`` ((input, value), ...) of stratum
    ``stratum`` held together for ``duration``."""

    segment: int
    iteration: int
    stratum: str
    values: tuple
    duration: float
    profile: str = "constant"


@dataclass
class PolishReport:
    kept: bool
    reason: str  # why the polished plan was kept or not
    effort_before: float
    effort: float | None  # the polished plan's effort (None when IPOPT found none)
    error: float | None  # its replayed error to the goal
    status: str  # IPOPT's return status of the last solve
    intervals: int
    corrections: int
    seconds: float

    def as_dict(self) -> dict:
        return asdict(self)


def _casadi():
    try:
        import casadi
    except ImportError:
        raise UsageError("--optimize effort needs CasADi: pip install 'stratplan[optimize]' (or pip install casadi)") from None
    return casadi


def _translator(ca, symbols):
    """sympy expression -> CasADi expression, node by node over the whitelisted functions (no code
    is generated), shared subexpressions translated once."""
    functions = {sympy.sin: ca.sin, sympy.cos: ca.cos, sympy.tan: ca.tan, sympy.asin: ca.asin, sympy.acos: ca.acos,
                 sympy.atan: ca.atan, sympy.atan2: ca.atan2, sympy.sinh: ca.sinh, sympy.cosh: ca.cosh,
                 sympy.tanh: ca.tanh, sympy.exp: ca.exp, sympy.log: ca.log, sympy.Abs: ca.fabs, sympy.sign: ca.sign}
    memo = dict(symbols)

    def tr(e):
        if e in memo:
            return memo[e]
        if e.is_Number or e.is_NumberSymbol:
            out = float(e)
        elif e.is_Add:
            out = sum((tr(a) for a in e.args[1:]), tr(e.args[0]))
        elif e.is_Mul:
            out = tr(e.args[0])
            for a in e.args[1:]:
                out = out * tr(a)
        elif e.is_Pow:
            b, p = e.args
            out = tr(b) ** (int(p) if p.is_Integer else float(p))
        elif e.func in functions:
            out = functions[e.func](*[tr(a) for a in e.args])
        else:
            raise PlanningError(f"--optimize effort cannot translate {type(e).__name__} for CasADi")
        memo[e] = out
        return out

    return tr


def _singular_coordinates(fields, symbols) -> set:
    """Indices of the coordinates a field is singular in: inside tan, log, sqrt, asin, acos, atan2
    or a base raised to a negative or fractional power (``tan(phi)``: phi)."""
    singular = (sympy.tan, sympy.log, sympy.asin, sympy.acos, sympy.atan2)
    out = set()
    for f in fields:
        for e in f:
            for node in sympy.preorder_traversal(e):
                if node.func in singular or (node.is_Pow and not (node.args[1].is_Integer and node.args[1] >= 0)):
                    out |= {symbols.index(s) for s in node.free_symbols if s in symbols}
    return out


def _phases(moves):
    """[(segment, stratum, [moves])]: consecutive moves on one stratum of one segment."""
    return [(seg, st, list(g)) for (seg, st), g in itertools.groupby(moves, key=lambda m: (m.segment, m.stratum))]


class _Problem:
    """The NLP over w = [vec(X), vec(U), tau] and its bounds; :meth:`solve` runs IPOPT."""

    def __init__(self, ca, result, K, max_rk4_steps, cpu_time):
        robot, problem = result.robot, result.problem
        self.ca, self.robot, self.problem = ca, robot, problem
        inputs = list(robot.inputs)
        n, m = robot.n, len(inputs)
        phases = _phases(result.moves)
        K = max(K, -(-MIN_INTERVALS // len(result.moves)))
        self.K = K
        base, phase_of, stratum_of, seg_of = [], [], [], []
        for p, (seg, st, group) in enumerate(phases):
            for mv in group:
                base += [mv.duration / K] * K
                phase_of += [p] * K
                stratum_of += [st] * K
                seg_of += [seg] * K
        N, P = len(base), len(phases)
        self.N, self.n, self.m, self.P, self.inputs = N, n, m, P, inputs
        # built in MX around small SX functions mapped over the intervals (quick to build), then
        # expanded to SX for IPOPT (quick derivatives)
        X, U, tau = ca.MX.sym("X", n, N + 1), ca.MX.sym("U", m, N), ca.MX.sym("tau", P)
        scale = np.zeros((N, P))
        scale[np.arange(N), phase_of] = base
        h = ca.mtimes(ca.DM(scale), tau)
        xs = ca.SX.sym("x", n)
        tr = _translator(ca, {s: xs[i] for i, s in enumerate(robot.x)})
        self.base, self.phase_of, self.stratum_of, self.seg_of = base, phase_of, stratum_of, seg_of
        w0 = self.guess(result.moves, K)
        X0, U0, _ = self._columns(w0)
        steps, self.rk4_steps = _choose_steps(ca, robot, sorted(set(stratum_of)), tr, xs, inputs, X0, U0, base,
                                              stratum_of, problem.tol, max_rk4_steps)
        order, nexts = [], []
        for name, F in steps.items():
            idx = [i for i in range(N) if stratum_of[i] == name]
            nexts.append(F.map(len(idx))(X[:, idx], U[:, idx], h[idx].T))
            order += idx
        g_eq = [ca.vec(X[:, [i + 1 for i in order]] - ca.horzcat(*nexts))]
        g_pos = []
        starts = np.cumsum([0] + [len(grp) * K for _, _, grp in phases])
        for c, e in robot.contacts.items():
            fc = ca.Function(f"c_{c}", [xs], [tr(e)])
            down = [int(starts[p]) for p, (_, st, _) in enumerate(phases) if c in robot.stratum(st).contacts]
            free = [j for p, (_, st, _) in enumerate(phases) if c not in robot.stratum(st).contacts
                    for j in range(int(starts[p]) + 1, int(starts[p + 1]) + 1)]
            if down:
                g_eq.append(fc.map(len(down))(X[:, down]).T)
            if free:
                g_pos.append(fc.map(len(free))(X[:, free]).T)
        # the time: per segment for a path, in total for a goal
        self.path_task = bool(problem.path_exprs)
        lengths = np.array([sum(mv.duration for mv in grp) for _, _, grp in phases])
        for s in (sorted(set(seg_of)) if self.path_task else [None]):
            mask = np.array([s is None or seg == s for seg, _, _ in phases], float)
            g_eq.append(ca.dot(ca.DM(mask * lengths), tau) - float(mask @ lengths))
        eq, pos = ca.vertcat(*g_eq), ca.vertcat(*g_pos) if g_pos else ca.MX(0, 1)
        self.lbg = np.zeros(eq.shape[0] + pos.shape[0])
        self.ubg = np.concatenate([np.zeros(eq.shape[0]), np.full(pos.shape[0], np.inf)])
        objective = ca.dot(h, ca.sum1(U ** 2).T)
        w = ca.vertcat(ca.vec(X), ca.vec(U), tau)
        self.solver = ca.nlpsol("polish", "ipopt", {"x": w, "f": objective, "g": ca.vertcat(eq, pos)},
                                {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
                                 "ipopt.tol": 1e-10, "ipopt.bound_relax_factor": 0.0, "ipopt.constr_viol_tol": min(1e-10, problem.tol * 1e-3),
                                 "ipopt.max_iter": MAX_ITERATIONS, "ipopt.max_cpu_time": max(1.0, cpu_time),
                                 "expand": True})
        self.w0 = w0
        # bounds: states within the limits, inputs within theirs (0 off their stratum), tau in range
        lo_x, hi_x = np.full((n, N + 1), -np.inf), np.full((n, N + 1), np.inf)
        for name, (lo, hi) in problem.limits.items():
            lo_x[robot.state.index(name)], hi_x[robot.state.index(name)] = lo, hi
        # where a field is singular (tan(phi)), stay near where the plan went: RK4 would step over the pole
        fields = [f for name in set(stratum_of) for f in robot.stratum(name).fields]
        states = result.states
        for i in _singular_coordinates(fields, list(robot.x)):
            low, high = states[:, i].min(), states[:, i].max()
            margin = SINGULAR_MARGIN * (high - low)
            lo_x[i], hi_x[i] = np.maximum(lo_x[i], low - margin), np.minimum(hi_x[i], high + margin)
        lo_x[:, 0] = hi_x[:, 0] = problem.start
        lo_u, hi_u = np.zeros((m, N)), np.zeros((m, N))
        for i, name in enumerate(stratum_of):
            for inp in robot.stratum(name).inputs:
                cap = problem.input_limits.get(inp, np.inf)
                lo_u[inputs.index(inp), i], hi_u[inputs.index(inp), i] = -cap, cap
        self.lo_x, self.hi_x, self.lo_u, self.hi_u = lo_x, hi_x, lo_u, hi_u
        # segment ends: where a segment's last interval ends (the goal at the end)
        self.ends = {}
        for i in range(N):
            if i + 1 == N or seg_of[i + 1] != seg_of[i]:
                self.ends[seg_of[i]] = i + 1
        self.phases = phases

    def bounds(self, targets):
        lo_x, hi_x = self.lo_x.copy(), self.hi_x.copy()
        for seg, node in self.ends.items():
            if seg in targets:
                lo_x[:, node] = hi_x[:, node] = targets[seg]
        lo_t, hi_t = np.full(self.P, DURATION_RANGE[0]), np.full(self.P, DURATION_RANGE[1])
        lbw = np.concatenate([lo_x.ravel(order="F"), self.lo_u.ravel(order="F"), lo_t])
        ubw = np.concatenate([hi_x.ravel(order="F"), self.hi_u.ravel(order="F"), hi_t])
        return lbw, ubw

    def guess(self, moves, K):
        """The plan as a point of the NLP: its constant-profile inputs and replayed states."""
        constant = [replace(mv, profile="constant") for mv in moves]
        rep = replay_moves(self.robot, self.problem.start, constant, samples_per_move=K)
        U = np.zeros((self.m, self.N))
        for k, mv in enumerate(moves):
            for name, value in move_inputs(mv):
                U[self.inputs.index(name), k * K:(k + 1) * K] = value
        return np.concatenate([rep.states.T.ravel(order="F"), U.ravel(order="F"), np.ones(self.P)])

    def solve(self, w0, targets):
        lbw, ubw = self.bounds(targets)
        sol = self.solver(x0=np.clip(w0, lbw, ubw), lbx=lbw, ubx=ubw, lbg=self.lbg, ubg=self.ubg)
        return np.asarray(sol["x"]).ravel(), self.solver.stats().get("return_status", "?")

    def _columns(self, w):
        """(X, U, tau) of a point w."""
        n, m, N = self.n, self.m, self.N
        return (w[:n * (N + 1)].reshape((n, N + 1), order="F"),
                w[n * (N + 1): n * (N + 1) + m * N].reshape((m, N), order="F"), w[n * (N + 1) + m * N:])

    def rows(self, w, iteration):
        _, U, tau = self._columns(w)
        out = []
        for i in range(self.N):
            stratum = self.robot.stratum(self.stratum_of[i])
            values = tuple((inp, float(U[self.inputs.index(inp), i])) for inp in stratum.inputs)
            out.append(ControlRow(self.seg_of[i], iteration, stratum.name, values,
                                  float(tau[self.phase_of[i]] * self.base[i])))
        return out


def _rk4(ca, f, xs, us, M):
    """One interval of length h: M RK4 steps of x' = f(x, u), as a Function (x, u, h)."""
    hs = ca.SX.sym("h")
    x, step = xs, hs / M
    for _ in range(M):
        k1 = f(x, us)
        k2 = f(x + step / 2 * k1, us)
        k3 = f(x + step / 2 * k2, us)
        k4 = f(x + step * k3, us)
        x = x + step / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("F", [xs, us, hs], [x])


def _choose_steps(ca, robot, strata, tr, xs, inputs, X, U, base, stratum_of, tol, most):
    """({stratum: its interval Function}, M): the fewest RK4 steps per interval (1, 2, 4, ... up to
    ``most``) whose defects on the plan itself (replayed exactly) sum to at most tol / 10: the
    discretisation error measured where the optimiser starts."""
    us = ca.SX.sym("u", len(inputs))
    rates = {}
    for name in strata:
        stratum = robot.stratum(name)
        rate = ca.SX.zeros(robot.n)
        for j, f in enumerate(stratum.fields):
            rate += ca.vertcat(*[tr(c) for c in f]) * us[inputs.index(stratum.inputs[j])]
        rates[name] = ca.Function("f", [xs, us], [rate])
    M = 1
    while True:
        steps = {name: _rk4(ca, f, xs, us, M) for name, f in rates.items()}
        total = 0.0
        for name, F in steps.items():
            idx = [i for i, s in enumerate(stratum_of) if s == name]
            nxt = np.asarray(F.map(len(idx))(X[:, idx], U[:, idx], np.asarray(base)[None, idx]))
            total += float(np.linalg.norm(X[:, [i + 1 for i in idx]] - nxt, axis=0).sum())
        if total <= tol / 10 or M >= most:
            return steps, M
        M *= 2


def _segment_ends(moves):
    """Index after the last move of each segment."""
    out = {}
    for k, mv in enumerate(moves):
        out[mv.segment] = k + 1
    return out


def polish_effort(result, *, intervals_per_move: int = INTERVALS_PER_MOVE, max_rk4_steps: int = MAX_RK4_STEPS,
                  corrections: int = CORRECTIONS, time_limit: float | None = None):
    """(the polished PlanResult or ``result`` itself, a :class:`PolishReport`). The polished plan
    is kept only when its replay on the true equations ends within tol of the goal (and of each
    segment's end, for a path), stays inside the limits, the contacts and the tube, and costs less
    effort than the plan."""
    started = time.perf_counter()
    before = effort(result.moves)
    budget = result.problem.time_limit if time_limit is None else time_limit

    def report(kept, reason, eff=None, err=None, status="", intervals=0, corr=0):
        return PolishReport(kept, reason, before, eff, err, status, intervals, corr, time.perf_counter() - started)

    if not result.converged:
        return result, report(False, "the plan did not converge; only a converged plan is polished")
    ca = _casadi()
    nlp = _Problem(ca, result, intervals_per_move, max_rk4_steps, budget)
    problem, robot = result.problem, result.robot
    targets = {max(nlp.ends): np.asarray(problem.goal, float)}
    if nlp.path_task:
        reached = replay_moves(robot, problem.start, result.moves, samples_per_move=0)
        ends = _segment_ends(result.moves)
        for seg, k in ends.items():
            if seg != max(nlp.ends):
                targets[seg] = reached.states[k]
    w, aim = nlp.w0, dict(targets)
    best, why, status, err, eff = None, "", "", None, None
    for attempt in range(corrections + 1):
        if time.perf_counter() - started > budget:
            why = f"the time limit of {budget:g} s ran out"
            break
        w, status = nlp.solve(w, aim)
        if status not in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
            why = f"IPOPT did not solve the problem ({status})"
            break
        rows = nlp.rows(w, attempt)
        try:
            rep = replay_moves(robot, problem.start, rows, samples_per_move=result.samples_per_move, check_contacts=True)
        except PlanningError as exc:
            why = f"the polished plan does not replay: {exc}"
            break
        eff = effort(rows)
        ends = _segment_ends(rows)
        per = max(1, result.samples_per_move)
        finals = {seg: rep.states[ends[seg] * per] for seg in targets}
        misses = {seg: finals[seg] - targets[seg] for seg in targets}
        err = float(np.linalg.norm(misses[max(nlp.ends)]))
        worst = max(float(np.linalg.norm(v)) for v in misses.values())
        bad = robot.limit_violation(rep.states, problem.limits)
        if bad is not None:
            why = f"the polished plan leaves a limit ({bad[1]} reaches {bad[2]:.4g})"
            break
        if worst <= problem.tol:
            best = (rows, rep)
            break
        why = f"its replayed error {worst:.3g} stays above tol {problem.tol:g} after {attempt} corrections"
        aim = {seg: aim[seg] - misses[seg] for seg in targets}
    if best is None:
        return result, report(False, why, eff, err, status, nlp.N, attempt)
    rows, rep = best
    polished = copy.copy(result)
    for key in ("_replayed", "_deviation"):
        polished.__dict__.pop(key, None)
    polished.moves, polished.final, polished.error = rows, rep.final, err
    polished._replayed = rep
    if result.tube is not None and polished.max_path_deviation() > result.tube:
        return result, report(False, f"the polished plan leaves the tube ({polished.max_path_deviation():.3g} > "
                              f"{result.tube:.3g})", eff, err, status, nlp.N, attempt)
    if eff >= before:
        return result, report(False, f"no less effort ({eff:.6g} against {before:.6g})", eff, err, status, nlp.N, attempt)
    polished.seconds = dict(result.seconds, optimize=time.perf_counter() - started)
    return polished, report(True, f"effort {before:.6g} -> {eff:.6g}", eff, err, status, nlp.N, attempt)
