"""The jobs file of a batch (:mod:`stratplan.batch`): what to plan, read and checked.

A jobs file is CSV (columns ``id,robot,task,start,goal,path,param,segments,order,tol,switching,profile,
optimize,limit``; robot paths
relative to the jobs file; empty cells mean the default) or YAML with defaults and sweeps::

    robot: robots/hexapod.yaml          # defaults for every job
    task: straight
    jobs:
      - id: base
      - id: lever                        # one job per value: lever-1, lever-2, lever-3
        sweep: {param.l: [0.3, 0.5, 0.7]}
      - id: goals
        task: ""
        sweep: {goal: ["x=1,y=1", "x=0.5,y=-0.2"]}
      - id: grid                         # one coordinate of the goal: 3 x 2 jobs
        task: ""
        goal: {theta: 0.2}
        sweep: {goal.x: [0.5, 1, 1.5], goal.y: [0, 0.5]}

Each job writes the plan command's outputs into ``DIR/<id>/`` and a ``job.json`` fingerprint; a
job whose outputs are complete and whose fingerprint (robot file content, job values, version) is
unchanged is skipped on a re-run. ``DIR/results.csv`` has one row per job.
"""
from __future__ import annotations

import csv
import hashlib
import io
import itertools
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import SpecError, UsageError
from ..files import read_file_bytes, read_text_file
from ..planning.problem import parse_assignments
from ..spec.yaml_nodes import LocatedList, LocatedMap, load_located

__all__ = ["Job", "read_jobs", "fingerprint", "cell_text", "int_cell", "float_cell", "JOB_COLUMNS", "BATCH_FILES", "MAX_JOBS"]

JOB_COLUMNS = ["id", "robot", "task", "start", "goal", "path", "param", "segments", "order", "tol", "switching",
               "profile", "optimize", "limit"]
#: the names the batch writes beside the job folders: no job may take them
BATCH_FILES = ("results.csv", "summary.png")
#: the most jobs one jobs file may expand to (a sweep is a product of its lists)
MAX_JOBS = 10_000


@dataclass
class Job:
    id: str
    robot: str  # absolute path
    task: str = ""
    start: str = ""
    goal: str = ""
    path: str = ""
    param: str = ""
    segments: str = ""
    order: str = ""
    tol: str = ""
    switching: str = ""
    profile: str = ""
    optimize: str = ""
    limit: str = ""  # state limits on top of the robot file's, as --limit: phi=-0.1:0.1
    swept: dict = field(default_factory=dict)

    def values(self) -> dict:
        return {k: getattr(self, k) for k in JOB_COLUMNS}


def _check_id(job_id, source, line=None):
    import re

    if not isinstance(job_id, str) or not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.=-]{0,99}", job_id):
        raise SpecError(f"job id {str(job_id)[:60]!r} must be letters, digits, '_', '.', '=' or '-', at most 100 "
                        "(it names a folder)", source, line)
    if job_id.lower() in BATCH_FILES:
        raise SpecError(f"job id {job_id!r} is the name of a file the batch writes ({', '.join(BATCH_FILES)}); "
                        "choose another id", source, line)
    return job_id


def _robot_path(base: Path, robot: str, source, line, allow_any_path: bool) -> str:
    """The robot file of a job: relative to the jobs file's folder and inside it, unless
    ``allow_any_path``."""
    given = Path(robot)
    full = Path(os.path.normpath(base / given))
    if not allow_any_path and (given.is_absolute() or not full.is_relative_to(base)):
        raise SpecError(f"the robot file {str(robot)[:80]!r} is outside the jobs file's folder; keep robot files "
                        "beside the jobs file (or pass --allow-any-path)", source, line)
    return str(full)


def int_cell(value: str, what: str):
    """An integer cell of a job (ASCII digits only): ``2``, not ``²``."""
    if value and not (value.isascii() and value.isdigit()):
        raise UsageError(f"{what} must be a positive integer, got {value[:40]!r}")
    return int(value) if value else None


def float_cell(value: str, what: str):
    """A number cell of a job (its range is checked by the planner)."""
    try:
        return float(value) if value else None
    except ValueError:
        raise UsageError(f"{what} must be a number, got {value[:40]!r}") from None


def read_jobs(path, allow_any_path: bool = False) -> list:
    """Jobs from a CSV or YAML jobs file (see the module docstring)."""
    path = Path(path)
    source = str(path)
    text = read_text_file(path, "jobs file")
    base = Path(os.path.normpath(path.absolute().parent))
    reader = _read_yaml_jobs if path.suffix.lower() in (".yaml", ".yml") else _read_csv_jobs
    jobs = reader(text, source, base, allow_any_path)
    seen = {}  # folded id -> id
    for j in jobs:
        other = seen.get(j.id.casefold())
        seen[j.id.casefold()] = j.id
        if other == j.id:
            raise SpecError(f"job id {j.id!r} is used twice; ids name the output folders", source)
        if other is not None:  # one folder on macOS's and Windows' file systems
            raise SpecError(f"job ids {other!r} and {j.id!r} differ only in case: on macOS and Windows they name "
                            "one output folder; rename one", source)
    if not jobs:
        raise SpecError("the jobs file has no jobs", source)
    return jobs


def _read_csv_jobs(text, source, base, allow_any_path=False):
    reader = csv.DictReader(io.StringIO(text))
    if reader.fieldnames is None or "id" not in reader.fieldnames or "robot" not in reader.fieldnames:
        apart = " separated by commas (this one uses ';')" if reader.fieldnames and len(reader.fieldnames) == 1 \
            and ";" in reader.fieldnames[0] else ""
        raise SpecError(f"a CSV jobs file needs a header with at least id and robot{apart} ({','.join(JOB_COLUMNS)})",
                        source, 1)
    unknown = [c for c in reader.fieldnames if c not in JOB_COLUMNS]
    if unknown:
        raise SpecError(f"unknown column {unknown[0]!r} (columns: {','.join(JOB_COLUMNS)})", source, 1)
    twice = [c for k, c in enumerate(reader.fieldnames) if c in reader.fieldnames[:k]]
    if twice:  # DictReader would keep the last one silently
        raise SpecError(f"column {twice[0]!r} appears twice in the header; keep one", source, 1)
    jobs = []
    for row in reader:
        line = reader.line_num
        if None in row:  # more cells than columns: an unquoted "x=1,y=0.5" lost its y
            raise SpecError(f"this row has {len(reader.fieldnames) + len(row[None])} cells for the "
                            f"{len(reader.fieldnames)} columns of the header; quote a value that holds commas "
                            '(goal "x=1,y=0.5")', source, line)
        values = {k: (row.get(k) or "").strip() for k in JOB_COLUMNS}
        if not values["robot"]:
            raise SpecError(f"job {values['id']!r} has no robot", source, line)
        values["id"] = _check_id(values["id"], source, line)
        values["robot"] = _robot_path(base, values["robot"], source, line, allow_any_path)
        jobs.append(Job(**values))
        if len(jobs) > MAX_JOBS:
            raise SpecError(f"the jobs file has more than {MAX_JOBS} jobs; split it", source, line)
    return jobs


def _read_yaml_jobs(text, source, base, allow_any_path=False):
    doc = load_located(text, source)
    if not isinstance(doc, LocatedMap) or not isinstance(doc.get("jobs"), LocatedList):
        raise SpecError("a YAML jobs file is a mapping with a list under 'jobs'", source, 1, 1)
    defaults = {k: doc[k] for k in doc if k != "jobs"}
    for k in defaults:
        if k not in JOB_COLUMNS:
            raise SpecError(f"unknown key {k!r} (keys: {', '.join(JOB_COLUMNS[1:])}, jobs)", source,
                            *doc.key_marks[k])
    jobs = []
    for entry, mark in zip(doc["jobs"], doc["jobs"].marks):
        if not isinstance(entry, LocatedMap):
            raise SpecError("each job is a mapping", source, *mark)
        for k in entry:
            if k not in JOB_COLUMNS and k != "sweep":
                raise SpecError(f"unknown key {k!r} in a job (keys: {', '.join(JOB_COLUMNS)}, sweep)", source,
                                *entry.key_marks[k])
        values = {**defaults, **{k: v for k, v in entry.items() if k != "sweep"}}
        if "id" not in values or "robot" not in values:
            raise SpecError("each job needs an id and a robot (here or as a default)", source, *mark)
        sweep = entry.get("sweep") or {}
        if not isinstance(sweep, dict) or not all(isinstance(v, list) and v for v in sweep.values()):
            raise SpecError("sweep maps a column (or param.NAME, goal.NAME, ...) to a non-empty list of values",
                            source, *mark)
        keys = list(sweep)
        for k in keys:
            if k not in JOB_COLUMNS[2:] and _swept_name(k) is None:
                raise SpecError(f"cannot sweep {k!r} (sweep {', '.join(JOB_COLUMNS[2:])}, or one name of a column: "
                                f"{', '.join(c + '.NAME' for c in ASSIGNMENTS)})", source, *mark)
        size = 1
        for k in keys:
            size *= len(sweep[k])
        if len(jobs) + size > MAX_JOBS:
            raise SpecError(f"the sweeps make more than {MAX_JOBS} jobs ({len(jobs) + size}); sweep fewer values",
                            source, *mark)
        combos = itertools.product(*[sweep[k] for k in keys]) if keys else [()]
        where = {k: entry.key_marks.get(k) or doc.key_marks.get(k) or mark for k in JOB_COLUMNS}
        cells = {k: _cell(values.get(k), k, source, where[k]) for k in JOB_COLUMNS}
        for n, combo in enumerate(combos, start=1):
            v = dict(cells)
            swept = {k: _limit_cell(c, k, source, mark) if k.split(".")[0] == "limit" else c for k, c in zip(keys, combo)}
            # whole columns first, then one name of a column (goal.y on top of a swept goal)
            for k, value in sorted(swept.items(), key=lambda kv: "." in kv[0]):
                if "." in k:
                    column, name = _swept_name(k)
                    v[column] = _with_assignment(v[column], column, name, _cell(value, k, source, mark))
                else:
                    v[k] = _cell(value, k, source, mark)
            v["id"] = _check_id(f"{v['id']}-{n}" if keys else v["id"], source, mark[0])
            v["robot"] = _robot_path(base, v["robot"], source, mark[0], allow_any_path)
            jobs.append(Job(**v, swept=swept))
    return jobs


#: the columns a YAML job may give as a mapping, as the robot file's tasks do: goal: {x: 1, y: 0.5}
#: (a limit's value: LOW:HIGH, or [low, high] as in a robot file's limits)
ASSIGNMENTS = ("start", "goal", "path", "param", "limit")


def _swept_name(key: str):
    """``"goal.y"`` -> ("goal", "y") for a sweep of one name of an assignment column; else None."""
    column, _, name = key.partition(".")
    if column in ASSIGNMENTS and name.isidentifier() and name.isascii():
        return column, name
    return None


def _with_assignment(cell: str, column: str, name: str, value: str) -> str:
    """The cell ``x=1,y=0.5`` with ``name=value`` added, or put in place of the name's own value."""
    try:
        given = parse_assignments(cell, f"--{column}")
    except UsageError:  # a malformed cell: the job reports it when it runs
        given = {}
    if name in given:
        given[name] = value
        return ",".join(f"{k}={v}" for k, v in given.items())
    return f"{cell},{name}={value}" if cell else f"{name}={value}"


def _cell(value, column, source, mark) -> str:
    """A YAML job's value as the cell of a CSV job: empty for none, ``x=1,y=0.5`` for a mapping of
    start, goal, path or param, the text of a number or a string; a list only under ``sweep``."""
    if value is None:
        return ""
    if column.split(".")[0] == "limit":
        value = _limit_cell(value, column, source, mark)
    if isinstance(value, dict):
        if column not in ASSIGNMENTS:
            raise SpecError(f"{column}: a mapping is only for {', '.join(ASSIGNMENTS)}", source, *mark)
        if any(isinstance(v, (dict, list)) or v is None for v in value.values()):
            raise SpecError(f"{column}: each coordinate maps to a number or an expression", source, *mark)
    if isinstance(value, list):
        raise SpecError(f"{column}: a list of values goes under sweep ({column}: [...] there)", source, *mark)
    return cell_text(value)


def _limit_cell(value, column, source, mark):
    """A limit as written in YAML: ``[low, high]`` (null: an open side) becomes ``low:high``, in a
    mapping (``limit: {phi: [-0.1, 0.1]}``) or as a swept value of ``limit.phi``."""
    def side(v):
        return "" if v is None else str(v)

    def pair(v):
        if isinstance(v, list):
            if len(v) != 2 or any(isinstance(e, (dict, list)) for e in v):
                raise SpecError(f"{column}: a limit is [low, high] (null for an open side) or LOW:HIGH", source, *mark)
            return f"{side(v[0])}:{side(v[1])}"
        return v

    if isinstance(value, dict):
        return {k: pair(v) for k, v in value.items()}
    return pair(value) if column != "limit" else value


def cell_text(value) -> str:
    """A value as a CSV cell (of a job, or of results.csv): a mapping as ``x=1,y=0.5``, else as written."""
    if isinstance(value, dict):
        return ",".join(f"{k}={v}" for k, v in value.items())
    return str(value)


def fingerprint(job: Job) -> str:
    from .. import __version__

    h = hashlib.sha256()
    try:  # never blocking: a robot file swapped for a FIFO would hang the check of every job
        h.update(read_file_bytes(job.robot, "robot file"))
    except SpecError:
        h.update(b"<missing>")
    # columns added later count only when given, so older results stay up to date
    values = {k: v for k, v in job.values().items() if v != "" or k in JOB_COLUMNS[:9]}
    h.update(json.dumps(values, sort_keys=True).encode())
    h.update(__version__.encode())
    return h.hexdigest()
