"""The effort polish (planning.polish, ``--optimize effort``): every polished plan is replayed by
independent_replay.py from the start the test asked for; it must reach the goal within tol, keep
the contacts and limits, and cost less effort. Plans it cannot make good are not kept."""
import json
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("casadi")

from stratplan import load_robot, plan, write_outputs
from stratplan.errors import UsageError
from stratplan.planning.polish import ControlRow, polish_effort
from stratplan.replay import replay_moves

from conftest import ROBOTS, assert_moves_start_touching, assert_replays, replay_controls

TASKS = [("hexapod", "straight"), ("quadruped", "forward"), ("unicycle", "parallel_park"), ("car", "sideways")]


@pytest.mark.parametrize("name,task", TASKS)
def test_polish_reaches_the_goal_with_less_effort(name, task, tmp_path):
    robot = load_robot(ROBOTS / f"{name}.yaml")
    exact = plan(robot, task)
    result = plan(robot, task, optimize="effort")
    report = result.polish
    assert report.kept, report.reason
    assert result.effort < exact.effort and report.effort_before == pytest.approx(exact.effort)
    assert result.converged and result.error <= result.problem.tol
    err = assert_replays(result, ROBOTS / f"{name}.yaml", task=task)
    assert err <= result.problem.tol
    write_outputs(result, tmp_path, plots=False)
    assert_moves_start_touching(tmp_path, ROBOTS / f"{name}.yaml", task=task)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["effort"] == pytest.approx(result.effort) and summary["effort_before_optimize"] == report.effort_before
    assert summary["optimize"]["kept"] is True
    # the time is the plan's: the polish redistributes it, it does not stretch it
    assert result.duration == pytest.approx(exact.duration, rel=1e-9)


def test_polish_keeps_input_and_state_limits(tmp_path):
    robot = load_robot(ROBOTS / "car.yaml")
    result = plan(robot, "sideways", optimize="effort", input_limits={"drive": 0.4}, limits={"phi": (-0.8, 0.8)})
    assert result.polish.kept, result.polish.reason
    assert max(abs(v) for mv in result.moves for name, v in mv.values if name == "drive") <= 0.4 + 1e-12
    write_outputs(result, tmp_path, plots=False)
    dense = []
    text = (ROBOTS / "car.yaml").read_text()
    replay_controls((tmp_path / "controls.csv").read_text(), text, np.zeros(4), samples=8, dense=dense)
    phi = np.array(dense)[:, robot.state.index("phi")]
    assert phi.min() >= -0.8 - 1e-9 and phi.max() <= 0.8 + 1e-9


def test_a_polish_that_misses_tol_is_not_kept():
    robot = load_robot(ROBOTS / "car.yaml")
    exact = plan(robot, "sideways", tol=1e-12)
    # one RK4 step per interval and no corrections: the replayed end misses 1e-12
    same, report = polish_effort(exact, max_rk4_steps=1, corrections=0)
    assert not report.kept and "above tol" in report.reason and report.error > 1e-12
    assert same is exact and same.moves == exact.moves


def test_the_targets_are_shifted_by_the_replayed_miss():
    robot = load_robot(ROBOTS / "car.yaml")
    exact = plan(robot, "sideways", tol=1e-9)
    polished, report = polish_effort(exact, max_rk4_steps=1)  # RK4's error left to the corrections
    assert report.kept and report.corrections >= 1, report
    assert assert_replays(polished, ROBOTS / "car.yaml", task="sideways") <= 1e-9


def test_only_converged_plans_are_polished():
    robot = load_robot(ROBOTS / "car.yaml")
    result = plan(robot, "sideways", iterations=1, fixed_segments=True, tol=1e-12)
    assert not result.converged
    same, report = polish_effort(result)
    assert same is result and not report.kept and "did not converge" in report.reason


def test_polish_refuses_smooth_profile_and_unknown_objectives():
    robot = load_robot(ROBOTS / "unicycle.yaml")
    with pytest.raises(UsageError, match="profile"):
        plan(robot, "parallel_park", optimize="effort", profile="smooth")
    with pytest.raises(UsageError, match="effort"):
        plan(robot, "parallel_park", optimize="time")


def test_polish_without_casadi_is_an_input_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "casadi", None)  # import casadi raises ImportError
    robot = load_robot(ROBOTS / "unicycle.yaml")
    with pytest.raises(UsageError, match="pip install"):
        plan(robot, "parallel_park", optimize="effort")


def test_rows_of_several_inputs_replay_like_the_independent_replay():
    """A polished row drives several inputs at once: the replay's cascade flow (the car) and its
    adaptive integration (the trailer's block) against the independent replay."""
    for name, state in (("car", [0.1, -0.2, 0.3, 0.2]), ("car_trailer", [0.1, -0.2, 0.3, 0.2, 0.25])):
        robot = load_robot(ROBOTS / f"{name}.yaml")
        stratum = robot.strata[0]
        rows = [ControlRow(1, 0, stratum.name, tuple(zip(stratum.inputs, values)), T)
                for values, T in (((0.7, -0.4), 0.9), ((-0.3, 0.8), 1.7), ((1.1, 0.2), 0.4))]
        ours = replay_moves(robot, state, rows).final
        header = "segment,move,stratum,t_start,duration,profile," + ",".join(robot.inputs)
        starts = np.cumsum([0.0] + [r.duration for r in rows]).tolist()
        lines = [header] + [f"1,{k},{r.stratum},{starts[k - 1]!r},{r.duration!r},constant,"
                            + ",".join(repr(v) for _, v in r.values) for k, r in enumerate(rows, start=1)]
        theirs, _ = replay_controls("\n".join(lines) + "\n", (ROBOTS / f"{name}.yaml").read_text(), state)
        np.testing.assert_allclose(ours, theirs, atol=1e-11)


def test_cli_optimize_effort(tmp_path):
    out = tmp_path / "o"
    p = subprocess.run([sys.executable, "-m", "stratplan.cli.main", "plan", ROBOTS / "unicycle.yaml", "--task",
                        "parallel_park", "--optimize", "effort", "--out", out, "--no-plots", "--rate", "20"],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert "optimize effort: kept" in p.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["effort"] < summary["effort_before_optimize"]
    rows = (out / "controls.csv").read_text().splitlines()
    assert sum(1 for r in rows[1:] if all(float(v) != 0 for v in r.split(",")[6:])) > 0  # inputs together
    p = subprocess.run([sys.executable, "-m", "stratplan.cli.main", "plan", ROBOTS / "unicycle.yaml", "--task",
                        "parallel_park", "--optimize", "effort", "--profile", "smooth", "--out", tmp_path / "p"],
                       capture_output=True, text=True)
    assert p.returncode == 2 and "stratplan: error:" in p.stderr and "Traceback" not in p.stderr


def test_a_polish_with_more_effort_is_not_kept(monkeypatch):
    """The rule, not the optimiser: a polished plan that would cost more effort than the exact one
    is thrown away, whatever its replayed error."""
    import stratplan.planning.polish as polish

    exact = plan(load_robot(ROBOTS / "car.yaml"), "sideways")
    real = polish.effort
    monkeypatch.setattr(polish, "effort", lambda moves: real(moves) * (1.0 if moves is exact.moves else 1e3))
    same, report = polish_effort(exact)
    assert not report.kept and "no less effort" in report.reason, report
    assert same is exact


def test_the_replay_judges_the_limits_not_the_optimiser(monkeypatch):
    """The NLP holds the limits only at its nodes; the replay on the true equations is what decides.
    With the NLP's bound on phi widened, its optimum leaves the limit and the replay refuses it."""
    import stratplan.planning.polish as polish

    robot = load_robot(ROBOTS / "car.yaml")
    exact = plan(robot, "sideways", limits={"phi": (-0.5, 0.5)})
    real, i = polish._Problem.bounds, robot.state.index("phi")

    def lax(self, targets):
        lbw, ubw = real(self, targets)
        rows = np.arange(1, self.N + 1) * self.n + i  # phi at every node but the start
        lbw[rows], ubw[rows] = -1.2, 1.2
        return lbw, ubw

    monkeypatch.setattr(polish._Problem, "bounds", lax)
    same, report = polish_effort(exact)
    assert not report.kept and "leaves a limit (phi" in report.reason, report
    assert same is exact
