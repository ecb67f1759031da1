"""``stratplan info``: what a robot file defines, and the Hall basis elements its plans use."""
from __future__ import annotations

import numpy as np

from .lie.brackets import display_field
from .planning.extended import ExtendedSystem, stratum_block

__all__ = ["robot_info"]


def robot_info(robot, max_strata: int = 64) -> dict:
    """Strata, contacts, inputs, and per stratum the non-zero P. Hall basis elements up to its order
    with their fields, marking those merged into a field of a stratum with more contacts."""
    bottom = robot.lowest_containing(())
    if robot.stratum_count() <= max_strata:
        strata = robot.strata
    else:
        strata = robot.strata_within(bottom.contacts, 1)
    ranked = sorted(strata, key=lambda s: (-len(s.contacts), s.index))
    ext = ExtendedSystem(robot, [stratum_block(s, s.order) for s in ranked])
    kept = {(c.block, c.element) for c in ext.columns}
    info = {"robot": robot.name, "description": robot.description, "state": list(robot.state),
            "parameters": {k: float(v) for k, v in robot.parameters.items()},
            "contacts": {c: str(e) for c, e in robot.contacts.items()}, "inputs": list(robot.inputs),
            "strata_total": robot.stratum_count(), "strata": []}
    shown = {}  # expression -> as printed, for every stratum (a template's fields repeat)
    for b, s in enumerate(ranked):
        hf = ext.hall[b]
        elements = []
        for i in range(len(hf.basis)):
            if hf.zero[i]:
                continue
            entry = {"element": hf.label(i), "degree": hf.basis[i].degree,
                     "field": [str(e) for e in display_field(hf.fields[i], shown)]}
            if (b, i) not in kept:
                entry["merged_into"] = ext.merged.get((b, i))
            elements.append(entry)
        info["strata"].append({"name": s.name, "contacts": list(s.contacts), "inputs": list(s.inputs),
                               "order": s.order, "hall_elements": elements,
                               "zero_elements": int(np.sum(hf.zero))})
    return info
