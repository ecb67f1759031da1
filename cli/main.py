"""The ``stratplan`` command: a thin layer over the Python API.

Exit codes: 0 success (controllable, decoupled, converged); 1 the answer is no (not controllable,
not decoupled, not converged); 2 bad input, with one line on stderr and no traceback; 3 an internal
error (a bug), also in one line; 130 interrupted, 143 terminated (SIGTERM, in a batch), 141 the output's
reader went away (SIGPIPE).
"""
from __future__ import annotations

import contextlib
import errno
import os
import signal
import sys
from pathlib import Path

import click

from stratplan import __version__
from stratplan.errors import StratplanError, UsageError
from stratplan.files import json_text

# The stages are imported inside the commands: a check answered from its memo (stratplan.reports)
# then never imports sympy, numpy or matplotlib.

ROBOT = click.argument("robot", type=click.Path(dir_okay=False))


def _joined(ctx, param, values):
    """A K=V,... option may be repeated: ``--limit a=0:1 --limit b=0:1`` is ``--limit a=0:1,b=0:1``
    (before, the last one alone counted and the others were dropped without a word); a name given
    twice is refused by parse_assignments."""
    return ",".join(values) if values else None


def assignments(*names, **kw):
    """A click option of K=V,... pairs that may be given more than once."""
    kw["help"] = kw["help"] + " Repeatable."
    return click.option(*names, multiple=True, callback=_joined, **kw)


PARAM = assignments("--param", "param", metavar="K=V,...", help="Override parameters of the robot file.")
JSON = click.option("--json", "as_json", is_flag=True, help="Print the result as JSON.")
#: check-controllability's default time limit (seconds)
CHECK_SECONDS = 60.0


class _about:
    """Attach the robot file to errors raised while working on it that carry no file yet."""

    def __init__(self, path):
        self.path = path

    def __enter__(self):
        return self

    def __exit__(self, kind, exc, tb):
        if isinstance(exc, StratplanError) and not exc.source:
            exc.source = self.path
        return False


class _Terminated(KeyboardInterrupt):
    """SIGTERM (a scheduler's time limit, ``kill``) in a batch: handled as Ctrl-C, so the workers stop."""


def _terminated(signum, frame):
    raise _Terminated()


class _OutputFailed(Exception):
    """Writing to the standard output or error failed (a closed pipe, a full disk)."""

    def __init__(self, exc: OSError, err: bool):
        super().__init__(exc.strerror or str(exc))
        self.errno, self.stream = exc.errno, "standard error" if err else "standard output"


def _say(text="", err=False, nl=True):
    """click.echo, with a failed write raised as _OutputFailed for main() (click itself would exit 1,
    which here means "no")."""
    try:
        click.echo(text, err=err, nl=nl)
    except OSError as exc:
        raise _OutputFailed(exc, err) from None


def _warn(message):
    _say(f"stratplan: warning: {message}", err=True)


@contextlib.contextmanager
def _robot_file(path, param):
    """The robot file loaded (with --param), errors inside naming it; the symbolic work done inside
    is saved to the disk cache when it succeeds."""
    from stratplan.model import load_robot

    with _about(path):
        model = load_robot(path, _params(param))
        if model.cache.refused:
            _warn(model.cache.refused)
        yield model
    if not model.save_cache() and model.cache.unwritten:
        _warn(model.cache.unwritten)


def _params(text):
    from stratplan.planning.problem import parse_numbers

    return parse_numbers(text, "--param")


def _limits(text):
    """``phi=-1.2:1.2, h1=0:`` -> {"phi": (-1.2, 1.2), "h1": (0.0, None)}."""
    from stratplan.planning.problem import parse_limits

    return parse_limits(text, "--limit")


def _plots(no_plots, names):
    """--no-plots and --plots NAMES as the names of the plots to write."""
    from stratplan.outputs import plot_names

    if no_plots and names is not None:
        raise UsageError("give --plots or --no-plots, not both")
    return () if no_plots else plot_names(True if names is None else names)


def _numbers(text, what):
    from stratplan.planning.problem import parse_numbers

    return {k: float(v) for k, v in parse_numbers(text, what).items()}


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="stratplan")
def cli():
    """Trajectory generation for kinematic robots on stratified configuration spaces."""


@cli.command("check-controllability", short_help="Is the robot controllable at a point (Eq. 9)?")
@ROBOT
@assignments("--at", "at", metavar="K=V,...", help="The point (default: all coordinates 0).")
@PARAM
@click.option("--depth", type=click.IntRange(1, 12), help="Largest bracket degree (default: the state dimension).")
@click.option("--time-limit", type=click.FloatRange(0, 1e6, min_open=True), default=CHECK_SECONDS, show_default=True,
              help="Seconds of work; then the strata closed so far, undecided (exit 1).")
@JSON
def check_controllability_cmd(robot, at, param, depth, time_limit, as_json):
    """Rank of each stratum's involutive closure and of their sum (Eq. 9). Exit 0 if controllable."""
    from stratplan.reports import controllability_report

    with _about(robot):
        rep = controllability_report(robot, param, at, depth, warn=_warn, time_limit=time_limit)
    if as_json:
        _say(json_text(rep))
    else:
        point = ", ".join(f"{k}={v:g}" for k, v in rep["point"].items())
        _say(f"{rep['robot']}: involutive closures at ({point})")
        _say(f"  {'stratum':<14}{'contacts':<18}{'rank':>5}{'depth':>7}  note")
        for s in rep["strata"]:
            note = "complete" if s["complete"] else f"cut at depth {s['depth']}"
            _say(f"  {s['stratum']:<14}{','.join(s['contacts']) or '-':<18}{s['rank']:>5}{s['depth']:>7}  {note}")
        _say(f"  {'sum (Eq. 9)':<32}{rep['rank']:>5}  of dimension {rep['dimension']}; margin {rep['margin']:.2g} "
             "(the smallest singular value of the unit directions; near 0: nearly rank-deficient)")
        if rep["controllable"]:
            _say("controllable")
        elif rep.get("stopped"):
            _say(f"UNDECIDED: {rep['stopped']}, rank {rep['rank']} of {rep['dimension']} so far; raise --time-limit, "
                 f"or give a lower --depth (default: the state dimension, {rep['dimension']})")
        else:
            cut = [s["depth"] for s in rep["strata"] if not s["complete"]]
            deeper = (f" (a closure was cut at depth {max(cut)}: deeper brackets may add them; try --depth "
                      f"{min(12, 2 * max(cut))})" if cut and max(cut) < 12 else "")
            _say(f"NOT controllable: missing directions: {'; '.join(rep['missing'])}{deeper}")
    sys.exit(0 if rep["controllable"] else 1)


@cli.command("check-decoupling", short_help="Are the strata decoupled?")
@ROBOT
@PARAM
@JSON
def check_decoupling_cmd(robot, param, as_json):
    """Brackets between fields of different strata, after merging equal fields. Exit 0 if decoupled."""
    from stratplan.reports import decoupling_report

    with _about(robot):
        rep = decoupling_report(robot, param, warn=_warn)
    if as_json:
        _say(json_text(rep))
    else:
        for m in rep["merged"]:
            _say(f"merged {m['field']} = {m['owner']}")
        for c in rep["couplings"]:
            _say(f"[{c['a']}, {c['b']}] = ({', '.join(c['bracket'])})")
        _say("decoupled" if rep["decoupled"] else f"NOT decoupled: {len(rep['couplings'])} non-zero bracket(s)")
    sys.exit(0 if rep["decoupled"] else 1)


@cli.command("plan", short_help="Plan controls, replay them, write the outputs.")
@ROBOT
@click.option("--task", help="A task of the robot file.")
@assignments("--start", metavar="K=V,...", help="Start state (default all 0).")
@assignments("--goal", metavar="K=V,...", help="Goal state (coordinates not named keep their start value).")
@assignments("--path", "path", metavar="K=EXPR(t),...", help="A path, t from 0 to 1 (fixes start and goal).")
@click.option("--segments", type=int, help="Cut the path into at least N equal pieces (the planner subdivides "
              "where needed).")
@click.option("--fixed-segments/--no-fixed-segments", default=None,
              help="Exactly --segments pieces, each iterated from the reached state (the paper's scheme); "
              "--no-fixed-segments overrides a task's fixed_segments: true.")
@click.option("--order", metavar="K|auto", help="Nilpotent approximation order for every stratum, or auto: "
              "the smallest that spans along the path (up to 6).")
@click.option("--tol", type=float, help="Target error (default 1e-6).")
@click.option("--iterations", type=int, help="Passes per segment (default 10; 1 is the paper's single pass).")
@click.option("--switching", metavar="blocks|rapid:K|exact",
              help="How strata alternate: blocks (the paper, exact when decoupled), rapid:K (K rounds of "
                   "blocks per pass) or exact (one algebra over all strata). Default: from the decoupling verdict.")
@click.option("--clearance", type=float, help="Lift free contacts this high during a swing (default 0.05; 0 disables).")
@assignments("--limit", "limit", metavar="K=LOW:HIGH,...", help="State limits on top of the robot file's "
              "(an empty side is open: phi=-1.2:1.2, h1=0:).")
@click.option("--tube", type=float, help="The largest distance from a --path (default for a path without "
              "--segments: a quarter of its extent).")
@click.option("--max-moves", type=int, help="The most moves the plan may have: a pass past it ends the plan with the best one kept (default 100000).")
@click.option("--time-limit", type=float, help="Stop with the best plan after this many seconds (default 30).")
@click.option("--profile", type=click.Choice(["constant", "smooth"]),
              help="Each move's input: constant (default), or smooth: a (1 - cos(2 pi s / T)), 0 at both ends.")
@assignments("--max-input", "max_input", metavar="U=LIMIT,...", help="Input limits on top of the robot file's "
              "input_limits: moves are stretched in time so that |u| stays below them.")
@click.option("--move-duration", type=float, help="The shortest duration of a move, in seconds (default 1).")
@click.option("--rate", type=float, help="Also write inputs.csv, the inputs sampled at this rate (Hz).")
@click.option("--optimize", type=click.Choice(["effort"]), help="Polish the converged plan for the least "
              "integral of |u|^2 with CasADi (pip install 'stratplan[optimize]'); kept only if its replay "
              "reaches the goal within --tol.")
@PARAM
@click.option("--out", "out", type=click.Path(file_okay=False), help="Output folder (default outputs/<robot>/<task>).")
@click.option("--no-plots", is_flag=True, help="Skip the PNG plots.")
@click.option("--plots", "plots", metavar="NAMES", help="Only these plots, comma-separated from path, states, gait, "
              "convergence (default: all).")
@click.option("--animate", is_flag=True, help="Also write animation.gif, a top view of the robot moving.")
@click.option("-q", "--quiet", is_flag=True, help="Print nothing but errors.")
def plan_cmd(robot, task, start, goal, path, segments, fixed_segments, order, tol, iterations, switching, clearance,
             limit, tube, max_moves, time_limit, profile, max_input, move_duration, rate, optimize, param, out, no_plots,
             plots, animate, quiet):
    """Plan controls, replay them on the true equations and write CSV, JSON and PNG outputs.

    Exit 0 when the goal is reached within --tol, 1 when not (outputs are still written).
    """
    if segments is not None and segments < 1:
        raise UsageError("--segments must be at least 1")
    if order is not None and order != "auto":
        if not (order.isascii() and order.isdigit()) or not 1 <= int(order) <= 8:
            raise UsageError(f"--order must be an integer between 1 and 8, or auto (got {order!r})")
        order = int(order)
    if tol is not None and not tol > 0:
        raise UsageError("--tol must be positive")
    if rate is not None:
        from stratplan.planning.timing import check_rate

        check_rate(rate)  # before the planning, not after it
    if iterations is not None and iterations < 1:
        raise UsageError("--iterations must be at least 1")
    from stratplan.batch import terminal_progress
    from stratplan.outputs import check_output_folder, write_outputs
    from stratplan.outputs.files import not_drawn
    from stratplan.planning.planner import plan as run_plan
    from stratplan.planning.problem import only_task, parse_assignments

    named_plots = plots is not None
    plots = _plots(no_plots, plots)
    with _robot_file(robot, param) as model:
        if task is None:
            task = only_task(model, None, goal, path)  # a file of one task: that task
            if task is not None and not quiet:
                _say(f"note: planning the file's only task, {task!r} (--task {task})")
        out_dir = Path(out) if out is not None else Path("outputs") / model.name / (task or "custom")
        try:  # before the planning, not after it
            check_output_folder(out_dir)
        except UsageError as exc:  # about --out, not the robot file the errors here are attached to
            exc.source = exc.source or "--out"
            raise
        result = run_plan(model, task, start=parse_assignments(start, "--start"),
                          goal=parse_assignments(goal, "--goal"), path=parse_assignments(path, "--path"),
                          segments=segments, order=order, tol=tol, iterations=iterations, switching=switching,
                          clearance=clearance, fixed_segments=fixed_segments, limits=_limits(limit), tube=tube,
                          max_moves=max_moves, time_limit=time_limit, profile=profile,
                          input_limits=_numbers(max_input, "--max-input"), move_duration=move_duration,
                          optimize=optimize,
                          progress=None if quiet else terminal_progress(unit="segments"))
    write_outputs(result, out_dir, plots=plots, animate=animate, rate=rate)
    if not quiet:
        status = "converged" if result.converged else "NOT converged"
        timed = "" if result.problem.profile == "constant" and not result.problem.input_limits and \
            result.problem.move_duration == 1.0 else f" ({result.duration:.4g} s, {result.problem.profile})"
        _say(f"{model.name}/{result.problem.task}: {status}, error {result.error:.3e}, "
             f"{len(result.moves)} moves{timed} in {result.iterations} passes over {result.problem.segments} "
             f"segment(s), {result.switching} switching; outputs in {out_dir}")
        for note in result.notes:
            _say(f"note: {note}")
        if named_plots:  # asked for by name: say why one was not drawn
            for name in plots:
                if (why := not_drawn(result, name)) is not None:
                    _say(f"note: no {name}.png: {why}")
    if result.stop is not None and quiet:
        _say(f"stratplan: not converged: {result.stop['reason']}; {result.stop['hint']}", err=True)
    sys.exit(0 if result.converged else 1)


@cli.command("info", short_help="Strata, inputs and Hall basis of a robot.")
@ROBOT
@PARAM
@JSON
def info_cmd(robot, param, as_json):
    """Strata, contacts, inputs, and the P. Hall basis elements with their fields per stratum."""
    from stratplan.reports import info_report

    with _about(robot):
        info = info_report(robot, param, warn=_warn)
    if as_json:
        _say(json_text(info))
        return
    _say(f"{info['robot']}: {len(info['state'])} states ({', '.join(info['state'])})")
    if info["parameters"]:
        _say("parameters: " + ", ".join(f"{k}={v:g}" for k, v in info["parameters"].items()))
    if info["contacts"]:
        _say("contacts: " + ", ".join(f"{k}: {v}" for k, v in info["contacts"].items()))
    _say(f"inputs: {', '.join(info['inputs'])}")
    shown = len(info["strata"])
    more = f" (showing the {shown} around the bottom)" if shown < info["strata_total"] else ""
    _say(f"strata: {info['strata_total']}{more}")
    for s in info["strata"]:
        _say(f"  {s['name']}: contacts [{', '.join(s['contacts'])}], order {s['order']}, "
             f"inputs {', '.join(s['inputs'])}")
        for e in s["hall_elements"]:
            merged = f"  (= {e['merged_into']})" if e.get("merged_into") else ""
            _say(f"    {e['element']}: ({', '.join(e['field'])}){merged}")
        if s["zero_elements"]:
            _say(f"    ({s['zero_elements']} more Hall elements vanish)")


@cli.command("batch", short_help="Run many plans from a CSV or YAML jobs file.")
@click.argument("jobs_file", type=click.Path(dir_okay=False))
@click.option("--jobs", "workers", type=click.IntRange(1, 512), help="Parallel workers (default: the cores).")
@click.option("--out", "out", type=click.Path(file_okay=False), default="outputs/batch", show_default=True)
@click.option("--dask-scheduler", metavar="ADDRESS", help="Run on an existing Dask cluster (tcp://host:port).")
@click.option("--dask-local", is_flag=True, help="Start a local Dask cluster for the batch.")
@click.option("--no-plots", is_flag=True, help="Skip the PNG plots of every job.")
@click.option("--plots", "plots", metavar="NAMES", help="Only these plots per job, comma-separated from path, "
              "states, gait, convergence (default: all).")
@click.option("--allow-any-path", is_flag=True, help="Let jobs name robot files outside the jobs file's folder.")
def batch_cmd(jobs_file, workers, out, dask_scheduler, dask_local, no_plots, plots, allow_any_path):
    """Run a CSV or YAML jobs file; each job's outputs go to OUT/<id>/, OUT/results.csv lists them.

    Failing jobs are recorded and do not stop the others; jobs whose outputs are up to date are
    skipped. Exit 0 when every job converged, 1 otherwise."""
    from stratplan.batch import DaskExecutor, LocalExecutor, read_jobs, run_batch, terminal_progress

    if dask_scheduler and dask_local:
        raise UsageError("give --dask-scheduler or --dask-local, not both")
    plots = _plots(no_plots, plots)
    jobs = read_jobs(jobs_file, allow_any_path=allow_any_path)
    use_dask = dask_scheduler is not None or dask_local
    executor = DaskExecutor(dask_scheduler, workers) if use_dask else LocalExecutor(workers)
    with contextlib.suppress(ValueError):  # (only the main thread may set it: main() run from a thread)
        signal.signal(signal.SIGTERM, _terminated)  # stop the workers too, as Ctrl-C does
    try:
        report = run_batch(jobs, out, executor, plots=plots, progress=terminal_progress())
    finally:
        if hasattr(executor, "close"):
            executor.close()
    rows = report["rows"]
    if report["skipped"]:
        _say(f"skipped {len(report['skipped'])} up-to-date job(s): {', '.join(report['skipped'])}")
    for r in rows:
        if r["status"] != "ok":
            _say(f"{r['id']}: {r['status']}: {r['message']}")
    ok = sum(r["status"] == "ok" for r in rows)
    _say(f"{ok} of {len(rows)} jobs ok; results in {Path(out) / 'results.csv'}")
    sys.exit(0 if ok == len(rows) else 1)


@cli.command("expand", short_help="Print a leg template as an explicit file.")
@ROBOT
def expand_cmd(robot):
    """Print the robot file in the explicit format, every stratum listed (expands a leg template)."""
    from stratplan.spec.expand import expand_spec
    from stratplan.spec import load_spec

    _say(expand_spec(load_spec(robot)), nl=False)


def _one_line(text) -> str:
    """A message as one line: control characters (a newline in a folder's name) written as escapes."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(text))


def _exit(code: int, message: str | None = None):
    """Exit with ``code`` after one line on stderr (skipped when stderr itself cannot be written)."""
    if message is not None:
        with contextlib.suppress(OSError):
            click.echo(f"stratplan: {message}", err=True)
    sys.exit(code)


def main(argv=None):
    """Entry point: run the command, turning every input error into one line and exit code 2."""
    try:
        _run(argv)
    finally:
        if argv is None:  # the process's own command line: its work is done (or stopped), only the exit is
            # left; a Ctrl-C now printed "Exception ignored in: <module 'threading'> ... KeyboardInterrupt"
            signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run(argv):
    try:
        cli.main(args=argv, prog_name="stratplan", standalone_mode=False)
    except StratplanError as exc:
        _exit(2, f"error: {_one_line(exc)}")
    except click.exceptions.Exit as exc:
        sys.exit(exc.exit_code)
    except click.ClickException as exc:
        _exit(2, f"error: {_one_line(exc.format_message())} (see stratplan --help)")
    except (click.exceptions.Abort, KeyboardInterrupt) as exc:  # click turns Ctrl-C into Abort (no prompts here)
        if isinstance(exc, _Terminated) or isinstance(exc.__cause__, _Terminated):
            _exit(128 + signal.SIGTERM, "terminated")
        _exit(130, "interrupted")
    except _OutputFailed as exc:
        if exc.errno == errno.EPIPE:  # a reader that stopped early (| head): quiet, as a Unix tool killed by SIGPIPE
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())  # nothing left to flush at exit
            _exit(141)
        _exit(2, f"error: cannot write to {exc.stream}: {_one_line(exc)}")
    except MemoryError:  # a request too large for this machine, not a bug: nothing was written
        _exit(2, "error: out of memory: the request is too large for this machine; lower --order or --depth, "
                 "or use a model with fewer states, inputs or strata")
    except Exception as exc:  # a bug, not bad input: one line, exit 3; STRATPLAN_DEBUG=1 shows it
        if os.environ.get("STRATPLAN_DEBUG"):
            raise
        _exit(3, f"internal error: {type(exc).__name__}: {_one_line(exc)} (a bug: please report it; "
                 "STRATPLAN_DEBUG=1 shows the traceback)")
    sys.exit(0)


if __name__ == "__main__":
    main()
