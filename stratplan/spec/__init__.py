"""Robot files, the input of the method: strata and control vector fields (paper Section 4, Eq. 8)
in YAML, with whitelisted expressions and leg templates; nothing of brackets or planning."""
from .reader import RobotSpec, load_spec, parse_spec
from .strata import StratumSpec
from .tasks import TaskSpec
from .validate import MAX_ORDER, PATH_VARIABLE, RESERVED_COLUMNS

__all__ = ["RobotSpec", "StratumSpec", "TaskSpec", "load_spec", "parse_spec", "PATH_VARIABLE",
           "RESERVED_COLUMNS", "MAX_ORDER"]
