"""The robot file's ``start:``: the configuration a plan starts from, and the checks look at, when
neither a task nor the call gives one (0 for the coordinates it does not name)."""
from __future__ import annotations

import numpy as np

from ..errors import SpecError

__all__ = ["nominal_start"]


def nominal_start(robot) -> np.ndarray:
    """The robot's ``start:`` as numbers, its parameters (and any override of them) substituted.
    SpecError, naming the file and the coordinate, where a value is not a finite real number."""
    x0 = np.zeros(robot.n)
    for k, e in robot.spec.start.items():
        try:
            v = float(e.subs(robot.subs))
        except (TypeError, ValueError):
            v = np.nan
        if not np.isfinite(v):
            raise SpecError(f"start of {k}: {e} is not a finite real number with these parameters; check it or "
                            "the --param that changed it", robot.spec.source)
        x0[robot.state.index(k)] = v
    return x0
