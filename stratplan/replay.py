"""Replay of a control sequence on the true stratified equations.

Each move holds one input constant for its duration on its stratum: x' = g_{S, input}(x) u (a
polished row, several: x' = G_S(x) u). Fields
that are constant along their own flow (those that do not depend on the state, among others) are
integrated exactly, other cascades (:mod:`stratplan.model.flows`) by nested spectral quadrature, and the
rest with scipy's DOP853 at tight tolerances. This is the ground truth every plan is judged by.
"""
from __future__ import annotations

import contextvars
import math
import time
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from .errors import PlanningError, UsageError
from .model.flows import profile_time
from .model.robot import CONTACT_TOL


def _solve_ivp():
    """scipy's solve_ivp, imported when a flow first needs it (scipy.integrate takes 0.4 s to import)."""
    from scipy.integrate import solve_ivp

    return solve_ivp


__all__ = ["ReplayResult", "replay_moves", "move_inputs", "RTOL", "ATOL", "MAX_EVALUATIONS"]

RTOL = 1e-12
ATOL = 1e-12
#: field evaluations one move may take before the replay gives up (stiff or exploding fields)
MAX_EVALUATIONS = 200_000


class _Budget(Exception):
    pass


class _OutOfTime(_Budget):
    """The deadline of :func:`integration_deadline` passed during an integration."""


class _Undefined(Exception):
    """The rates of an integration are NaN or infinite where it starts, or at :data:`UNDEFINED_RUN`
    evaluations in a row: the field is not defined there (args: the state)."""


#: evaluations in a row whose rates are not finite before an integration is given up as undefined
#: (a stage of a step may fall outside a field's domain and the step be retried shorter; a move whose
#: start is outside it ran DOP853 through 200,000 evaluations of NaN)
UNDEFINED_RUN = 64


#: perf_counter() time after which counted integrations stop (:func:`integration_deadline`); a
#: context variable, so plans in other threads keep their own deadlines
_DEADLINE = contextvars.ContextVar("stratplan_integration_deadline", default=math.inf)


@contextmanager
def integration_deadline(at: float):
    """Within this block every counted integration stops at ``at`` (time.perf_counter()): a plan's
    time limit is kept inside one stiff flow too, which could take minutes (200,000 evaluations)."""
    token = _DEADLINE.set(min(_DEADLINE.get(), at))
    try:
        yield
    finally:
        _DEADLINE.reset(token)


def past_deadline() -> bool:
    """Whether the deadline of :func:`integration_deadline` has passed (for loops of work that is not
    one counted integration: the P. Hall coordinates on pieces of a path)."""
    return time.perf_counter() > _DEADLINE.get()


def _counted(f, limit=None):
    """f, raising _Budget after ``limit`` calls (default :data:`MAX_EVALUATIONS`, read when called),
    _OutOfTime once the deadline passed (checked at every call), and _Undefined where its rates are
    not finite at the first call or :data:`UNDEFINED_RUN` calls in a row."""
    limit = MAX_EVALUATIONS if limit is None else limit
    calls, undefined = [0], [0]

    def g(t, y):
        calls[0] += 1
        if calls[0] > limit:
            raise _Budget
        if past_deadline():  # every call: one call may take seconds (a large algebra)
            raise _OutOfTime
        r = f(t, y)
        if np.isfinite(r).all():
            undefined[0] = 0
        else:
            undefined[0] += 1
            if calls[0] == 1 or undefined[0] >= UNDEFINED_RUN:
                raise _Undefined(np.array(y, float))
        return r

    return g


def move_inputs(mv) -> tuple:
    """The (input, value) pairs a move drives: one for a planner's move (``input``, ``amplitude``),
    several for a row with ``values`` (the effort polish's rows)."""
    values = getattr(mv, "values", None)
    return tuple(values) if values is not None else ((mv.input, mv.amplitude),)


@dataclass
class ReplayResult:
    final: np.ndarray
    times: np.ndarray  # sample times (absolute, from t0)
    states: np.ndarray  # (samples, n)
    move_index: np.ndarray  # which move each sample belongs to


def replay_moves(robot, start, moves, samples_per_move: int = 0, t0: float = 0.0,
                 check_contacts: bool = False, samples_for=None) -> ReplayResult:
    """Replay moves (objects with ``stratum``, ``input``, ``amplitude``, ``duration``) from ``start``.

    With ``samples_per_move`` > 0 the trajectory is sampled densely (including each move's end);
    ``samples_for(stratum, j)``, when given, says how many samples a move along input j takes (j None
    for a row of several inputs).
    With ``check_contacts`` every move must begin with its stratum's contacts touching (within
    :data:`~stratplan.model.CONTACT_TOL`): a plan that fails it is not physically executable.
    """
    x = np.array(start, dtype=float).ravel()
    if x.shape != (robot.n,):
        raise UsageError(f"the start has {x.size} values for the {robot.n} state coordinates ({', '.join(robot.state)})")
    if not np.all(np.isfinite(x)):
        raise UsageError(f"the start is not finite: {', '.join(f'{k}={v:g}' for k, v in zip(robot.state, x))}")
    times, states, index = [t0], [x.copy()], [0]
    t = t0
    strata = {}
    with np.errstate(all="ignore"):  # a non-finite state is caught below, with the move named
        for k, mv in enumerate(moves):
            if past_deadline():  # a plan's time limit (:func:`integration_deadline`) holds inside a long pass
                raise PlanningError(f"the time limit ran out while replaying move {k + 1}")
            stratum = strata.get(mv.stratum)
            if stratum is None:
                stratum = strata[mv.stratum] = robot.stratum(mv.stratum)
            pairs = move_inputs(mv)
            for name, _ in pairs:
                if name not in stratum.inputs:
                    raise PlanningError(f"move {k + 1}: input {name!r} is not defined on stratum {mv.stratum!r}")
            if check_contacts and stratum.contacts:
                values = robot.contact_values(x)
                off = [c for c in stratum.contacts if abs(values[c]) > CONTACT_TOL]
                if off:
                    raise PlanningError(f"move {k + 1} on stratum {mv.stratum!r} would begin with contact "
                                        f"{off[0]!r} off the ground ({values[off[0]]:.3g}); the plan is not executable")
            dur = float(mv.duration)
            if len(pairs) == 1:
                j, u = stratum.inputs.index(pairs[0][0]), float(pairs[0][1])
                flow, rate = stratum.flows[j], (lambda _t, y, j=j, u=u: u * stratum.field_vector(j, y))
            else:
                j, u = None, 1.0
                w = np.zeros(stratum.m)
                for name, value in pairs:
                    w[stratum.inputs.index(name)] += float(value)
                flow, rate = stratum.combined_flow(w), (lambda _t, y, w=w: stratum.field_matrix(y) @ w)
            count = samples_per_move if samples_for is None else samples_for(stratum, j)
            ts = np.linspace(0.0, dur, count + 1)[1:] if count else np.array([dur])
            profile = getattr(mv, "profile", "constant")
            sample_times, ts = ts, (profile_time(profile, ts, dur) if profile != "constant" else ts)
            xs = flow.flow(x, u, dur, ts) if flow is not None else None
            if xs is None:
                try:
                    sol = _solve_ivp()(_counted(rate), (0.0, dur), x, method="DOP853", rtol=RTOL, atol=ATOL, t_eval=ts)
                except _OutOfTime:
                    raise PlanningError(f"the time limit ran out while replaying move {k + 1} "
                                        f"({_label(mv, pairs)}): the field is stiff there") from None
                except _Undefined as exc:
                    where = ", ".join(f"{n}={v:.4g}" for n, v in zip(robot.state, exc.args[0]))
                    raise PlanningError(f"replay of move {k + 1} ({_label(mv, pairs)}) meets a state where the field "
                                        f"is not defined ({where}): its rate is NaN or infinite there. Try more "
                                        "--segments or another path") from None
                except _Budget:
                    raise PlanningError(f"replay of move {k + 1} ({_label(mv, pairs)}) needs more than "
                                        f"{MAX_EVALUATIONS} field evaluations: the field is stiff or blows up there. "
                                        "Try more --segments or another path") from None
                xs = sol.y.T if sol.success else np.full((len(ts), len(x)), np.nan)
            if not np.isfinite(xs).all():
                raise PlanningError(f"replay of move {k + 1} ({_label(mv, pairs)}) gives NaN or overflow; the "
                                    "field is not defined along the move. Try more --segments or another path")
            x = xs[-1].copy()
            times.extend(t + sample_times)
            states.extend(xs)
            index.extend([k] * len(ts))
            t += dur
    return ReplayResult(x, np.array(times), np.array(states), np.array(index))


def _label(mv, pairs) -> str:
    return ", ".join(f"{mv.stratum}.{name} = {float(value):.6g}" for name, value in pairs)
