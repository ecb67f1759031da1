"""Moves between strata: lowering lifted contacts at the start, lifting them at the goal, and the
clearance that makes a swing on a higher stratum happen in the air (issue 4).

A contact is lowered or lifted along a field of the stratum the robot is on (its "lift field":
the input whose field changes the contact expression most). Clearance moves wrap each run of moves
on a higher stratum: lift the contacts that are free there, swing, put them down. They leave the
body's motion unchanged when the lift field commutes with the fields of the run, which is checked;
where it does not, no clearance is added and a note says so.
"""
from __future__ import annotations

import numpy as np
import sympy

from ..lie.brackets import _sample_points, bracket_is_zero, jacobian
from ..errors import PlanningError, UsageError
from ..model.compile import compile_vector

__all__ = ["lift_input", "lower_contacts", "lift_to", "add_clearance", "DEFAULT_CLEARANCE"]

DEFAULT_CLEARANCE = 0.05


def _cache(robot):
    return robot.__dict__.setdefault("_transition_cache", {})


def lift_input(robot, stratum, contact):
    """(input index, d contact / d amplitude as a function of x, constant?) of the stratum's input
    that moves the contact, or None. Prefers fields with a constant rate and few components."""
    key = ("lift", stratum.name, contact)
    cache = _cache(robot)
    if key not in cache:
        c = robot.contacts[contact]
        grad = jacobian([c], robot.x)
        best = None
        for j, g in enumerate(stratum.fields):
            rate = sympy.expand((grad * g)[0])
            if rate == 0:
                continue
            constant = not (rate.free_symbols & set(robot.x))
            score = (not constant, sum(1 for e in g if e != 0))
            if best is None or score < best[0]:
                best = (score, j, rate, constant)
        cache[key] = None if best is None else (best[1], compile_vector([best[2]], robot.x), best[3])
    return cache[key]


def _typical_rate(robot, stratum, contact, rate_fn) -> float:
    """The root mean square of a lift field's rate of the contact over the zero tests' sample points
    (where finite; 1 where it is nowhere)."""
    key = ("typical", stratum.name, contact)
    cache = _cache(robot)
    if key not in cache:
        with np.errstate(all="ignore"):
            r = np.asarray(rate_fn.many(np.asarray(_sample_points(robot.n), float)), float).ravel()
        r = np.abs(r[np.isfinite(r)])
        top = float(r.max(initial=0.0))
        cache[key] = top * float(np.sqrt(np.mean((r / top) ** 2))) if top > 0 else 1.0
    return cache[key]


def _commutes(robot, stratum, i, j):
    key = ("comm", stratum.name, min(i, j), max(i, j))
    cache = _cache(robot)
    if key not in cache:
        cache[key] = i == j or bracket_is_zero(stratum.fields[i], stratum.fields[j], robot.x, robot.cache, key)
    return cache[key]


def _settle(robot, stratum, j, x, contact, replay_one):
    """Amplitude a of input j on the stratum with contact(flow(a, x)) = 0 (secant iterations)."""
    c_fn = compile_vector([robot.contacts[contact]], robot.x)
    _, rate_fn, constant = lift_input(robot, stratum, contact)
    c0 = float(c_fn(x)[0, 0])
    rate = float(rate_fn(x)[0, 0])
    if not (np.isfinite(rate) and rate != 0.0):
        if constant:
            raise PlanningError(f"cannot bring contact {contact!r} to 0 along {stratum.name}.{stratum.inputs[j]}: "
                                "that field does not move it")
        rate = 1.0  # the field does not move the contact at x: a first secant step of unit rate
    a = -c0 / rate
    if constant:
        return a
    prev_a, prev_c = 0.0, c0
    for _ in range(40):
        ca = float(c_fn(replay_one(stratum.name, stratum.inputs[j], a, x))[0, 0])
        if abs(ca) < 1e-13:
            return a
        if ca == prev_c:
            break
        a, prev_a, prev_c = a - ca * (a - prev_a) / (ca - prev_c), a, ca
    raise PlanningError(f"cannot bring contact {contact!r} to 0 along {stratum.name}.{stratum.inputs[j]}; "
                        "check the contact expression and the stratum's fields")


def _descend(robot, x, target_contacts, replay_one, what):
    """Moves that put down, one after another, the contacts of ``target_contacts`` that are lifted
    at x, each on the stratum of the contacts touching at that moment. Returns (moves, x)."""
    moves = []
    x = np.array(x, float)
    while True:
        touching = robot.touching(x)
        lifted = sorted(set(target_contacts) - touching)
        if not lifted:
            return moves, x
        stratum = robot.stratum_with(touching)
        if stratum is None:
            raise PlanningError(f"{what} has contacts {', '.join(sorted(touching)) or 'none'} touching, "
                                "which no stratum of the robot allows")
        for contact in lifted:
            found = lift_input(robot, stratum, contact)
            if found is not None:
                break
        else:
            raise PlanningError(f"{what}: no input of stratum {stratum.name} moves the lifted contacts "
                                f"{', '.join(lifted)}; add a lift field there")
        j = found[0]
        a = _settle(robot, stratum, j, x, contact, replay_one)
        moves.append((stratum.name, stratum.inputs[j], a))
        x = replay_one(stratum.name, stratum.inputs[j], a, x)
        if abs(robot.contact_values(x)[contact]) > 1e-10:
            raise PlanningError(f"{what}: lowering contact {contact!r} did not reach 0")
        x[np.abs(x) < 1e-15] = 0.0


def lower_contacts(robot, x, bottom, replay_one):
    """Moves from x down onto the bottom stratum (every bottom contact touching), and the state reached."""
    return _descend(robot, x, bottom.contacts, replay_one, "the start")


def lift_to(robot, goal, bottom, replay_one):
    """The goal's foot point on the bottom stratum and the moves that lift from it to the goal."""
    down, low = _descend(robot, goal, bottom.contacts, replay_one, "the goal")
    up = [(s, i, -a) for s, i, a in reversed(down)]
    return low, up


def clearance_within_limits(robot, limits: dict, clearance: float, given: bool, notes) -> float:
    """The clearance, at most what the limits allow a contact that is one limited coordinate (h1 <= 0.04
    caps the lift of contact h1): a clearance given above it is an input error; the default is lowered
    to half of it, and a note says so."""
    room = {}
    for contact, expr in robot.contacts.items():
        name = str(expr)
        if name in limits and name in robot.state:
            room[contact] = (name, float(limits[name][1]))
    if not room or clearance <= min(high for _, high in room.values()):
        return clearance
    contact, (name, high) = min(room.items(), key=lambda item: item[1][1])
    if given:
        raise UsageError(f"--clearance {clearance:g} lifts contact {contact} above its limit {name} <= {high:g}: "
                         f"give --clearance {max(high, 0.0):g} or less (0 disables the lift)")
    lowered = max(high, 0.0) / 2
    notes.add(f"clearance lowered from the default {clearance:g} to {lowered:g}: the limit {name} <= {high:g} "
              f"caps the lift of contact {contact}")
    return lowered


def add_clearance(robot, bottom, step, x, clearance, notes):
    """Wrap each run of moves on a higher stratum with lifting its free contacts by ``clearance``
    (in the units of the contact expression) before and putting them down after."""
    if not clearance:
        return step
    out, k = [], 0
    while k < len(step):
        name = step[k][0]
        end = k
        while end < len(step) and step[end][0] == name:
            end += 1
        run = step[k:end]
        stratum = robot.stratum(name)
        wraps = []
        if name != bottom.name:
            used = {stratum.inputs.index(i) for _, i, _ in run}
            for contact in sorted(set(bottom.contacts) - set(stratum.contacts)):
                found = lift_input(robot, stratum, contact)
                if found is None:
                    continue
                j, rate_fn, _ = found
                if not all(_commutes(robot, stratum, j, u) for u in used):
                    notes.add(f"no clearance for {contact} on {name}: its lift field "
                              f"{stratum.inputs[j]} does not commute with the swing")
                    continue
                rate = float(rate_fn(x)[0, 0])
                # tan(theta) at theta = 0: no lift from here; judged against the rate's typical size,
                # so a lift field in other units (1e-20 h per unit input) still lifts
                if not (np.isfinite(rate) and abs(rate) > 1e-9 * _typical_rate(robot, stratum, contact, rate_fn)):
                    notes.add(f"no clearance for {contact} on {name}: its lift field {stratum.inputs[j]} does not "
                              "move it at the state where the swing begins")
                    continue
                wraps.append((name, stratum.inputs[j], clearance / rate))
        out.extend(wraps)
        out.extend(run)
        out.extend((s, i, -a) for s, i, a in reversed(wraps))
        k = end
    return out
