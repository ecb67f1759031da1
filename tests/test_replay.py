"""The replay on the true stratified equations (stratplan.replay)."""
from pathlib import Path

import numpy as np
import pytest

from stratplan.model import build_robot
from stratplan.replay import replay_moves
from stratplan.spec import parse_spec


class Move:
    def __init__(self, stratum, input, amplitude, duration=1.0):
        self.stratum, self.input, self.amplitude, self.duration = stratum, input, amplitude, duration


def test_replay_of_a_rotation_and_the_integrator_fallback():
    text = ("name: rotor\nstate: [x, y, z]\nstrata:\n  - name: s\n    fields:\n"
            "      spin: [-y, x, 0]\n      lift: [0, 0, 1]\n")
    robot = build_robot(parse_spec(text, "rotor.yaml"))
    assert robot.stratum("s").flows[0].structure.blocks == ((0, 1),)
    np.testing.assert_allclose(replay_moves(robot, [1.0, 0.0, 0.0], [Move("s", "spin", np.pi / 2)]).final,
                               [0, 1, 0], atol=1e-12)
    robot.stratum("s").flows[0] = None  # no structure: DOP853 integrates it
    np.testing.assert_allclose(replay_moves(robot, [1.0, 0.0, 0.0], [Move("s", "spin", np.pi / 2)]).final,
                               [0, 1, 0], atol=1e-11)


def test_an_integration_past_its_budget_stops_naming_the_move(monkeypatch):
    import pytest

    import stratplan.replay as replay
    from stratplan import PlanningError

    text = ("name: rotor\nstate: [x, y, z]\nstrata:\n  - name: s\n    fields:\n"
            "      spin: [-y, x, 0]\n      lift: [0, 0, 1]\n")
    robot = build_robot(parse_spec(text, "rotor.yaml"))
    robot.stratum("s").flows[0] = None  # DOP853, with a budget of field evaluations
    monkeypatch.setattr(replay, "MAX_EVALUATIONS", 50)
    with pytest.raises(PlanningError, match=r"move 2 \(s.spin = 40\) needs more than 50 field evaluations"):
        replay_moves(robot, [1.0, 0.0, 0.0], [Move("s", "lift", 0.1), Move("s", "spin", 40.0)])
    monkeypatch.setattr(replay, "MAX_EVALUATIONS", 200_000)
    np.testing.assert_allclose(replay_moves(robot, [1.0, 0.0, 0.0], [Move("s", "spin", 2 * np.pi)]).final,
                               [1, 0, 0], atol=1e-10)


def test_a_move_that_begins_with_a_contact_off_the_ground_is_refused():
    """With check_contacts (the planner's and the polish's replays) a move on a stratum whose contact
    is lifted is not executable: refused, naming the move, the stratum and the contact; lowered
    first, the same move replays."""
    import pytest

    from stratplan import PlanningError, load_robot

    robot = load_robot(Path(__file__).resolve().parents[1] / "robots/hexapod.yaml", cache=False)
    lift, lower, drive = Move("S2", "u3", 0.1), Move("S2", "u3", -0.1), Move("S12", "u1", 0.2)
    start = np.zeros(robot.n)
    with pytest.raises(PlanningError, match=r"move 2 on stratum 'S12' would begin with contact 'A' off the ground"):
        replay_moves(robot, start, [lift, drive], check_contacts=True)
    unchecked = replay_moves(robot, start, [lift, drive]).final  # the bare replay only integrates
    assert unchecked[robot.state.index("h1")] == pytest.approx(0.1)
    done = replay_moves(robot, start, [lift, lower, drive], check_contacts=True).final
    np.testing.assert_allclose(done[robot.state.index("h1")], 0.0, atol=1e-15)
    assert done[robot.state.index("x")] == pytest.approx(np.sin(0.5 * 0.2) / 0.5, abs=1e-14)  # theta' = l, x' = cos(theta)


def test_a_plans_deadline_does_not_reach_plans_in_other_threads():
    """(stop 25, review) The deadline inside flows was one module-level value, so a plan with a short
    time limit in one thread stopped the integrations of plans in others (16 plans on 4 threads is a
    case we support). It is a context variable now: each thread keeps its own."""
    import threading
    import time

    from stratplan.replay import _counted, _OutOfTime, integration_deadline

    seen = []

    def other():
        f = _counted(lambda t, y: y)
        try:
            for _ in range(200):
                f(0.0, 1.0)
            seen.append("ran")
        except _OutOfTime:
            seen.append("stopped")

    with integration_deadline(time.perf_counter() - 1.0):
        worker = threading.Thread(target=other)
        worker.start()
        worker.join()
        mine = _counted(lambda t, y: y)
        with pytest.raises(_OutOfTime):
            for _ in range(200):
                mine(0.0, 1.0)
    assert seen == ["ran"]


def test_an_integration_whose_rates_are_nan_where_it_starts_stops_at_once():
    """(stop 34) A move whose start lies outside its field's domain (acos(theta + 1) at theta =
    0.0015) ran DOP853 through 200,000 evaluations of NaN before the budget said "stiff". Rates that
    are not finite at the first evaluation, or UNDEFINED_RUN evaluations in a row, now stop the
    integration as undefined; a stage that falls outside the domain now and then is retried as before."""
    import pytest

    from stratplan import replay

    nan = np.array([np.nan])
    with pytest.raises(replay._Undefined):
        replay._counted(lambda t, y: nan)(0.0, np.zeros(1))
    calls = [0]

    def sometimes(t, y):
        calls[0] += 1
        return nan if calls[0] % 3 == 0 else np.ones(1)

    g = replay._counted(sometimes)
    for _ in range(300):
        g(0.0, np.zeros(1))  # a NaN in three, never UNDEFINED_RUN in a row: no stop
    stuck = replay._counted(lambda t, y: np.ones(1) if calls[0] == 0 else nan)
    calls[0] = 0
    stuck(0.0, np.zeros(1))
    calls[0] = 1
    with pytest.raises(replay._Undefined):
        for _ in range(replay.UNDEFINED_RUN):
            stuck(0.0, np.zeros(1))


ROBOTS = Path(__file__).resolve().parents[1] / "robots"


def test_the_precise_reference_agrees_with_mpmaths_taylor_solver_and_a_closed_form():
    """tests/independent_replay.py's ``precise_pieces`` (30 digits, Gragg's midpoint rule with
    Richardson extrapolation), which the benchmark of the replay's speed judges it by: a closed form
    (y' = x - y with x' = 1: y = x0 + t - 1 + (y0 - x0 + 1) e^-t) and mpmath's own Taylor-series
    solver (``odefun``) on two moves of the trailer, both at 1e-15 of the state (the doubles the
    result is rounded to)."""
    import math

    import mpmath
    from independent_replay import precise_pieces

    lag = "name: lag\nstate: [x, y]\nstrata:\n  - name: s\n    fields:\n      f: [1, x - y]\n      g: [0, 1]\n"
    got = precise_pieces(lag, [0.5, 2.0], [("s", 3.0, {"f": 1.0}, {"f": 1.0})])
    assert abs(got[1] - (0.5 + 3.0 - 1.0 + (2.0 - 0.5 + 1.0) * math.exp(-3.0))) <= 1e-15
    text = (ROBOTS / "car_trailer.yaml").read_text()
    x0 = [0.3, -0.2, 0.4, 0.9, -0.5]  # phi = 0.9: theta turns by tan(0.9) per unit of drive
    pieces = [("smooth", 1.7, {"drive": 1.3}, {"drive": 1.3}), ("smooth", 1.0, {"drive": -2.1}, {"drive": -2.1})]
    got = precise_pieces(text, x0, pieces)
    with mpmath.workdps(30):
        theta, theta1 = mpmath.mpf(x0[2]), mpmath.mpf(x0[4])
        for _, T, u, _ in pieces:
            a, w, start = mpmath.mpf(u["drive"]), mpmath.tan(mpmath.mpf(x0[3])) * u["drive"], theta
            theta1 = mpmath.odefun(lambda t, y: mpmath.sin(start + w * t - y) * a, 0, theta1)(mpmath.mpf(T))
            theta = start + w * T
    assert abs(got[2] - float(theta)) <= 1e-15 and abs(got[4] - float(theta1)) <= 1e-15


def test_the_trailers_replay_matches_a_precise_reference_on_its_plan():
    """(stop 42) The trailer's cycle theta1' = sin(theta - theta1), solved by collocation with
    Newton's method, on the first 120 moves of its far_sideways plan (drives of up to 4.4 with the
    steering up to its limit, between commutators), against the precise reference at 22 digits:
    within 1e-12 (measured 1.6e-13; DOP853 at rtol 1e-13 in doubles, the tests' independent
    replay, is off by 6.0e-11 on the whole plan). Chebyshev tails accepted at 1e-9 instead of 1e-13
    give 1.3e-11 here; random chains of moves of the same sizes did not show it (2.5e-14)."""
    from independent_replay import precise_pieces
    from stratplan import load_robot, plan

    robot = load_robot(ROBOTS / "car_trailer.yaml")
    result = plan(robot, "far_sideways")
    moves, x0 = result.moves[:120], result.problem.start
    got = replay_moves(robot, x0, moves).final
    pieces = [(m.stratum, m.duration, {m.input: m.amplitude}, {m.input: m.amplitude}) for m in moves]
    ref = precise_pieces((ROBOTS / "car_trailer.yaml").read_text(), x0, pieces, digits=22)
    assert np.abs(got - ref).max() <= 1e-12, got - ref


def test_a_smooth_profile_reaches_the_constant_profiles_end_in_22_digits(tmp_path):
    """(stop 42) A move of one input depends only on the integral of u, so the trailer's sideways plan
    with ``--profile smooth`` (u(s) = a (1 - cos(2 pi s / T)) on every move) ends where the constant
    one does. controls.csv of each, replayed in 22 digits (``precise_controls``), agree to 1e-15
    (measured 1.1e-16; 8e-26 in 30 digits), which DOP853 in doubles could not show (it differed by
    1.9e-12 here)."""
    import csv
    import io

    from independent_replay import precise_controls, requested_problem
    from stratplan import load_robot, plan, write_outputs

    text = (ROBOTS / "car_trailer.yaml").read_text()
    robot = load_robot(ROBOTS / "car_trailer.yaml")
    _, x0, goal = requested_problem(text, task="sideways")
    ends = {}
    for profile in ("constant", "smooth"):
        result = plan(robot, "sideways", profile=profile)
        write_outputs(result, tmp_path / profile, plots=False)
        controls = (tmp_path / profile / "controls.csv").read_text()
        assert {row["profile"] for row in csv.DictReader(io.StringIO(controls))} == {profile}
        ends[profile] = precise_controls(controls, text, x0, digits=22)
        assert np.linalg.norm(ends[profile] - goal) <= 1e-6  # the task's tol
        assert np.abs(ends[profile] - result.final).max() <= 1e-12  # stratplan's own replay
    assert np.abs(ends["smooth"] - ends["constant"]).max() <= 1e-15
