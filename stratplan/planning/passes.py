"""One pass of the walk around the method (:mod:`.refinement`): what a pass attempted, the record
kept of it in ``summary.json``, and the options of the walk."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["PassRecord", "Options", "Attempt", "DEFAULT_MAX_MOVES", "DEFAULT_TIME_LIMIT", "MOVE_GROWTH", "outgrown"]

DEFAULT_MAX_MOVES = 100_000
#: seconds of planning (the symbolic preparation is not counted)
DEFAULT_TIME_LIMIT = 30.0


@dataclass(eq=False)  # a record is itself: == on its arrays would be ambiguous (list.index raised)
class PassRecord:
    """One pass: where it aimed, where it ended, and whether it was kept."""

    segment: int
    iteration: int
    target: np.ndarray
    reached: np.ndarray
    error: float
    moves: int
    accepted: bool = True
    reason: str = ""  # why a pass was thrown away
    aimed: bool = False  # its aim was corrected (Newton)
    step: float = 0.0  # the length of the arc it covered
    shot: bool = False  # its moves' amplitudes were corrected (Newton on its end point, :mod:`.shooting`)


@dataclass
class Options:
    tol: float
    iterations: int
    fixed: bool
    tube: object = None  # a paths.Tube with .radius, or None
    limits: dict = field(default_factory=dict)
    max_moves: int = DEFAULT_MAX_MOVES
    time_limit: float = DEFAULT_TIME_LIMIT
    #: () -> the coordinates a detour may move alone (:mod:`.detours`), called once, when a walk first
    #: slows (it costs 12 ms on the octopod, a plan's worth); None for no detours
    free: object = None


@dataclass
class Attempt:
    step: list  # [(stratum, input, amplitude)]
    final: np.ndarray
    error: float  # to the target
    failure: str | None  # None when executable, inside the limits and the tube
    moves: list = field(default_factory=list)
    outside: float = 0.0  # how far beyond the tube it went
    limit: tuple | None = None  # (the quantity, how far past its bound) of a pass that left a limit
    ends: np.ndarray | None = None  # the replayed states at its start and at each move's end

    def aimable(self) -> bool:
        """Whether correcting the aim can make the pass good: it is executable and inside the limits,
        and out of the tube by no more than it lands off target (an excursion in mid-pass, the size of
        its commutator moves, is not where it lands: only a shorter step shrinks it)."""
        return self.failure is None or (self.failure.startswith("tube") and self.outside <= self.error)


#: a pass of an aim correction whose largest move is this many times the largest of the pass whose
#: aim it corrects is thrown away unreplayed: a small change of aim met a singular point of the
#: fictitious inputs (a probe of 1e-6 on the space arm asked for a joint move of 3,771 rad, whose
#: replay took 18 s, where the pass it probed had moves of 1.5)
MOVE_GROWTH = 100.0


def outgrown(step, reference) -> str | None:
    """Why the pass ``step`` is not worth replaying: its largest move is over :data:`MOVE_GROWTH`
    times that of the pass ``reference`` (None: no reference, or one without moves)."""
    big, ref = (max((abs(a) for _, _, a in s), default=0.0) for s in (step, reference or ()))
    if not ref > 0 or not big > MOVE_GROWTH * ref:
        return None
    return (f"planning: its largest move ({big:.3g}) is over {MOVE_GROWTH:g} times that of the pass whose aim it "
            f"corrects ({ref:.3g}): the fictitious inputs are singular near this aim")
