"""Writing a plan's outputs: controls.csv, trajectory.csv, summary.json and the plots, atomically.

Every file is first rendered in memory, then written to a temporary file in the output folder and
renamed over the old one, so a failed run leaves earlier outputs intact.
"""
from __future__ import annotations

import csv
import io
import os
import tempfile
from pathlib import Path

import numpy as np

from ..errors import UsageError
from ..files import json_text
from ..replay import move_inputs
from .folder import check_output_folder, current_umask, replace_folder

__all__ = ["not_drawn", "controls_csv", "trajectory_csv", "summary", "write_outputs", "atomic_write", "default_out_dir",
           "check_output_folder"]


def _num(v) -> str:
    return format(float(v), ".17g")


def controls_csv(result) -> str:
    """One row per move (or per interval of a polished plan, several inputs at once):
    segment,move,stratum,t_start,duration,profile,<inputs>; an input's value is its mean over the row (constant: its value; smooth: u(s) = value * (1 - cos(2 pi s / duration)))."""
    inputs = result.robot.inputs
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["segment", "move", "stratum", "t_start", "duration", "profile", *inputs])
    t = 0.0
    for k, mv in enumerate(result.moves, start=1):
        row = ["0"] * len(inputs)
        for name, value in move_inputs(mv):
            row[inputs.index(name)] = _num(value)
        w.writerow([mv.segment, k, mv.stratum, _num(t), _num(mv.duration), mv.profile, *row])
        t += mv.duration
    return buf.getvalue()


def inputs_csv(result, rate: float) -> str:
    """The input signal sampled at ``rate`` Hz: t,<every input>, from t = 0 to the plan's end (all
    inputs 0 at and after it), for a controller to play back."""
    from ..planning.timing import sample_inputs

    t, U = sample_inputs(result.moves, list(result.robot.inputs), rate)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["t", *result.robot.inputs])
    for ti, row in zip(t, U):
        w.writerow([_num(ti), *(_num(v) if v else "0" for v in row)])
    return buf.getvalue()


def trajectory_csv(result) -> str:
    """Dense samples of the replay: t,segment,stratum,<states>."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["t", "segment", "stratum", *result.robot.state])
    first = result.robot.bottom_stratum(result.problem.start).name
    for t, k, x in zip(result.times, result.move_of_sample, result.states):
        if k < 0:
            seg, stratum = 1, first
        else:
            seg, stratum = result.moves[k].segment, result.moves[k].stratum
        w.writerow([_num(t), seg, stratum, *(_num(v) for v in x)])
    return buf.getvalue()


def _state_dict(robot, x):
    return {name: float(v) for name, v in zip(robot.state, x)}


def summary(result) -> dict:
    """What summary.json holds (written by :func:`stratplan.files.json_text`: a number that is not
    finite, such as an open side of a limit, is null)."""
    robot, problem = result.robot, result.problem
    polish = getattr(result, "polish", None)
    return {
        "robot": robot.name,
        "robot_file": str(robot.source),
        "task": problem.task,
        "parameters": {k: float(v) for k, v in robot.parameters.items()},
        "start": _state_dict(robot, problem.start),
        "goal": _state_dict(robot, problem.goal),
        "path": problem.path_exprs,
        "final_state": _state_dict(robot, result.final),
        "error": result.error,
        "converged": result.converged,
        "tol": problem.tol,
        "segments": problem.segments,
        "iterations": result.iterations,
        "moves": len(result.moves),
        "duration": result.duration,
        "effort": result.effort,
        "effort_before_optimize": polish.effort_before if polish is not None else None,
        "optimize": polish.as_dict() if polish is not None else None,
        "profile": problem.profile,
        "input_limits": dict(problem.input_limits),
        "move_duration": problem.move_duration,
        "order": result.orders,
        "bottom_stratum": result.bottom,
        "strata": result.strata,
        "switching": result.switching,
        "clearance": result.clearance,
        "notes": result.notes,
        "extended_fields": result.extended_fields,
        "fixed_segments": problem.fixed,
        "limits": {k: [float(lo), float(hi)] for k, (lo, hi) in problem.limits.items()},
        "tube": result.tube,
        "max_path_deviation": result.max_path_deviation(),
        "stopped": result.stop,
        "passes": [{"segment": p.segment, "iteration": p.iteration, "error": p.error, "moves": p.moves,
                    "aimed": p.aimed, "shot": p.shot} for p in result.passes],
        "rejected_passes": [{"segment": p.segment, "iteration": p.iteration, "error": p.error,
                             "reason": p.reason} for p in result.rejected],
        "trial_passes": result.trials,
        "seconds": {k: round(v, 6) for k, v in result.seconds.items()},
    }


def atomic_write(path: Path, data: bytes):
    """Write bytes to ``path`` through a temporary file in the same folder and a rename (the file
    gets the user's umask)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~current_umask())
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def default_out_dir(result, root="outputs") -> Path:
    return Path(root) / result.robot.name / result.problem.task


#: the plots a plan may write (each as <name>.png)
PLOTS = ("path", "states", "gait", "convergence")


def plot_names(plots, what: str = "--plots") -> tuple:
    """The plots asked for: True (all of :data:`PLOTS`), False or None (none), or names, as a
    comma-separated string or a sequence; a UsageError naming ``what`` for any other name."""
    if plots is True:
        return PLOTS
    if plots is False or plots is None:
        return ()
    names = [p.strip() for p in plots.split(",")] if isinstance(plots, str) else [str(p).strip() for p in plots]
    names = [n for n in names if n]
    unknown = [n for n in names if n not in PLOTS]
    if unknown:
        raise UsageError(f"{what}: no plot named {unknown[0]!r}; choose from {', '.join(PLOTS)}")
    return tuple(p for p in PLOTS if p in names)


def not_drawn(result, name: str) -> str | None:
    """Why the plot ``name`` has nothing to show for this plan, or None when it is drawn."""
    if name == "gait" and not result.robot.contacts:
        return "the robot has no contacts"
    if name == "gait" and not result.moves:
        return "the plan has no moves"
    if name == "convergence" and not result.passes:
        return "no pass was planned (the start is the goal)"
    return None


def write_outputs(result, out_dir=None, plots=True, animate: bool = False, extra: dict | None = None,
                  rate: float | None = None) -> dict:
    """Render and write every output of a plan into ``out_dir``, replacing what a previous run left
    there as one whole (:mod:`.folder`); returns {file name: path}.

    Plots (``plots``: True for all, False for none, or names from :data:`PLOTS`): path.png,
    states.png, convergence.png, and gait.png for stratified robots; with ``animate`` also
    animation.gif; with ``rate`` (Hz) inputs.csv; ``extra``: more {name: bytes}."""
    plots = plot_names(plots)
    out = Path(out_dir) if out_dir is not None else default_out_dir(result)
    files = {
        "controls.csv": controls_csv(result).encode(),
        "trajectory.csv": trajectory_csv(result).encode(),
    }
    if rate is not None:
        files["inputs.csv"] = inputs_csv(result, rate).encode()
    if plots:
        from . import plots as drawings

        for name in ("path", "states", "convergence", "gait"):
            if name in plots and not_drawn(result, name) is None:
                files[f"{name}.png"] = getattr(drawings, f"{name}_png")(result)
    if animate and result.moves:
        from .plots import animation_gif

        files["animation.gif"] = animation_gif(result, drawing_functions(result.robot))
    files["summary.json"] = (json_text(summary(result)) + "\n").encode()
    files.update(extra or {})
    return replace_folder(out, files)


def drawing_functions(robot):
    """{contact: x -> (px, py)} from the robot file's optional ``drawing`` section, or None."""
    feet = getattr(robot.spec, "drawing", None)
    if not feet:
        return None
    from ..model.compile import compile_vector

    out = {}
    for c, (ex, ey) in feet.items():
        f = compile_vector([ex.subs(robot.subs), ey.subs(robot.subs)], robot.x)
        out[c] = lambda x, f=f: _quietly(f, x)
    return out


def _quietly(f, x) -> tuple:
    """A drawing's point at x; NaN where its expression is undefined there (log of a negative: that
    foot is not drawn in that frame), without numpy's warning on stderr."""
    with np.errstate(all="ignore"):
        return tuple(f(x).ravel())
