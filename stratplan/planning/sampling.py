"""How finely the replay of a pass samples each move for its checks (limits, contacts below the ground).

A move needs no samples inside it when it moves no limited coordinate and no coordinate of a contact,
or moves them in a straight line that the contacts are affine along: the limits are a box, so a
straight move stays inside when its ends do. Decided once per field, from its expressions.
"""
from __future__ import annotations

__all__ = ["samples_needed"]


def samples_needed(robot, stratum, j, limits, samples: int) -> int:
    """Samples inside a move along input j of ``stratum``: 0 when its ends decide the checks (above),
    else ``samples``. ``limits``: {state name: (low, high)}."""
    moving = {i for i, gi in enumerate(stratum.fields[j]) if gi != 0}
    flow = stratum.flows[j]
    straight = flow is not None and flow.structure.depth == 0 and not flow.structure.blocks
    limited = {robot.state.index(k) for k in limits}
    if moving & limited and not straight:
        return samples
    for expr in robot.contacts.values():
        used = {i for i in moving if expr.has(robot.x[i])}
        if used and not (straight and all(expr.diff(robot.x[a], robot.x[b]) == 0 for a in used for b in used)):
            return samples
    return 0
