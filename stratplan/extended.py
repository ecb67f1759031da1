"""The stratified extended system (paper Eqs. 3, 4 and 10) and its fictitious inputs.

On each stratum the P. Hall basis up to the stratum's order gives the extended fields; the stratified
extended system is their union over the bottom stratum and the higher strata around it. Fields that
vanish identically are left out, and a field equal to one already taken (from a stratum with at least
as many contacts, ERRATA Section 5) is merged into it. Fictitious inputs solve Eq. 4 along gamma(t):
the square system or the minimum-norm solution.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy

from .brackets import HallFields, _sample_points
from .errors import PlanningError
from .model import compile_vector

__all__ = ["ExtendedColumn", "ExtendedSystem", "RANK_RTOL"]

RANK_RTOL = 1e-8


@dataclass(frozen=True)
class ExtendedColumn:
    block: int  # index into ExtendedSystem.strata
    element: int  # index of the Hall element in that stratum's basis
    label: str  # e.g. "S12:[u1,u2]"


class ExtendedSystem:
    """Extended fields of the strata around a bottom stratum, compiled for numeric use."""

    def __init__(self, robot, strata, orders: dict):
        self.robot = robot
        self.strata = list(strata)
        self.hall = [HallFields(s.fields, robot.x, orders[s.name], s.inputs) for s in self.strata]
        candidates = []
        for b, hf in enumerate(self.hall):
            for i in range(len(hf.basis)):
                if not hf.zero[i]:
                    candidates.append((b, i, hf.fields[i]))
        # merge equal fields: compare fingerprints at random points (the same test as is_zero_field)
        finger = compile_vector(sympy.Matrix.hstack(*[c[2] for c in candidates]), robot.x)
        with np.errstate(all="ignore"):
            prints = np.array([finger(p) for p in _sample_points(robot.n)])  # (pts, n, cols)
        columns, kept = [], []
        self.merged = {}  # (block, element) -> column label it was merged into
        for j, (b, i, _) in enumerate(candidates):
            label = f"{self.strata[b].name}:{self.hall[b].label(i)}"
            same = next((c for c, kj in zip(columns, kept)
                         if np.allclose(prints[:, :, kj], prints[:, :, j], rtol=1e-10, atol=1e-10)
                         and np.all(np.isfinite(prints[:, :, j]))), None)
            if same is not None:
                self.merged[(b, i)] = same.label
                continue
            columns.append(ExtendedColumn(b, i, label))
            kept.append(j)
        self.columns = columns
        self._matrix = compile_vector(sympy.Matrix.hstack(*[candidates[j][2] for j in kept]), robot.x)
        self.block_dims = [len(hf.basis) for hf in self.hall]

    @property
    def algebras(self):
        return [hf.algebra for hf in self.hall]

    def matrix(self, x) -> np.ndarray:
        """n x p matrix of the extended fields at x (Eq. 10)."""
        return self._matrix(x)

    def fictitious_inputs(self, x, xdot, t=None):
        """Minimum-norm v with E(x) v = xdot (Eq. 4); PlanningError where E(x) loses rank."""
        E = self.matrix(x)
        with np.errstate(all="ignore"):
            v, _, r, s = np.linalg.lstsq(E, xdot, rcond=None)
        if not np.all(np.isfinite(E)) or r < self.robot.n or s[self.robot.n - 1] < RANK_RTOL * max(1.0, s[0]):
            raise PlanningError(self.rank_message(x, t))
        return v

    def rank_message(self, x, t=None) -> str:
        from .analysis import complement, describe_direction, rank

        E = self.matrix(x)
        where = f" at t={t:.4g}" if t is not None else ""
        state = ", ".join(f"{k}={v:.4g}" for k, v in zip(self.robot.state, x))
        if not np.all(np.isfinite(E)):
            return f"the extended system is not defined{where} (state {state}); choose another path"
        missing = "; ".join(describe_direction(v, self.robot.state) for v in complement(E.T, self.robot.n))
        return (f"the extended system loses rank{where} (rank {rank(E.T, self.robot.n)} of {self.robot.n}, "
                f"state {state}); missing directions: {missing}. Choose another path or a higher --order")

    def split(self, v):
        """Fictitious inputs per stratum, as vectors over each stratum's Hall basis."""
        out = [np.zeros(d) for d in self.block_dims]
        for c, value in zip(self.columns, v):
            out[c.block][c.element] = value
        return out
