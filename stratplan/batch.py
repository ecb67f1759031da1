"""Batch planning: many plans (sweeps over parameters, goals, gaits) on local processes or Dask.

A jobs file is CSV (columns ``id,robot,task,start,goal,path,param,segments,order,tol,switching,profile,
optimize``; robot paths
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
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

from .errors import SpecError, StratplanError, UsageError
from .files import read_text_file
from .spec.yaml_nodes import LocatedList, LocatedMap, load_located

__all__ = ["Job", "read_jobs", "run_batch", "run_job", "LocalExecutor", "DaskExecutor", "JOB_COLUMNS",
           "RESULT_COLUMNS"]

JOB_COLUMNS = ["id", "robot", "task", "start", "goal", "path", "param", "segments", "order", "tol", "switching",
               "profile", "optimize"]
RESULT_COLUMNS = ["id", "status", "error", "iterations", "moves", "seconds", "message"]
OUTPUT_FILES = ("controls.csv", "trajectory.csv", "summary.json", "job.json")
#: the names the batch writes beside the job folders: no job may take them
BATCH_FILES = ("results.csv", "summary.png")
#: the most jobs one jobs file may expand to (a sweep is a product of its lists)
MAX_JOBS = 10_000
#: results.csv is rewritten at most this often while jobs finish (and once at the end)
RESULTS_EVERY = 0.5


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


def _int_cell(value: str, what: str):
    """An integer cell of a job (ASCII digits only): ``2``, not ``²``."""
    if value and not (value.isascii() and value.isdigit()):
        raise UsageError(f"{what} must be a positive integer, got {value[:40]!r}")
    return int(value) if value else None


def _float_cell(value: str, what: str):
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
    seen = set()
    for j in jobs:
        if j.id in seen:
            raise SpecError(f"job id {j.id!r} is used twice; ids name the output folders", source)
        seen.add(j.id)
    if not jobs:
        raise SpecError("the jobs file has no jobs", source)
    return jobs


def _read_csv_jobs(text, source, base, allow_any_path=False):
    reader = csv.DictReader(io.StringIO(text))
    if reader.fieldnames is None or "id" not in reader.fieldnames or "robot" not in reader.fieldnames:
        raise SpecError(f"a CSV jobs file needs a header with at least id and robot ({','.join(JOB_COLUMNS)})",
                        source, 1)
    unknown = [c for c in reader.fieldnames if c not in JOB_COLUMNS]
    if unknown:
        raise SpecError(f"unknown column {unknown[0]!r} (columns: {','.join(JOB_COLUMNS)})", source, 1)
    jobs = []
    for row in reader:
        line = reader.line_num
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
            raise SpecError("sweep maps a column (or param.NAME) to a non-empty list of values", source, *mark)
        keys = list(sweep)
        for k in keys:
            if k not in JOB_COLUMNS[2:] and not k.startswith("param."):
                raise SpecError(f"cannot sweep {k!r} (sweep {', '.join(JOB_COLUMNS[2:])} or param.NAME)",
                                source, *mark)
        size = 1
        for k in keys:
            size *= len(sweep[k])
        if len(jobs) + size > MAX_JOBS:
            raise SpecError(f"the sweeps make more than {MAX_JOBS} jobs ({len(jobs) + size}); sweep fewer values",
                            source, *mark)
        combos = itertools.product(*[sweep[k] for k in keys]) if keys else [()]
        for n, combo in enumerate(combos, start=1):
            v = {k: "" if values.get(k) is None else str(values.get(k)) for k in JOB_COLUMNS}
            swept = {}
            for k, value in zip(keys, combo):
                swept[k] = value
                if k.startswith("param."):
                    extra = f"{k[6:]}={value}"
                    v["param"] = f"{v['param']},{extra}" if v["param"] else extra
                else:
                    v[k] = str(value)
            v["id"] = _check_id(f"{v['id']}-{n}" if keys else v["id"], source, mark[0])
            v["robot"] = _robot_path(base, v["robot"], source, mark[0], allow_any_path)
            jobs.append(Job(**v, swept=swept))
    return jobs


def fingerprint(job: Job) -> str:
    from . import __version__

    h = hashlib.sha256()
    try:
        h.update(Path(job.robot).read_bytes())
    except OSError:
        h.update(b"<missing>")
    # columns added later count only when given, so older results stay up to date
    values = {k: v for k, v in job.values().items() if v != "" or k in JOB_COLUMNS[:9]}
    h.update(json.dumps(values, sort_keys=True).encode())
    h.update(__version__.encode())
    return h.hexdigest()


def saved_row(job: Job, out: Path, plots=()) -> dict | None:
    """The result row of a job whose outputs are complete and were made from this very job (robot
    file, values, version): its folder holds job.json with the same fingerprint (the folder is written
    as one whole, so a job killed midway left none) and it was written with the ``plots`` asked for
    now (names; a job first run with --no-plots is run again when plots are asked for)."""
    try:
        saved = json.loads((out / "job.json").read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(saved, dict) or saved.get("fingerprint") != fingerprint(job) or \
            not all((out / f).exists() for f in OUTPUT_FILES) or not isinstance(saved.get("row"), dict):
        return None
    written = saved.get("plots")
    if plots and not (isinstance(written, list) and set(plots) <= set(written)):
        return None
    return {k: saved["row"].get(k, "") for k in RESULT_COLUMNS}


def is_up_to_date(job: Job, out: Path, plots=()) -> bool:
    return saved_row(job, out, plots) is not None


#: robots a worker process keeps loaded between jobs: (file, its size and time, parameters) -> Robot
_LOADED: dict = {}
_KEEP = 8


def _robot(path: str, params: dict):
    """The robot of a job, prepared once per worker process: jobs on one robot file share its
    symbolic preparation and compiled functions (a changed file is loaded again)."""
    from .model.robot import load_robot

    try:
        info = os.stat(path)
        key = (path, info.st_size, info.st_mtime_ns, tuple(sorted((k, str(v)) for k, v in params.items())))
    except OSError:
        return load_robot(path, params)  # it fails with the error the user should see
    robot = _LOADED.get(key)
    if robot is None:
        robot = load_robot(path, params)
        if len(_LOADED) >= _KEEP:
            _LOADED.pop(next(iter(_LOADED)))
        _LOADED[key] = robot
    return robot


def _as_column(message: str) -> str:
    """A planner's message about an option (``--tol inf is out of range``) named as the jobs file
    names it: the column (``tol inf is out of range``)."""
    for column in JOB_COLUMNS[2:]:
        if message.startswith(f"--{column} "):
            return message[2:]
    return message


def _short(message: str, limit: int = 300) -> str:
    """A message for results.csv: one line, at most ``limit`` characters."""
    line = " ".join(message.split())
    return line if len(line) <= limit else line[:limit] + "..."


def run_job(job: Job, out_dir: str, plots=True) -> dict:
    """Plan one job and write its outputs (``plots``: True, False or names, as write_outputs takes);
    never raises: failures become a result row."""
    from .outputs.files import plot_names, write_outputs
    from .planning.planner import plan
    from .planning.problem import parse_assignments, parse_numbers

    t0 = time.perf_counter()
    out = Path(out_dir) / job.id
    row = {"id": job.id, "status": "failed", "error": "", "iterations": "", "moves": "", "seconds": "",
           "message": ""}
    try:
        params = parse_numbers(job.param, "param")
        robot = _robot(job.robot, params)
        segments = _int_cell(job.segments, "segments")
        order = job.order or None
        if order and order != "auto":
            order = _int_cell(order, "order (or auto)")
        result = plan(robot, job.task or None, start=parse_assignments(job.start, "start"),
                      goal=parse_assignments(job.goal, "goal"), path=parse_assignments(job.path, "path"),
                      segments=segments, order=order, tol=_float_cell(job.tol, "tol"),
                      switching=job.switching or None, profile=job.profile or None, optimize=job.optimize or None)
        robot.save_cache()
        row.update(status="ok" if result.converged else "not-converged", error=f"{result.error:.6g}",
                   iterations=result.iterations, moves=len(result.moves))
        if not result.converged:
            why = f": {result.stop['reason']}" if result.stop else ""
            row["message"] = f"error {result.error:.3g} above tol {result.problem.tol:g}{why}"
        row["seconds"] = f"{time.perf_counter() - t0:.3f}"
        record = {"job": job.values(), "swept": job.swept, "fingerprint": fingerprint(job), "row": row,
                  "plots": list(plot_names(plots))}
        write_outputs(result, out, plots=plots, extra={"job.json": (json.dumps(record, indent=2) + "\n").encode()})
    except StratplanError as exc:  # also after planning: outputs that could not be written fail the job
        row["status"] = "failed"
        row["message"] = _short(_as_column(str(exc)))
    except Exception as exc:  # a job must never stop the batch
        row["status"] = "failed"
        row["message"] = _short(f"internal error: {type(exc).__name__}: {exc}")
        row["traceback"] = traceback.format_exc(limit=3)
    if not row["seconds"] or row["status"] == "failed":
        row["seconds"] = f"{time.perf_counter() - t0:.3f}"
    return row


class LocalExecutor:
    """Jobs on local processes (``workers`` of them)."""

    def __init__(self, workers: int | None = None):
        self.workers = workers or os.cpu_count() or 1

    def run(self, fn, items):
        if self.workers == 1:
            for item in items:
                yield fn(*item)
            return
        from concurrent.futures import ProcessPoolExecutor, as_completed  # here: a single plan needs neither

        with ProcessPoolExecutor(max_workers=self.workers) as pool:
            futures = [pool.submit(fn, *item) for item in items]
            for f in as_completed(futures):
                yield f.result()


class DaskExecutor:
    """Jobs on a Dask cluster: an existing scheduler (``address``) or a local one (``address=None``)."""

    def __init__(self, address: str | None = None, workers: int | None = None, processes: bool = True):
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise UsageError("Dask is not installed: pip install 'stratplan[dask]'") from None
        self._cluster = None
        if address is None:
            self._cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                                         processes=processes, dashboard_address=None)
            self.client = Client(self._cluster)
        else:
            if not isinstance(address, str) or not address.strip():
                raise UsageError("--dask-scheduler needs the scheduler's address, e.g. tcp://host:8786")
            try:
                self.client = Client(address, timeout="10s")
            except (OSError, TimeoutError) as exc:
                raise UsageError(f"cannot reach the Dask scheduler {address}: {exc}") from None
            except (ValueError, TypeError) as exc:  # a malformed address or an unknown scheme
                raise UsageError(f"--dask-scheduler {address!r} is not a scheduler address ({exc}); give one "
                                 "like tcp://host:8786") from None

    def run(self, fn, items):
        from dask.distributed import as_completed as dask_completed

        futures = [self.client.submit(fn, *item, pure=False) for item in items]
        for f in dask_completed(futures):
            yield f.result()

    def close(self):
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()


def run_batch(jobs, out_dir, executor=None, plots=True, progress=None) -> dict:
    """Run the jobs (skipping those whose outputs are complete and up to date), recording each in
    ``results.csv`` as it finishes (so a batch killed midway resumes where it stopped), and write
    ``summary.png`` at the end (unless ``plots`` is False or empty; names choose each job's plots).
    Returns {"rows": [...], "skipped": [...ids]}. ``progress(done, total)`` is called per job."""
    from .outputs.files import atomic_write, plot_names

    plots = plot_names(plots)

    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"cannot create the output folder {out}: {exc.strerror}") from None
    for name in BATCH_FILES:
        if (out / name).is_dir() and not (out / name).is_symlink():
            raise UsageError(f"the batch output folder {out} has a folder named {name}, where the batch writes "
                             "that file; move it away or choose another --out")

    def write(name, data):
        try:
            atomic_write(out / name, data)
        except OSError as exc:
            raise UsageError(f"cannot write {out / name}: {exc.strerror}; the jobs finished so far are kept in "
                             "their folders and a rerun resumes; free some space or choose another --out") from None

    rows, skipped, todo = {}, [], []
    for job in jobs:
        row = saved_row(job, out / job.id, plots)
        if row is not None:
            rows[job.id] = row
            skipped.append(job.id)
        else:
            todo.append(job)
    executor = executor or LocalExecutor()
    done, last = len(skipped), 0.0

    def record(final=False):
        ordered = [rows[j.id] for j in jobs if j.id in rows]
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=RESULT_COLUMNS, lineterminator="\n", extrasaction="ignore")
        w.writeheader()
        w.writerows(ordered)
        write("results.csv", buf.getvalue().encode())
        return ordered

    if progress:
        progress(done, len(jobs))
    for row in executor.run(run_job, [(job, str(out), plots) for job in todo]):
        row.pop("traceback", None)
        rows[row["id"]] = row
        done += 1
        if time.perf_counter() - last > RESULTS_EVERY:
            record()
            last = time.perf_counter()
        if progress:
            progress(done, len(jobs))
    ordered = record()
    if plots:
        from .outputs.plots import batch_summary_png

        write("summary.png", batch_summary_png(ordered, jobs))
    return {"rows": ordered, "skipped": skipped}


def terminal_progress(stream=None, unit: str = "jobs"):
    """A progress bar on ``stream`` (default stderr) when it is a terminal, else None."""
    stream = sys.stderr if stream is None else stream
    if not stream.isatty():
        return None

    def show(done, total):
        width = 30
        filled = int(width * done / max(total, 1))
        stream.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} {unit}")
        if done >= total:
            stream.write("\n")
        stream.flush()

    return show
