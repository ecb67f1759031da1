"""``--optimize effort`` against CasADi's own minimum-effort solution (issue 14's targets).

For each task: stratplan's plan at the default tol (1e-6), then its polish (planning.polish); CasADi
+ IPOPT from its own cold start (straight-line states, small random inputs) solves the same problem:
the plan's mode schedule and total time, the goal as the only target (a goal task), the same number
of intervals, RK4. Both results are replayed by the common replay. Reported: the efforts and their
ratio (target: polish <= 1.2 x CasADi), the replayed errors (target: <= tol), the wall times (target:
plan + polish faster than CasADi's build + solve), and the car without a steering bound, where
CasADi's cold start wanders into tan(phi) -> infinity.
"""
from __future__ import annotations

import numpy as np

import common
import peers
from stratplan import load_robot, plan
from stratplan.planning.polish import polish_effort

#: (name, robot file, task, bounds CasADi gets)
TASKS = [("hexapod-straight", "hexapod.yaml", "straight", ()),
         ("quadruped-forward", "quadruped.yaml", "forward", ()),
         ("unicycle-parallel-park", "unicycle.yaml", "parallel_park", ()),
         ("car-sideways", "car.yaml", "sideways", common.STEERING),
         ("car-sideways, no steering bound", "car.yaml", "sideways", ())]
EFFORT_RATIO_TARGET = 1.2


def _casadi_cold(robot, result, intervals, bounds):
    schedule = peers.mode_schedule(result)
    rate = intervals / result.duration
    try:
        peer = peers.CasadiPeer(robot, result.problem, schedule, rate, bounds, waypoints=False)
        seconds, (pieces, _) = common.median_time(peer.solve, 3)
    except Exception as exc:  # a failing cold start is the finding, not a crash
        return {"status": f"failed: {exc}"}
    final, _ = common.replay(robot, result.problem.start, pieces)
    return {"status": "ok", "solve_seconds": seconds, "build_seconds": peer.build_seconds,
            "effort": common.effort(pieces), "final_error": float(np.linalg.norm(final - result.problem.goal)),
            "intervals": len(pieces)}


def polish_study(repeats: int):
    rows = []
    for name, file, task, bounds in TASKS:
        robot = load_robot(common.ROBOTS / file, cache=False)
        plan(robot, task)  # the one-time symbolic preparation
        plan_seconds, result = common.median_time(lambda: plan(robot, task), repeats)
        polish_seconds, (polished, report) = common.median_time(lambda: polish_effort(result), 3)
        pieces = common.pieces_from_moves(robot, polished.moves)
        final, contact = common.replay(robot, result.problem.start, pieces)
        row = {"task": name, "tol": result.problem.tol, "plan_seconds": plan_seconds,
               "polish_seconds": polish_seconds, "kept": report.kept, "reason": report.reason,
               "effort_before": report.effort_before, "effort": common.effort(pieces),
               "final_error": float(np.linalg.norm(final - result.problem.goal)), "contact_error": contact,
               "intervals": report.intervals, "duration": result.duration,
               "casadi": _casadi_cold(robot, result, report.intervals, bounds)}
        c = row["casadi"]
        row["effort_ratio"] = row["effort"] / c["effort"] if c["status"] == "ok" else None
        row["casadi_seconds"] = c["build_seconds"] + c["solve_seconds"] if c["status"] == "ok" else None
        row["met"] = bool(report.kept and row["final_error"] <= row["tol"] and (
            c["status"] != "ok" or (row["effort_ratio"] <= EFFORT_RATIO_TARGET
                                    and plan_seconds + polish_seconds < row["casadi_seconds"])))
        rows.append(row)
    return rows
