"""Which strata and which algebra a plan uses: the strata around the bottom stratum, the order of
the nilpotent approximation (``auto``: the smallest that spans), and the switching scheme (blocks
for decoupled strata, as the paper; exact or rapid switching for coupled ones)."""
from __future__ import annotations

import time

import numpy as np

from ..analysis import computable
from ..errors import PlanningError, StratplanError, UsageError
from ..lie.algebra import nilpotent_dimension
from ..lie.brackets import preparation_deadline
from ..model.robot import Robot
from .extended import ExtendedSystem, merged_block, stratum_block
from .paths import PathPiece
from .problem import MAX_ORDER, PlanningProblem

__all__ = ["extended_system", "at_order", "choose_extended_system", "choose_strata", "smallest_spanning_order",
           "order_lost_at_the_start", "resolve_switching", "MAX_AUTO_ORDER",
           "MAX_ALGEBRA_DIM", "MAX_EXACT_DIM", "FALLBACK_RAPID"]

#: the largest order ``--order auto`` tries, and that a failing order's message searches up to
MAX_AUTO_ORDER = 6
#: the largest free nilpotent algebra a block may need (its structure constants are dense, dim^3)
MAX_ALGEBRA_DIM = 400


def at_order(switching, k: int) -> str:
    """The switching of the extended system at order k: ``switching`` itself, or its value at k when
    it is a function of the order (the default scheme is: exact while the merged algebra is small,
    else rapid switching of blocks, so a search over orders must build each with its own)."""
    return switching(k) if callable(switching) else switching


def extended_system(robot: Robot, strata, orders: dict, switching: str = "blocks") -> ExtendedSystem:
    """The extended system for these strata and orders, built once per robot (cached).

    ``switching="exact"`` merges the fields of all strata into one block (a single order: the
    largest of ``orders``); otherwise there is one block per stratum."""
    cache = robot.__dict__.setdefault("_extended_cache", {})
    key = (tuple(s.name for s in strata), tuple(sorted(orders.items())), switching == "exact")
    if key not in cache:
        if switching == "exact":
            blocks = [merged_block(robot, strata, max(orders.values()))]
        else:
            blocks = [stratum_block(s, orders[s.name]) for s in strata]
        for b in blocks:
            dim = nilpotent_dimension(len(b.generators), b.order)
            if dim > MAX_ALGEBRA_DIM:
                raise PlanningError(f"order {b.order} on {b.name} ({len(b.generators)} inputs) needs a free nilpotent "
                                    f"algebra of dimension {dim}, more than {MAX_ALGEBRA_DIM}; lower the order "
                                    "(--order, or order: in the robot file)")
        names = ", ".join(b.name for b in blocks) if len(blocks) <= 3 else \
            f"{len(blocks)} strata ({', '.join(b.name for b in blocks[:2])}, ...)"
        with preparation_deadline(f"building the extended system of order {max(orders.values())} on {names}"):
            cache[key] = ExtendedSystem(robot, blocks)
    return cache[key]


def choose_extended_system(robot: Robot, strata, problem: PlanningProblem, switching="blocks",
                           notes: set | None = None, deadline: float | None = None):
    """The extended system at the problem's order (``"auto"``: the smallest uniform order up to
    :data:`MAX_AUTO_ORDER` that spans along the path). PlanningError when the order cannot span,
    naming the missing directions and the smallest order that would. When no order was chosen at all
    (none in the robot file, its task or the call) and the default 2 does not span, the smallest
    order that does is taken, and ``notes`` says so. ``switching``: "blocks", "exact", or a function
    of the order giving one (:func:`at_order`). ``deadline`` (a ``time.perf_counter`` value):
    past it no higher order is tried and the failure's diagnosis is cut short (a broken octopod
    took a minute of symbolic work to say it loses rank)."""
    if problem.order == "auto":
        candidates = range(1, MAX_AUTO_ORDER + 1)
    else:
        orders = {s.name: problem.order if problem.order is not None else s.order for s in strata}
        ext = extended_system(robot, strata, orders, at_order(switching, max(orders.values())))
        failure = ext.rank_failure(problem.path)
        if failure is None:
            return ext
        candidates = range(max(orders.values()) + 1, MAX_AUTO_ORDER + 1)
    searched, late = MAX_AUTO_ORDER, False
    for k in candidates:
        if _past(deadline) and not (problem.order == "auto" and k == 1):
            searched, late = k - 1, True
            break
        try:
            higher = extended_system(robot, strata, {s.name: k for s in strata}, at_order(switching, k))
        except PlanningError:  # the algebra of this order is too large: search no further
            if problem.order == "auto" and k == 1:
                raise
            searched = k - 1
            break
        if higher.rank_failure(problem.path) is None:
            if problem.order == "auto":
                return higher
            if problem.order is None and not robot.spec.order_given:
                if notes is not None:
                    notes.add(f"the robot file sets no order and the default 2 does not span along the path: "
                              f"planned at order {k}, the smallest that does (order: {k} in the file says so)")
                return higher
            t, x = failure
            raise PlanningError(f"at the chosen order {_order_text(orders)} {ext.rank_message(x, t, hint=False)}; the "
                                f"smallest order that spans along the path is {k}: use --order {k} "
                                "(or --order auto)")
        if problem.order == "auto":
            ext, failure = higher, higher.rank_failure(problem.path)
    t, x = failure
    at = dict(zip(robot.state, map(float, x)))
    from ..analysis import check_controllability

    try:
        if late or _past(deadline):
            raise TimeoutError
        rep = check_controllability(robot, at=at, deadline=deadline)  # its own default depth: what the command prints
    except TimeoutError:
        where = ",".join(f"{k}={v:.6g}" for k, v in at.items())
        raise PlanningError(f"{ext.rank_message(x, t, hint=False)}; no order up to {searched} spans along the path, "
                            "and the time limit ran out before higher orders or the diagnosis: run "
                            f"check-controllability --at {where} (or plan with a larger --time-limit)") from None
    deepest = max(c.degree for c in rep.strata)
    hint = "Choose another path, one that avoids this state"
    if not rep.controllable:
        verdict = f"not controllable there (rank {rep.rank} of {rep.dimension}, missing: {'; '.join(rep.missing)})"
        if _nowhere_controllable(robot, x, rep.rank, deadline):
            hint = ("Nor at other states with the same contacts: the fields (with these parameters) do not reach "
                    "those directions; check the robot file's fields and parameters")
    elif deepest > searched:  # a chained form of 12 states: degree 11
        verdict = f"controllable there, but only with brackets of degree {deepest}"
        hint = (f"Try --order {deepest}" if deepest <= MAX_ORDER else
                f"The planner's orders go up to {MAX_ORDER}: model the robot with fewer states or with fields whose "
                "brackets of lower degree span")
    else:
        verdict = "controllable there"
    E = ext.matrix(x)
    if rep.controllable and computable(E) and ext.scale_loss_kind(E) == "units":
        hint = "The rank is lost in floating point, not by the fields (what to change is said above)"
    if not computable(E):  # a higher order does not help: its brackets are undefined too
        hint = ("Some bracket of the fields is not defined there (acos, asin or sqrt at the edge of its domain, a "
                "pole) or too large: choose a path or start that avoids this state, or rescale the robot's units")
    raise PlanningError(f"{ext.rank_message(x, t, hint=False)}; no order up to {searched} spans along the path; "
                        f"check-controllability at that state: {verdict}. {hint}")


def _past(deadline: float | None) -> bool:
    return deadline is not None and time.perf_counter() > deadline


def _nowhere_controllable(robot: Robot, x, rank: int, deadline: float | None = None, tries: int = 3) -> bool:
    """Whether check-controllability finds no more rank than ``rank`` at a few other states near x
    (the coordinates no contact expression uses moved at random, so the same contacts touch): the
    robot, not the state, lacks the directions (the hexapod with l = 0 never turns)."""
    from ..analysis import check_controllability

    used = robot.contact_symbols()
    free = [i for i, s in enumerate(robot.x) if s not in used]
    rng = np.random.default_rng(7)
    for _ in range(tries):
        y = np.array(x, float)
        y[free] += rng.uniform(-0.6, 0.6, len(free))
        try:
            if check_controllability(robot, at=dict(zip(robot.state, map(float, y))), deadline=deadline).rank > rank:
                return False
        except (StratplanError, TimeoutError):  # a field undefined there, or no time left: no verdict
            return False
    return True


def smallest_spanning_order(robot: Robot, strata, problem: PlanningProblem, below: int, switching="blocks"):
    """The smallest uniform order under ``below`` whose extended system spans along the problem's
    path, or None (the hint of a plan that stopped at a higher order than it needs)."""
    for k in range(1, below):
        try:
            if extended_system(robot, strata, {s.name: k for s in strata},
                               at_order(switching, k)).rank_failure(problem.path) is None:
                return k
        except PlanningError:
            return None
    return None


def order_lost_at_the_start(robot: Robot, strata, problem: PlanningProblem, below: int, switching="blocks"):
    """The smallest uniform order under ``below`` whose extended system loses rank at the start of
    the problem's path and nowhere on the rest of it (from 1 % of the way), or None: the start is a
    singular point of the fields at that order (the hint of a plan that stopped)."""
    path = problem.path
    rest = PathPiece(path, 0.01, 1.0, path.point(0.01))
    for k in range(1, below):
        try:
            ext = extended_system(robot, strata, {s.name: k for s in strata}, at_order(switching, k))
        except PlanningError:
            return None
        failure = ext.rank_failure(path)
        if failure is not None and failure[0] == 0.0 and ext.rank_failure(rest) is None:
            return k
    return None


def choose_strata(robot: Robot, bottom, problem: PlanningProblem):
    """The bottom stratum and as few levels of higher strata around it as make the extended system
    span (a level: the strata with one more contact lifted); strata never needed cost nothing."""
    levels = len(bottom.contacts)
    for lifted in range(levels):
        strata = robot.strata_around(bottom, lifted)
        order = problem.order if isinstance(problem.order, int) else None
        orders = {s.name: order or s.order for s in strata}
        if extended_system(robot, strata, orders).rank_failure(problem.path) is None:
            return strata
    return robot.strata_around(bottom)


#: the default switching takes "exact" only while the merged algebra has at most this many elements
MAX_EXACT_DIM = 160
#: the most rounds of rapid switching a pass may take
MAX_RAPID = 64
#: ... and otherwise rapid switching with this many rounds
FALLBACK_RAPID = 4


def resolve_switching(robot: Robot, strata, requested: str | None, order: int = 2,
                      notes: set | None = None) -> tuple[str, int]:
    """("blocks" | "rapid" | "exact", K): the requested scheme, or by default blocks when the strata
    are decoupled (the paper) and exact steering of the merged fields when they are not (rapid
    switching when the merged free nilpotent algebra would be too large)."""
    if requested is None:
        from ..analysis import check_decoupling, field_owners

        if len(strata) == 1 or check_decoupling(robot, strata, describe=False).decoupled:
            return "blocks", 1
        owners = field_owners(robot, strata)
        m = len({o for o in owners.values()})
        dim = nilpotent_dimension(m, order)
        if dim <= MAX_EXACT_DIM:
            return "exact", 1
        if notes is not None:
            notes.add(f"strata coupled; exact switching would need a free algebra of dimension {dim} "
                      f"({m} merged fields, order {order}), so rapid:{FALLBACK_RAPID} is used; "
                      "ask for --switching exact to override")
        return "rapid", FALLBACK_RAPID
    if requested in ("blocks", "exact"):
        return requested, 1
    k = requested[6:] if requested.startswith("rapid:") else ""
    if k.isascii() and k.isdigit() and 1 <= int(k) <= MAX_RAPID:
        return "rapid", int(k)
    raise UsageError(f"--switching must be blocks, exact or rapid:K with 1 <= K <= {MAX_RAPID} "
                     f"(got {requested[:40]!r})")


def _order_text(orders: dict) -> str:
    values = set(orders.values())
    return str(values.pop()) if len(values) == 1 else ", ".join(f"{k}={v}" for k, v in orders.items())
