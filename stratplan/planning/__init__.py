"""The stratified Lafferriere-Sussmann planner (paper Sections 2 and 4: Eqs. 4, 7, 10): extended
systems, fictitious inputs, P. Hall coordinates, moves, and the iteration along a path."""
from .planner import PassRecord, PlannedMove, PlanResult, plan
from .problem import PlanningProblem, resolve_problem

__all__ = ["plan", "PlanResult", "PlannedMove", "PassRecord", "PlanningProblem", "resolve_problem"]
