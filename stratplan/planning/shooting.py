"""Newton's method on the end-point map of a pass's moves (a shooting correction of their amplitudes).

A pass is a word of moves: x_M = phi_M o ... o phi_1 (x_0), phi_k the flow of the field g_k (input
j_k of its stratum) for time a_k (the move's amplitude, its input held for unit time). The end state
is an analytic function of the amplitudes, and

    d x_M / d a_k = D(phi_M o ... o phi_{k+1})(x_k) g_k(x_k),

the field at the end of move k carried to the end by the variational equations of the moves after
it. Solving x_M(a) = target by Newton's method from the amplitudes the P. Hall pass gave (minimum-norm
steps, a line search on the true replay) corrects a pass that lands off its target where the aim
correction (:mod:`.aiming`) cannot: the map from an aim to the state reached is only Hoelder near a
short step (a bracket of degree d asks moves of size step^(1/d)), the map from amplitudes is smooth.
The car with two trailers (degree-5 brackets) to theta2 = 0.2 ended "at this pace" 0.196 away
after 3,340 moves; with its passes corrected it converges in 553 (docs/method.md, rule 2b).

The variational equations are those of a fixed-step RK4 of each flow, differenced centrally (every
move along one field, and each with its 2n perturbed starts, in one evaluation of the field): a
Jacobian good to several digits, so the steps converge linearly at about that rate once close, while
every miss is measured by the true replay.
Moves that change a contact's value (lowering, lifting, a swing) keep their amplitudes: a foot must
still land where the pass put it down.
"""
from __future__ import annotations

import numpy as np

from ..errors import PlanningError
from ..replay import past_deadline, replay_moves

__all__ = ["correct_amplitudes", "end_point_jacobian", "SHOT_RATIO", "SHOT_RATIO_AFTER", "SHOT_REPLAYS",
           "SHOT_REPLAYS_CONVERGING", "CONVERGING", "SHOT_PATIENCE", "RK4_STEP"]

#: the walk (:mod:`.refinement`) corrects a pass's moves only when it lands within this many times its
#: step of its target ...
SHOT_RATIO = 10.0
#: ... or this many when the last pass it kept in the segment was corrected from a miss of over half
#: SHOT_RATIO times its step (the first such pass also forgets the steps rejected before it: they
#: were judged by the narrower gate)
SHOT_RATIO_AFTER = 30.0

#: replays (trial passes) of one correction ...
SHOT_REPLAYS = 12
#: ... and up to this many while its last step kept cut the miss at least :data:`CONVERGING` times
SHOT_REPLAYS_CONVERGING = 20
#: (the factor by which a step kept cut the miss, for SHOT_REPLAYS_CONVERGING)
CONVERGING = 4.0
#: a correction gives up when it has not halved the miss after this many steps kept
SHOT_PATIENCE = 3
#: a correction gives up after this many steps thrown away in a row
SHOT_REJECTS = 3
#: a step earning less than this fraction of the reduction of the miss J predicted is thrown away ...
POOR = 0.1
#: ... and one earning more than this grows the trust region
GOOD = 0.75
#: the first trust radius: no move changed by more than this fraction of the largest (or of 1)
SHOT_TRUST = 0.25
#: the longest RK4 step of the variational equations, in the distance the state moves at its start
RK4_STEP = 0.1
#: ... in at most this many steps
MAX_RK4_STEPS = 4000
#: the relative size of the perturbations the variational equations are differenced with
DIFFERENCE = 1e-7


def _flow_jacobians(field_many, X0, times, straight=False):
    """The derivatives by the start of the flows of g for ``times[k]`` from the rows ``X0[k]``,
    shape (K, n, n), by one RK4 of every start's 2n perturbations at once, differenced centrally
    (``straight``: g is constant along its flow, whose derivative is then I + a Dg, differenced in
    one evaluation). Forward differences were off by h |g''| / 2: 1.5e-3 of a column after a
    steering of 1.5 rad, where tan'' is 5,600."""
    K, n = X0.shape
    h = DIFFERENCE * np.maximum(1.0, np.abs(X0).max(axis=1))
    X = np.repeat(X0[:, None, :], 2 * n, axis=1)
    offsets = h[:, None, None] * np.eye(n)[None, :, :]
    X[:, :n, :] += offsets
    X[:, n:, :] -= offsets
    X = X.reshape(K * 2 * n, n)

    def central(ends):  # the derivatives from the ends of the 2n perturbed starts
        ends = ends.reshape(K, 2 * n, n)
        return np.transpose((ends[:, :n, :] - ends[:, n:, :]) / (2 * h[:, None, None]), (0, 2, 1))

    if straight:
        return central(X + np.repeat(times, 2 * n)[:, None] * field_many(X))
    # the longest way a move goes at its start's rate, in steps of RK4_STEP (of state, not of time)
    way = float(np.nanmax(np.abs(times) * np.abs(field_many(X0)).max(axis=1), initial=0.0))
    steps = int(min(max(2, np.ceil(way / RK4_STEP)), MAX_RK4_STEPS))
    dt = np.repeat(times / steps, 2 * n)[:, None]
    for step in range(steps):
        if step % 16 == 15 and past_deadline():
            return None
        k1 = field_many(X)
        k2 = field_many(X + 0.5 * dt * k1)
        k3 = field_many(X + 0.5 * dt * k2)
        k4 = field_many(X + dt * k3)
        X = X + (dt / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    return central(X)


def end_point_jacobian(robot, states, moves, free):
    """d x_M / d a_k for the moves k in ``free`` (columns in that order): ``states[k]`` is the state
    before move k (``states[M]`` the end, the true replay's), each move of unit duration. The flows'
    derivatives are found for all the moves along one field at once. None once the deadline of the
    replay's integrations (:func:`.replay.integration_deadline`) has passed."""
    n, M = robot.n, len(moves)
    first = min(free)
    groups = {}
    for k in range(first + 1, M):
        groups.setdefault((moves[k].stratum, moves[k].input), []).append(k)
    fields, straight = {}, {}
    for key in set(groups) | {(moves[k].stratum, moves[k].input) for k in free}:
        s = robot.stratum(key[0])
        i = s.inputs.index(key[1])
        fields[key] = (lambda X, s=s, i=i: s.field_values(i, X))
        straight[key] = s.flows[i] is not None and s.flows[i].straight  # constant along its own flow
    D = np.empty((M, n, n))
    with np.errstate(all="ignore"):
        for key, ks in groups.items():
            Dk = _flow_jacobians(fields[key], states[ks], np.array([float(moves[k].amplitude) for k in ks]),
                                 straight[key])
            if Dk is None:
                return None
            D[ks] = Dk
    P = np.eye(n)  # d x_M / d x_{k+1}
    columns = {}
    wanted = set(free)
    for k in range(M - 1, first - 1, -1):
        if k in wanted:
            columns[k] = P @ fields[(moves[k].stratum, moves[k].input)](states[k + 1][None, :])[0]
        if k > first:
            P = P @ D[k]
    return np.column_stack([columns[k] for k in free])


def _free_moves(robot, states, moves):
    """The moves whose amplitudes may change: one input each, no contact's value changed."""
    if not robot.contacts:
        return list(range(len(moves)))
    values = [np.array(list(robot.contact_values(x).values())) for x in states]
    scale = 1e-12 * max(1.0, float(np.abs(states).max()))
    return [k for k in range(len(moves)) if np.abs(values[k + 1] - values[k]).max(initial=0.0) <= scale]


def _field_lengths(robot, states, moves, free):
    """For the moves k in ``free``, the length of their input's field where the first move along
    it starts: an amplitude times it is the distance the move goes, in the state's units, whatever
    the units of the input (the convention of the fictitious inputs,
    :meth:`.ExtendedSystem.column_scales`). 1 where a field vanishes (its moves go nowhere, and
    their columns of the Jacobian are 0)."""
    norms = {}
    with np.errstate(all="ignore"):
        for k in free:
            key = (moves[k].stratum, moves[k].input)
            if key not in norms:
                s = robot.stratum(key[0])
                norm = float(np.linalg.norm(s.field_values(s.inputs.index(key[1]), states[k][None, :])))
                norms[key] = norm if np.isfinite(norm) and norm > 0 else 1.0
    return np.array([norms[(moves[k].stratum, moves[k].input)] for k in free])


def _replayed(robot, x, moves):
    try:
        return replay_moves(robot, x, moves).states
    except PlanningError:
        return None


def correct_amplitudes(robot, x, moves, target, want: float, renamed, count=None, states=None, full_output=False):
    """Gauss-Newton on the amplitudes of ``moves`` (PlannedMoves of unit duration, from x), in a
    trust region, until their replay ends within ``want`` of ``target``. ``renamed(moves,
    amplitudes)`` makes the moves with new amplitudes; ``count()`` is called before each replay (the
    walk's trial passes). Each step is the least-norm solution of J d = -F cut to the radius, d the
    changes of the moves' distances (amplitude times its field's length where the first move along
    it starts: the same steps whatever the units of the inputs, :func:`_field_lengths`); a step
    whose replayed miss shrinks by less than :data:`POOR` of what J predicted is thrown away and the
    radius quartered, one that earns over :data:`GOOD` of it doubles the radius. Returns the
    corrected moves, or None when :data:`SHOT_REPLAYS` replays do not get there (up to
    :data:`SHOT_REPLAYS_CONVERGING` while the last step kept cut the miss :data:`CONVERGING` times: a
    correction one replay short of Newton's quadratic end is not thrown away), the miss has not
    halved after :data:`SHOT_PATIENCE` steps kept, :data:`SHOT_REJECTS` steps in a row were thrown
    away (a replay that fails is one), or a Jacobian is not finite (the
    caller checks the limits and the tube on the moves it gets). ``states``: the replayed states at
    the start and at each move's end, when the caller has them; ``full_output``: return (the moves,
    those states of their replay) instead of the moves."""
    states = _replayed(robot, x, moves) if states is None else states
    if states is None or not moves:
        return None
    free = _free_moves(robot, states, moves)
    if not free:
        return None
    amplitudes = np.array([float(m.amplitude) for m in moves])
    lengths = _field_lengths(robot, states, moves, free)  # steps are taken in the moves' distances
    F = states[-1] - target
    start = miss = float(np.linalg.norm(F))
    with np.errstate(over="ignore"):  # a field of length 1e300: a radius of inf, not numpy's warning
        radius = SHOT_TRUST * max(1.0, float(np.abs(amplitudes[free] * lengths).max()))
    J, kept, rejected, replays, converging = None, 0, 0, 0, False
    while not miss <= want and replays < (SHOT_REPLAYS_CONVERGING if converging else SHOT_REPLAYS):  # NaN: on
        if kept == SHOT_PATIENCE and miss > 0.5 * start:
            return None
        if J is None:
            J = end_point_jacobian(robot, states, moves, free)
            if J is None or not (np.all(np.isfinite(J)) and np.all(np.isfinite(F))):
                return None
            newton = np.linalg.lstsq(J / lengths, -F, rcond=1e-10)[0]  # in distances: least-norm
        d = newton if np.abs(newton).max() <= radius else newton * (radius / np.abs(newton).max())
        predicted = miss - float(np.linalg.norm(F + J @ (d / lengths)))
        trial = amplitudes.copy()
        trial[free] += d / lengths
        trial_moves = renamed(moves, trial)
        if count is not None:
            count()
        replays += 1
        trial_states = _replayed(robot, x, trial_moves)
        with np.errstate(all="ignore"):
            F_new = trial_states[-1] - target if trial_states is not None else None
            new = float(np.linalg.norm(F_new)) if F_new is not None and np.all(np.isfinite(F_new)) else np.inf
        gain = (miss - new) / predicted if predicted > 0 else -1.0
        converging = new * CONVERGING <= miss  # NaN: not
        if not new < miss or gain < POOR:
            radius = np.abs(d).max() / 4
            rejected += 1
            if rejected == SHOT_REJECTS:
                return None
            continue
        rejected = 0
        if gain > GOOD and np.abs(d).max() >= 0.99 * radius:
            radius *= 2
        amplitudes, moves, states, F, miss, J, kept = trial, trial_moves, trial_states, F_new, new, None, kept + 1
    if not miss <= want:
        return None
    return (moves, states) if full_output else moves
