"""Batch planning: many plans (sweeps over parameters, goals, gaits) on local processes or Dask.

:mod:`.jobs` reads a jobs file (CSV or YAML with defaults and sweeps; its docstring has the format),
:mod:`.run` runs it: each job writes the plan command's outputs into ``DIR/<id>/`` with a
``job.json`` fingerprint, jobs already done are skipped on a re-run, ``DIR/results.csv`` has a row
per job.
"""
from .jobs import BATCH_FILES, JOB_COLUMNS, MAX_JOBS, Job, fingerprint, read_jobs
from .run import (OUTPUT_FILES, RESULT_COLUMNS, DaskExecutor, LocalExecutor, is_up_to_date, run_batch, run_job,
                  saved_row, terminal_progress)

__all__ = ["Job", "read_jobs", "fingerprint", "run_batch", "run_job", "saved_row", "is_up_to_date", "LocalExecutor",
           "DaskExecutor", "terminal_progress", "JOB_COLUMNS", "RESULT_COLUMNS", "OUTPUT_FILES", "BATCH_FILES",
           "MAX_JOBS"]
