"""stratplan against the trajectory optimisers a roboticist would use instead, and how it scales.

    python benchmarks/run.py --quick --json out.json     # under 10 minutes on 2 cores
    python benchmarks/run.py                             # the full run (finer grids, more sizes)

Needs the bench extra for the peers (``pip install -e '.[bench]'``: casadi, control); a peer that
is not installed is reported as missing. Writes benchmarks/REPORT.md and its figures under
benchmarks/figures/, and with --json a list of rows {"task", "method", "plan_seconds",
"final_error", "moves", "effort", ...}. Every row's final error comes from the same replay
(:func:`common.replay`, DOP853 at rtol 1e-12), whatever produced the controls.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
import traceback
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import numpy as np  # noqa: E402

import common  # noqa: E402
import peers  # noqa: E402
import polish_study  # noqa: E402
import report  # noqa: E402
import scaling  # noqa: E402
from stratplan import load_robot, plan  # noqa: E402

#: stratplan is asked for this final error on every shared task
TOL = 1e-12
SPEEDUP_TARGET = 5.0
#: final errors below this are at the common replay's resolution (rtol 1e-12) and count as equal
REPLAY_FLOOR = 1e-12
ELLIPSE_FINE_TARGET = 0.5

SETTINGS = {
    # casadi_grids: RK4 intervals per unit of time (smooth tasks: over their fixed horizon)
    True: {"repeats": 9, "peer_repeats": 5, "casadi_grids": [1, 2], "smooth_grids": [4, 8], "control_grids": [10],
           "segments": [5, 10, 20, 40, 80], "orders": [2, 3, 4, 5], "inputs": [2, 3, 4, 5, 6],
           "groups": [2, 3, 4, 6, 8, 12, 16, 20]},
    False: {"repeats": 15, "peer_repeats": 5, "casadi_grids": [1, 2, 4], "smooth_grids": [4, 8, 16],
            "control_grids": [10, 20],
            "segments": [5, 10, 20, 40, 80, 160], "orders": [2, 3, 4, 5], "inputs": [2, 3, 4, 5, 6, 7, 8],
            "groups": [2, 3, 4, 5, 6, 8, 10, 12, 14, 16, 18, 20]},
}


def log(msg):
    print(msg, file=sys.stderr, flush=True)


def stratplan_row(task: common.Task, repeats: int):
    t = time.perf_counter()
    robot = load_robot(common.ROBOTS / task.robot, cache=False)
    load = time.perf_counter() - t
    measures, result, pieces, contact = common.measure_plan(robot, repeats, task=task.task, tol=TOL)
    seconds = measures["plan_seconds"]
    # the same preparation from the disk cache, as a second run of the CLI sees it
    with tempfile.TemporaryDirectory() as folder:
        warm = load_robot(common.ROBOTS / task.robot, cache=folder)
        plan(warm, task.task, tol=TOL)
        warm.save_cache()
        t = time.perf_counter()
        again = load_robot(common.ROBOTS / task.robot, cache=folder)
        plan(again, task.task, tol=TOL)
        cached = max(0.0, time.perf_counter() - t - seconds)
    row = {"task": task.name, "method": "stratplan", "plan_seconds": seconds,
           "final_error": measures["final_error"], "moves": measures["moves"],
           "effort": common.effort(pieces), "grid": f"{result.iterations} passes",
           "prep_seconds": load + measures["prep_seconds"], "prep_cached_seconds": cached,
           "contact_error": contact, "duration": sum(p.duration for p in pieces), "status": "ok"}
    return row, robot, result


def peer_row(task, method, grid, make, repeats, robot, start, goal):
    try:
        peer = make()
        seconds, (pieces, ok) = common.median_time(peer.solve, repeats)
        final, contact = common.replay(robot, start, pieces)
        err = float(np.linalg.norm(final - goal))
        return {"task": task.name, "method": method, "plan_seconds": seconds, "final_error": err,
                "moves": len(pieces), "effort": common.effort(pieces), "grid": grid,
                "build_seconds": peer.build_seconds, "contact_error": contact,
                "duration": sum(p.duration for p in pieces),
                "status": "ok" if ok and np.isfinite(err) else "solver reports failure"}
    except Exception as exc:  # a peer failing is a result, not a crash of the benchmark
        log(f"  {method} {grid}: failed: {exc}")
        if os.environ.get("STRATPLAN_DEBUG"):
            traceback.print_exc()
        return {"task": task.name, "method": method, "plan_seconds": float("nan"), "final_error": float("nan"),
                "moves": 0, "effort": float("nan"), "grid": grid, "status": f"failed: {exc}"}


def comparison(settings, quick):
    rows = []
    for task in common.TASKS:
        if quick and not task.quick:
            continue
        log(f"{task.name}: stratplan")
        sp, robot, result = stratplan_row(task, settings["repeats"])
        rows.append(sp)
        start, goal = result.problem.start, result.problem.goal
        # smooth tasks: one phase over a fixed horizon; stratified ones: stratplan's mode schedule
        schedule = [(1, robot.strata[0].name, task.horizon)] if task.smooth else peers.mode_schedule(result)
        if peers.available("casadi"):
            for r in settings["smooth_grids" if task.smooth else "casadi_grids"]:
                log(f"{task.name}: casadi, {r} interval(s) per unit time")
                phases = len(schedule)
                grid = f"RK4, {r}/unit time, {phases} phase(s)"
                rows.append(peer_row(task, "casadi", grid,
                                     lambda r=r: peers.CasadiPeer(robot, result.problem, schedule, r, task.bounds),
                                     settings["peer_repeats"], robot, start, goal))
                rows[-1]["grid"] = f"{grid}, {rows[-1]['moves']} intervals" if rows[-1]["moves"] else grid
        else:
            rows.append({"task": task.name, "method": "casadi", "status": "not installed"})
        if task.smooth:
            if peers.available("python-control"):
                for n in settings["control_grids"]:
                    log(f"{task.name}: python-control, {n} intervals")
                    rows.append(peer_row(task, "python-control", f"collocation, {n} intervals",
                                         lambda n=n: peers.PythonControlPeer(robot, result.problem, task.horizon, n,
                                                                            task.bounds),
                                         settings["peer_repeats"], robot, start, goal))
            else:
                rows.append({"task": task.name, "method": "python-control", "status": "not installed"})
    return rows


def verdicts(rows):
    """Per peer row: stratplan's speed-up and whether the targets hold against it."""
    sp = {r["task"]: r for r in rows if r["method"] == "stratplan"}
    target = {t.name: t.speedup for t in common.TASKS}
    out = []
    for r in rows:
        if r["method"] == "stratplan" or "plan_seconds" not in r:
            continue
        s = sp[r["task"]]
        failed = not np.isfinite(r.get("plan_seconds", float("nan")))
        speedup = float("inf") if failed else r["plan_seconds"] / s["plan_seconds"]
        peer_err = r.get("final_error", float("nan"))
        if failed or not np.isfinite(peer_err):
            as_exact = s["final_error"] < 1e-9
        else:
            as_exact = max(s["final_error"], REPLAY_FLOOR) <= max(peer_err, REPLAY_FLOOR)
        below = not (np.isfinite(peer_err) and peer_err < 1e-9) or s["final_error"] < 1e-9
        out.append({"task": r["task"], "peer": r["method"], "grid": r.get("grid", ""), "speedup": speedup,
                    "stratplan_error": s["final_error"], "peer_error": peer_err,
                    "target": target.get(r["task"], SPEEDUP_TARGET),
                    "met": bool(speedup >= target.get(r["task"], SPEEDUP_TARGET) and as_exact and below)})
    return out


def machine():
    import numpy
    import scipy
    import sympy

    import stratplan

    info = {"python": platform.python_version(), "platform": platform.platform(),
            "processor": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
            "stratplan": stratplan.__version__, "numpy": numpy.__version__, "scipy": scipy.__version__,
            "sympy": sympy.__version__}
    for name, module in (("casadi", "casadi"), ("python-control", "control")):
        try:
            info[name] = __import__(module).__version__
        except ImportError:
            info[name] = "not installed"
    try:
        with open("/proc/cpuinfo") as f:
            info["processor"] = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return info


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer grids and sizes: under 10 minutes on 2 cores")
    ap.add_argument("--json", metavar="FILE", help="also write the rows as JSON")
    ap.add_argument("--report", metavar="FILE", default=str(HERE / "REPORT.md"), help="default: benchmarks/REPORT.md")
    args = ap.parse_args(argv)
    settings = SETTINGS[args.quick]
    started = time.perf_counter()

    rows = comparison(settings, args.quick)
    log("targets: hexapod ellipse in 40 segments")
    fine = scaling._measure(load_robot(common.ROBOTS / "hexapod.yaml", cache=False), settings["repeats"],
                            task="ellipse_fine")
    log("far goals with the defaults")
    far = scaling.far_goals_study(3)
    log("effort polish against CasADi")
    polish = polish_study.polish_study(settings["repeats"]) if peers.available("casadi") else []
    log("scaling: segments")
    studies = {"segments": scaling.segments_study(settings["segments"], settings["repeats"])}
    log("scaling: order")
    studies["order"] = scaling.order_study(settings["orders"], settings["repeats"])
    log("scaling: inputs")
    studies["inputs"] = scaling.inputs_study(settings["inputs"], settings["repeats"])
    log("scaling: leg groups")
    studies["groups"] = scaling.legs_study(settings["groups"], settings["repeats"])
    results = {"rows": rows, "verdicts": verdicts(rows), "ellipse_fine": fine, "studies": studies, "far_goals": far,
               "polish": polish, "machine": machine(), "quick": args.quick, "seconds": time.perf_counter() - started,
               "targets": {"speedup": SPEEDUP_TARGET, "ellipse_fine_seconds": ELLIPSE_FINE_TARGET, "tol": TOL,
                           "replay_floor": REPLAY_FLOOR}}
    report.write(results, Path(args.report))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2, default=float) + "\n")
    met = all(v["met"] for v in results["verdicts"]) and fine["plan_seconds"] < ELLIPSE_FINE_TARGET and all(
        r["converged"] and r["final_error"] <= scaling.FAR_GOAL_TOL and r["plan_seconds"] < scaling.FAR_GOAL_SECONDS
        for r in far) and all(r["met"] for r in polish)
    log(f"done in {results['seconds']:.0f} s; targets {'met' if met else 'NOT all met'}; report: {args.report}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
