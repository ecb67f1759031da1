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
