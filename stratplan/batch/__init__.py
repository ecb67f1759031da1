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

:mod:`.jobs` reads the jobs file, :mod:`.run` runs it.
"""
from .jobs import BATCH_FILES, JOB_COLUMNS, MAX_JOBS, Job, fingerprint, read_jobs
from .run import (OUTPUT_FILES, RESULT_COLUMNS, DaskExecutor, LocalExecutor, is_up_to_date, run_batch, run_job,
                  saved_row, terminal_progress)

__all__ = ["Job", "read_jobs", "fingerprint", "run_batch", "run_job", "saved_row", "is_up_to_date", "LocalExecutor",
           "DaskExecutor", "terminal_progress", "JOB_COLUMNS", "RESULT_COLUMNS", "OUTPUT_FILES", "BATCH_FILES",
           "MAX_JOBS"]
