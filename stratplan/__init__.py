"""stratplan: trajectory generation for kinematic robots on stratified configuration spaces.

The Python API that the command line is thin over::

    import stratplan
    robot = stratplan.load_robot("robots/hexapod.yaml")
    stratplan.check_controllability(robot).controllable      # True
    stratplan.check_decoupling(robot).decoupled              # True
    result = stratplan.plan(robot, "straight")               # a task of the robot file
    result = stratplan.plan(robot, goal={"x": 1, "y": 1}, segments=4)
    stratplan.write_outputs(result, "outputs/hexapod/straight")
"""
from importlib import import_module

__version__ = "0.1.0"

#: the public API, imported when first used (``import stratplan`` alone costs nothing: a command
#: answered from a memo never imports sympy)
_API = {"load_robot": ".model", "Robot": ".model", "check_controllability": ".analysis",
        "check_decoupling": ".analysis", "plan": ".planning", "PlanResult": ".planning", "replay_moves": ".replay",
        "write_outputs": ".outputs", "hall_basis": ".lie", "free_nilpotent_algebra": ".lie",
        "StratplanError": ".errors", "SpecError": ".errors", "UsageError": ".errors", "PlanningError": ".errors"}

__all__ = list(_API) + ["__version__"]


#: the stages, reachable as attributes too (``stratplan.lie.hall_basis``), as when they were imported eagerly
_MODULES = {"spec", "model", "lie", "analysis", "planning", "replay", "outputs", "info", "reports", "batch",
            "errors", "chebyshev", "files"}


def __getattr__(name):
    if name in _MODULES:
        return import_module(f".{name}", __name__)
    if name not in _API:
        raise AttributeError(f"module 'stratplan' has no attribute {name!r}")
    value = getattr(import_module(_API[name], __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_API))
