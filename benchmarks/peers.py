"""The peers: CasADi + IPOPT (direct multiple shooting, RK4) and python-control's solve_ocp.

Both solve minimum-effort problems with an exact terminal constraint from the same start to the
same goal (and through the same segment targets) as stratplan, over the same total time. Stratified
robots get stratplan's sequence of strata as a fixed mode schedule: per phase the stratum's inputs
and the phase's duration are free (durations within [1/4, 4] of stratplan's, summing to the same
time per segment), each phase must begin with its stratum's contacts on the ground, and the state is
continuous across phases. The robot's fields come from the same robot file (sympy expressions
translated to CasADi symbols).
"""
from __future__ import annotations

import itertools
import math
import time
import warnings
from types import SimpleNamespace

import numpy as np
import sympy

from common import Piece


def available(name: str) -> bool:
    try:
        __import__({"casadi": "casadi", "python-control": "control"}[name])
        return True
    except ImportError:
        return False


def mode_schedule(result):
    """stratplan's plan as phases: [(segment, stratum, duration)], consecutive moves on one stratum
    within one segment merged."""
    out = []
    for (seg, stratum), group in itertools.groupby(result.moves, key=lambda m: (m.segment, m.stratum)):
        out.append((seg, stratum, sum(m.duration for m in group)))
    return out


# ---- CasADi ---------------------------------------------------------------------------------------
def _casadi_functions(robot, strata):
    """Per stratum, CasADi functions f(x, u) = G_S(x) u and c(x) = its contacts."""
    import casadi as ca

    x = ca.SX.sym("x", robot.n)
    funcs = {"cos": ca.cos, "sin": ca.sin, "tan": ca.tan, "exp": ca.exp, "log": ca.log, "sqrt": ca.sqrt,
             "atan": ca.atan, "atan2": ca.atan2, "asin": ca.asin, "acos": ca.acos, "sinh": ca.sinh,
             "cosh": ca.cosh, "tanh": ca.tanh, "Abs": ca.fabs, "pi": math.pi, "E": math.e}
    args = list(robot.x)

    def translate(exprs):
        fn = sympy.lambdify(args, list(exprs), modules=[funcs])
        return ca.vertcat(*[ca.SX(v) if isinstance(v, (int, float)) else v for v in fn(*[x[i] for i in range(robot.n)])])

    out = {}
    for name in strata:
        s = robot.stratum(name)
        u = ca.SX.sym("u", s.m)
        G = sympy.Matrix.hstack(*s.fields)
        rows = [translate(G.row(i)) for i in range(robot.n)]
        rhs = ca.vertcat(*[ca.dot(r, u) for r in rows])
        f = ca.Function(f"f_{name}", [x, u], [rhs])
        c = ca.Function(f"c_{name}", [x], [translate([robot.contacts[k] for k in s.contacts])]) if s.contacts else None
        out[name] = (s.m, f, c)
    return out


class CasadiPeer:
    """Builds the NLP once per (task, grid); :meth:`solve` is what is timed."""

    def __init__(self, robot, problem, schedule, intervals_per_unit: float, bounds=(), seed: int = 0,
                 waypoints: bool = True):
        """``waypoints=False``: only the goal is a target (all phases one segment), as the polish
        of ``--optimize effort`` treats a goal task."""
        import casadi as ca

        t = time.perf_counter()
        if not waypoints:
            schedule = [(1, stratum, d) for _, stratum, d in schedule]
            problem = SimpleNamespace(segments=1, goal=problem.goal, start=problem.start)
        self.robot, self.schedule = robot, schedule
        fns = _casadi_functions(robot, sorted({s for _, s, _ in schedule}))
        opti = ca.Opti()
        rng = np.random.default_rng(seed)
        targets = {}
        n_seg = problem.segments
        for k in range(1, n_seg + 1):
            targets[k] = np.asarray(problem.goal if k == n_seg else problem.path.point(k / n_seg), float)
        starts = {1: np.asarray(problem.start, float)}
        for k in range(2, n_seg + 1):
            starts[k] = targets[k - 1]
        seg_time = {}
        for seg, _, d in schedule:
            seg_time[seg] = seg_time.get(seg, 0.0) + d
        self.phases = []
        objective = 0
        x_prev = None
        elapsed = {seg: 0.0 for seg in seg_time}
        durations = {seg: [] for seg in seg_time}
        for p, (seg, stratum, d) in enumerate(schedule):
            m, f, c = fns[stratum]
            K = max(2, int(math.ceil(intervals_per_unit * d)))
            X = opti.variable(robot.n, K + 1)
            U = opti.variable(m, K)
            T = opti.variable()
            opti.subject_to(opti.bounded(0.25 * d, T, 4.0 * d))
            opti.set_initial(T, d)
            durations[seg].append(T)
            h = T / K
            for k in range(K):
                xk, uk = X[:, k], U[:, k]
                k1 = f(xk, uk)
                k2 = f(xk + h / 2 * k1, uk)
                k3 = f(xk + h / 2 * k2, uk)
                k4 = f(xk + h * k3, uk)
                opti.subject_to(X[:, k + 1] == xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4))
                objective = objective + h * ca.sumsqr(uk)
            for name, low, high in bounds:
                opti.subject_to(opti.bounded(low, X[robot.state.index(name), :], high))
            opti.subject_to(X[:, 0] == (starts[1] if x_prev is None else x_prev))
            if c is not None:
                opti.subject_to(c(X[:, 0]) == 0)
            # initial guess: straight from the segment's start to its target, small random inputs
            a0, a1 = elapsed[seg] / seg_time[seg], (elapsed[seg] + d) / seg_time[seg]
            s = np.linspace(a0, a1, K + 1)
            opti.set_initial(X, np.outer(starts[seg], 1 - s) + np.outer(targets[seg], s))
            opti.set_initial(U, 0.1 * rng.standard_normal((m, K)))
            elapsed[seg] += d
            last_of_segment = p + 1 == len(schedule) or schedule[p + 1][0] != seg
            if last_of_segment:
                opti.subject_to(X[:, K] == targets[seg])
                opti.subject_to(sum(durations[seg]) == seg_time[seg])
            x_prev = X[:, K]
            self.phases.append((stratum, K, X, U, T))
        opti.minimize(objective)
        opti.solver("ipopt", {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes"},
                    {"tol": 1e-12, "constr_viol_tol": 1e-12, "max_iter": 3000})
        self.opti = opti
        self.intervals = sum(K for _, K, _, _, _ in self.phases)
        self.build_seconds = time.perf_counter() - t

    def solve(self):
        """(pieces, one per grid interval; True), or raise RuntimeError when IPOPT fails."""
        try:
            sol = self.opti.solve()
        except RuntimeError as exc:
            raise RuntimeError(f"IPOPT: {self.opti.stats().get('return_status', exc)}") from None
        out = []
        for stratum, K, _, U, T in self.phases:
            u = np.atleast_2d(sol.value(U)).reshape(-1, K)
            h = float(sol.value(T)) / K
            out.extend(Piece(stratum, h, u[:, k], u[:, k]) for k in range(K))
        return out, True


# ---- python-control --------------------------------------------------------------------------------
class PythonControlPeer:
    """``control.optimal.solve_ocp`` on a one-stratum task: collocation (its default method for
    such problems is shooting, which failed to converge on the unicycle), SLSQP, inputs on
    ``intervals`` + 1 time points, linear in between."""

    def __init__(self, robot, problem, duration: float, intervals: int, bounds=(), seed: int = 0):
        import control as ct
        import control.optimal as opt

        t = time.perf_counter()
        (stratum,) = robot.strata
        self.stratum = stratum
        G = stratum.field_matrix

        def update(_t, x, u, _params):
            return G(x) @ u

        self.sys = ct.nlsys(update, None, states=robot.n, inputs=stratum.m, outputs=robot.n)
        self.timepts = np.linspace(0.0, duration, intervals + 1)
        self.x0 = np.asarray(problem.start, float)
        goal = np.asarray(problem.goal, float)
        self.cost = opt.quadratic_cost(self.sys, None, np.eye(stratum.m))
        self.terminal = [opt.state_range_constraint(self.sys, goal, goal)]
        self.constraints = []
        if bounds:
            low, high = np.full(robot.n, -np.inf), np.full(robot.n, np.inf)
            for name, lo, hi in bounds:
                low[robot.state.index(name)], high[robot.state.index(name)] = lo, hi
            self.constraints = [opt.state_range_constraint(self.sys, low, high)]
        self.guess = 0.1 * np.random.default_rng(seed).standard_normal((stratum.m, intervals + 1))
        self.intervals = intervals
        self.build_seconds = time.perf_counter() - t

    def solve(self):
        import control.optimal as opt

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = opt.solve_ocp(self.sys, self.timepts, self.x0, self.cost, terminal_constraints=self.terminal,
                                trajectory_constraints=self.constraints or None, initial_guess=self.guess,
                                trajectory_method="collocation",
                                minimize_method="SLSQP", minimize_options={"maxiter": 300}, print_summary=False)
        u = np.atleast_2d(res.inputs)
        dt = np.diff(self.timepts)
        pieces = [Piece(self.stratum.name, float(dt[k]), u[:, k], u[:, k + 1]) for k in range(len(dt))]
        return pieces, bool(res.success)
