"""The robot model of the paper's Section 4: strata and their control vector fields (Eq. 8) with the
parameters substituted, compiled for numeric use; their flows; the disk memo of symbolic work."""
from .compile import compile_vector
from .robot import CONTACT_TOL, Robot, Stratum, build_robot, load_robot

__all__ = ["Robot", "Stratum", "load_robot", "build_robot", "compile_vector", "CONTACT_TOL"]
