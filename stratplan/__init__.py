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
from .analysis import check_controllability, check_decoupling
from .errors import PlanningError, SpecError, StratplanError, UsageError
from .lie import free_nilpotent_algebra, hall_basis
from .model import Robot, load_robot
from .outputs import write_outputs
from .planning import PlanResult, plan
from .replay import replay_moves

__version__ = "0.1.0"

__all__ = ["load_robot", "Robot", "check_controllability", "check_decoupling", "plan", "PlanResult",
           "replay_moves", "write_outputs", "hall_basis", "free_nilpotent_algebra",
           "StratplanError", "SpecError", "UsageError", "PlanningError", "__version__"]
