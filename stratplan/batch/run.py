"""Running a batch: each job planned and written like the plan command, on local processes or Dask,
results.csv kept as jobs finish, and jobs already done skipped on a re-run."""
from __future__ import annotations

import csv
import gc
import io
import json
import logging
import os
import re
import signal
import sys
import threading
import time
import traceback
from pathlib import Path

from ..errors import StratplanError, UsageError
from ..files import json_text, read_text_file
from .jobs import BATCH_FILES, JOB_COLUMNS, Job, cell_text, fingerprint, float_cell, int_cell

__all__ = ["run_batch", "run_job", "saved_row", "is_up_to_date", "LocalExecutor", "DaskExecutor", "terminal_progress",
           "RESULT_COLUMNS", "OUTPUT_FILES"]

RESULT_COLUMNS = ["id", "status", "error", "iterations", "moves", "seconds", "message"]
OUTPUT_FILES = ("controls.csv", "trajectory.csv", "summary.json", "job.json")
#: results.csv is rewritten at most this often while jobs finish (and once at the end)
RESULTS_EVERY = 0.5
#: seconds between a worker's checks that its batch is still running
ORPHAN_CHECK = 1.0
#: seconds an interrupted batch waits for its process pool's thread to end, once its workers are stopped
POOL_STOP_WAIT = 10.0


def saved_row(job: Job, out: Path, plots=()) -> dict | None:
    """The result row of a job whose outputs are complete and were made from this very job (robot
    file, values, version): its folder holds job.json with the same fingerprint (the folder is written
    as one whole, so a job killed midway left none) and it was written with the ``plots`` asked for
    now (names; a job first run with --no-plots is run again when plots are asked for)."""
    try:  # a regular file of at most 1 MB: a FIFO planted as job.json would block the batch forever
        saved = json.loads(read_text_file(out / "job.json", "job record", max_bytes=1_000_000))
    except (StratplanError, ValueError, RecursionError):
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
    from ..model.robot import load_robot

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


_OPTION = re.compile(r"--(%s)\b(?!-)" % "|".join(JOB_COLUMNS[2:]))


def _as_column(message: str) -> str:
    """A planner's message about options (``--tol inf is out of range``, ``give --task (...), --goal
    or --path``) named as the jobs file names them: the columns (``tol inf is out of range``)."""
    return _OPTION.sub(r"\1", message)


def _short(message: str, limit: int = 300) -> str:
    """A message for results.csv: one line, at most ``limit`` characters."""
    line = " ".join(message.split())
    return line if len(line) <= limit else line[:limit] + "..."


def run_job(job: Job, out_dir: str, plots=True) -> dict:
    """Plan one job and write its outputs (``plots``: True, False or names, as write_outputs takes);
    never raises: failures become a result row."""
    from ..outputs.files import plot_names, write_outputs
    from ..planning.planner import plan
    from ..planning.problem import only_task, parse_assignments, parse_limits, parse_numbers

    t0 = time.perf_counter()
    out = Path(out_dir) / job.id
    row = {"id": job.id, "status": "failed", "error": "", "iterations": "", "moves": "", "seconds": "",
           "message": ""}
    try:
        params = parse_numbers(job.param, "param")
        planned = fingerprint(job)  # of the robot file as this job plans it
        robot = _robot(job.robot, params)
        segments = int_cell(job.segments, "segments")
        order = job.order or None
        if order and order != "auto":
            order = int_cell(order, "order (or auto)")
        task = only_task(robot, job.task or None, job.goal, job.path)  # a file of one task: that task
        result = plan(robot, task, start=parse_assignments(job.start, "start"),
                      goal=parse_assignments(job.goal, "goal"), path=parse_assignments(job.path, "path"),
                      segments=segments, order=order, tol=float_cell(job.tol, "tol"),
                      switching=job.switching or None, profile=job.profile or None, optimize=job.optimize or None,
                      limits=parse_limits(job.limit, "limit") or None)
        robot.save_cache()
        row.update(status="ok" if result.converged else "not-converged", error=f"{result.error:.6g}",
                   iterations=result.iterations, moves=len(result.moves))
        if not result.converged:
            why = f": {result.stop['reason']}" if result.stop else ""
            row["message"] = f"error {result.error:.3g} above tol {result.problem.tol:g}{why}"
        row["seconds"] = f"{time.perf_counter() - t0:.3f}"
        if fingerprint(job) != planned:  # recorded as up to date with a file it did not plan from, a rerun would skip it
            raise UsageError(f"the robot file {job.robot} changed while the job ran; run the batch again")
        record = {"job": job.values(), "swept": job.swept, "fingerprint": planned, "row": row,
                  "plots": list(plot_names(plots))}
        write_outputs(result, out, plots=plots, extra={"job.json": (json_text(record) + "\n").encode()})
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

        pool = ProcessPoolExecutor(max_workers=self.workers, initializer=_worker_setup)
        try:
            futures = [pool.submit(fn, *item) for item in items]
            for f in as_completed(futures):
                yield f.result()
        except BaseException:  # Ctrl-C (or the caller stopped): drop the queued jobs, stop the running ones
            # a job's folder is written whole or not at all, so a worker stopped midway leaves no half job;
            # without this a Ctrl-C waited for every job to run (the pool has no public way to stop them,
            # and shutdown forgets its processes)
            workers = list((getattr(pool, "_processes", None) or {}).values())
            manager = getattr(pool, "_executor_manager_thread", None)  # shutdown(wait=False) forgets it
            pool.shutdown(wait=False, cancel_futures=True)
            for process in workers:
                process.terminate()
            # the pool's own thread ends once it sees its workers gone; left running, it raced the
            # interpreter's exit, which wakes it through a pipe that it may be closing (Python 3.11:
            # "Exception ignored in: <module 'threading'> ... OSError: [Errno 9] Bad file descriptor")
            if manager is not None:
                manager.join(timeout=POOL_STOP_WAIT)
            raise
        finally:
            pool.shutdown(wait=True)


def _worker_setup():
    """In each worker: Ctrl-C is the batch's to handle (it stops the workers), not each job's; and a
    worker whose batch was killed (kill -9, which nothing can catch) ends within a second instead of
    waiting for jobs forever."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # the batch stops a worker with SIGTERM (a fork keeps its handler)

    parent = os.getppid()  # the batch, or the fork server that dies with it (start methods other than fork)

    def watch():
        while os.getppid() == parent:
            time.sleep(ORPHAN_CHECK)
        os._exit(1)

    threading.Thread(target=watch, daemon=True, name="stratplan-parent-watch").start()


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
                                         processes=processes, dashboard_address=None,
                                         silence_logs=logging.ERROR)  # not a warning per job cancelled by Ctrl-C
            self.client = Client(self._cluster)
        else:
            if not isinstance(address, str) or not address.strip():
                raise UsageError("--dask-scheduler needs the scheduler's address, e.g. tcp://host:8786")
            failure = None
            try:
                self.client = Client(address, timeout="10s")
            except (OSError, TimeoutError) as exc:
                failure = UsageError(f"cannot reach the Dask scheduler {address}: {exc}")
            except (ValueError, TypeError) as exc:  # a malformed address, an unknown scheme, tls:// without TLS
                failure = UsageError(f"--dask-scheduler {address!r} is not a scheduler address ({exc}); give one "
                                     "like tcp://host:8786")
            if failure is not None:
                # the Client its constructor left half-built is collected now, where its event loop runs:
                # left to the garbage collector, it was found in the next local batch's forked workers and
                # waited 20 s there to close (a notebook's next batch 20 s longer, a traceback printed)
                gc.collect()
                raise failure

    def run(self, fn, items):
        from dask.distributed import as_completed as dask_completed

        futures = [self.client.submit(fn, *item, pure=False) for item in items]
        try:
            for f in dask_completed(futures):
                yield f.result()
        except BaseException:  # Ctrl-C (or the caller stopped): the cluster drops what is left
            self.client.cancel(futures)
            raise

    def close(self):
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()


def run_batch(jobs, out_dir, executor=None, plots=True, progress=None) -> dict:
    """Run the jobs (skipping those whose outputs are complete and up to date), recording each in
    ``results.csv`` as it finishes (so a batch killed midway resumes where it stopped), and write
    ``summary.png`` at the end (unless ``plots`` is False or empty; names choose each job's plots).
    Returns {"rows": [...], "skipped": [...ids]}. ``progress(done, total)`` is called per job."""
    from ..outputs.files import atomic_write, plot_names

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

    swept = list(dict.fromkeys(k for job in jobs for k in job.swept))  # a column per swept key, after the rest

    def record():
        ordered = [rows[j.id] for j in jobs if j.id in rows]
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=RESULT_COLUMNS + swept, lineterminator="\n", extrasaction="ignore")
        w.writeheader()
        w.writerows({**rows[j.id], **{k: cell_text(v) for k, v in j.swept.items()}} for j in jobs if j.id in rows)
        write("results.csv", buf.getvalue().encode())
        return ordered

    if progress:
        progress(done, len(jobs))
    finished = executor.run(run_job, [(job, str(out), plots) for job in todo])
    try:
        for row in finished:
            row.pop("traceback", None)
            rows[row["id"]] = row
            done += 1
            if time.perf_counter() - last > RESULTS_EVERY:
                record()
                last = time.perf_counter()
            if progress:
                progress(done, len(jobs))
    except KeyboardInterrupt:  # the jobs finished so far, in results.csv; a rerun resumes
        record()
        raise
    finally:  # now, not when the traceback goes: the executor stops its workers as it closes
        finished.close()
    ordered = record()
    if plots:
        from ..outputs.plots import batch_summary_png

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
