"""What a user waits for: the CPU time of whole ``stratplan`` processes, against the floor of
``python -c "import numpy"`` (issue 13), and the throughput of a whole batch.

    python benchmarks/command.py            # about 5 minutes on 2 cores; rewrites its section of REPORT.md
    python benchmarks/command.py --print    # only print the table

CPU time is user + system time of the process and every process it waited for (``RUSAGE_CHILDREN``),
the median of ``--repeats`` runs; a batch is timed on the wall clock (jobs per second). Each command runs
in a fresh temporary folder with its own disk cache (``STRATPLAN_CACHE``), warmed by one run first
unless the row says *cold*. Python's bytecode cache is on, as on any installed package: the
environment's ``PYTHONDONTWRITEBYTECODE`` (set on some build machines) is dropped, else every run
would compile stratplan's own modules again (0.15 s a process here).
"""
from __future__ import annotations

import argparse
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROBOTS = HERE.parent / "robots"
SECTION = "## What a command costs"

#: (row, arguments after ``stratplan`` (ROBOT is the hexapod), CPU seconds allowed or a multiple of the floor)
COMMANDS = [
    ("plan, no plots", ["plan", "ROBOT", "--task", "straight", "--no-plots", "--quiet"], ("floor", 3.0)),
    ("plan, four plots", ["plan", "ROBOT", "--task", "straight", "--quiet"], ("seconds", 1.2)),
    ("plan, plots and --animate", ["plan", "ROBOT", "--task", "straight", "--quiet", "--animate"], ("seconds", 2.5)),
    ("check-controllability", ["check-controllability", "ROBOT"], ("floor", 3.0)),
]


def cpu_seconds(argv, env, cwd) -> float:
    """User + system seconds of one whole process (and its children)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    done = subprocess.run(argv, env=env, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode not in (0, 1):
        raise SystemExit(f"{' '.join(argv)} exited {done.returncode}: {done.stderr.strip()[-300:]}")
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def median(xs):
    xs = sorted(xs)
    n = len(xs)
    return xs[n // 2] if n % 2 else 0.5 * (xs[n // 2 - 1] + xs[n // 2])


def stratplan_argv(args):
    exe = shutil.which("stratplan")
    return [exe, *args] if exe else [sys.executable, "-c", "from stratplan.cli.main import main; main()", *args]


#: the batches timed: (options, the issue's jobs per second, or None for a row that only informs)
BATCHES = [([], 10.0), (["--plots", "path"], None), (["--no-plots"], 80.0)]


def batch_jobs(folder: Path, count: int) -> Path:
    """``count`` hexapod goals on a grid, as a CSV jobs file next to a copy of the robot file."""
    shutil.copy(ROBOTS / "hexapod.yaml", folder / "hexapod.yaml")
    side = int(count ** 0.5 + 0.999)
    rows = ["id,robot,goal"]
    for k in range(count):
        i, j = divmod(k, side)
        rows.append(f'g{k},hexapod.yaml,"x={0.05 + 0.02 * i:.2f},y={-0.2 + 0.02 * j:.2f}"')
    path = folder / "jobs.csv"
    path.write_text("\n".join(rows) + "\n")
    return path


def measure(repeats: int, batch_count: int):
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        env = dict(os.environ, STRATPLAN_CACHE=str(tmp / "cache"), MPLBACKEND="Agg")
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        floor = median([cpu_seconds([sys.executable, "-c", "import numpy"], env, tmp) for _ in range(repeats)])
        rows.append({"row": 'python -c "import numpy" (the floor)', "cpu": floor, "target": None, "met": None})
        robot = str(ROBOTS / "hexapod.yaml")
        for name, args, (kind, value) in COMMANDS:
            argv = stratplan_argv([robot if a == "ROBOT" else a for a in args] +
                                  (["--out", str(tmp / "out")] if args[0] == "plan" else []))
            cpu_seconds(argv, env, tmp)  # warms the cache
            cpu = median([cpu_seconds(argv, env, tmp) for _ in range(repeats)])
            target = value * floor if kind == "floor" else value
            rows.append({"row": name + " (warm cache)", "cpu": cpu, "target": target, "met": cpu <= target,
                         "rule": f"{value:g} x floor" if kind == "floor" else f"{value:g} s"})
        cold = []
        for k in range(repeats):
            cold_env = dict(env, STRATPLAN_CACHE=str(tmp / f"cold{k}"))
            cold.append(cpu_seconds(stratplan_argv(["plan", robot, "--task", "straight", "--quiet",
                                                    "--out", str(tmp / "out")]), cold_env, tmp))
        rows.append({"row": "plan, four plots (cold: empty cache)", "cpu": median(cold), "target": None, "met": None})
        jobs = batch_jobs(tmp, batch_count)
        for k, (options, need) in enumerate(BATCHES):
            argv = stratplan_argv(["batch", str(jobs), "--jobs", "2", "--out", str(tmp / f"batch{k}")] + options)
            started = time.perf_counter()
            cpu = cpu_seconds(argv, env, tmp)
            wall = time.perf_counter() - started
            rate = batch_count / wall
            rows.append({"row": " ".join([f"batch of {batch_count} hexapod goals, --jobs 2"] + options), "cpu": cpu,
                         "rate": rate, "target": need, "met": None if need is None else rate >= need,
                         "rule": "" if need is None else f"{need:g} jobs/s"})
    return rows


def table(rows) -> str:
    lines = ["| command | CPU s | x floor | jobs/s | target | met |", "|---|---:|---:|---:|---|---|"]
    floor = rows[0]["cpu"]
    for r in rows:
        rate = f"{r['rate']:.1f}" if "rate" in r else ""
        met = "" if r["met"] is None else ("yes" if r["met"] else "**no**")
        lines.append(f"| {r['row']} | {r['cpu']:.2f} | {r['cpu'] / floor:.1f} | {rate} | {r.get('rule', '')} | {met} |")
    return "\n".join(lines)


def section(rows, repeats) -> str:
    return (f"{SECTION}\n\nWritten by `python benchmarks/command.py` ({time.strftime('%Y-%m-%d')}): CPU time "
            f"(user + system, children included) of whole processes, median of {repeats}, each in a fresh "
            "folder with a warmed disk cache unless marked cold, Python's bytecode cache on; a batch on the "
            "wall clock. The targets are issue 13's.\n\n" + table(rows) + "\n")


def update_report(text: str, path: Path, heading: str = SECTION):
    """Replace the section under ``heading`` in REPORT.md (or append it)."""
    report = path.read_text() if path.exists() else "# stratplan benchmark report\n"
    start = report.find(heading)
    if start < 0:
        report = report.rstrip("\n") + "\n\n" + text
    else:
        end = report.find("\n## ", start + len(heading))
        report = report[:start] + text + ("" if end < 0 else report[end:])
    path.write_text(report)


def section_main(doc: str, write, heading: str, argv=None) -> int:
    """The command line of a script that measures one section of REPORT.md (``write()`` measures and
    returns its text): ``--print`` only prints it, else it replaces that section of ``--report``."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--print", action="store_true", help="print the table, do not touch REPORT.md")
    ap.add_argument("--report", default=str(HERE / "REPORT.md"))
    args = ap.parse_args(argv)
    text = write()
    print(text)
    if not args.print:
        update_report(text, Path(args.report), heading)
    return 0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--batch", type=int, default=200, help="jobs in each batch (default 200)")
    ap.add_argument("--print", action="store_true", help="print the table, do not touch REPORT.md")
    ap.add_argument("--report", default=str(HERE / "REPORT.md"))
    args = ap.parse_args(argv)
    rows = measure(args.repeats, args.batch)
    text = section(rows, args.repeats)
    print(text)
    if not args.print:
        update_report(text, Path(args.report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
