"""Detours (planning.detours): where even short passes do not contract, the coordinates one field moves
alone are taken elsewhere for the walk. Every plan is replayed by tests/independent_replay.py from the
start the test asked for, sampled inside every move, and judged against the goal the test asked for."""
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from conftest import requested
from independent_replay import replay_controls
from stratplan import load_robot, plan, write_outputs
from stratplan.planning.detours import free_coordinates, legs, via_points

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ROOT / "robots"
TRAILER_PLAIN = ROOT / "tests/robots/car_trailer_plain.yaml"


def replayed(tmp_path, result, robot_path, **request):
    """(error to the goal asked for, states at 16 instants inside every move) of the written plan."""
    write_outputs(result, tmp_path, plots=False)
    x0, goal = requested(robot_path, **request)
    states = []
    final, _ = replay_controls((tmp_path / "controls.csv").read_text(), Path(robot_path).read_text(), x0,
                               samples=16, dense=states)
    return float(np.linalg.norm(final - goal)), np.array(states)


@pytest.mark.parametrize("robot_path,start,limits", [
    (ROBOTS / "car_trailer.yaml", {"phi": 1.2}, None),  # on its steering limit
    (ROBOTS / "car_trailer.yaml", {"phi": -1.19, "theta1": 0.4}, None),
    (TRAILER_PLAIN, {"phi": 1.2}, None),  # no limits: the detour goes by phi = 0
    (ROBOTS / "car_trailer.yaml", {"phi": 1.2}, {"phi": (0.5, 1.2)}),  # 0 outside: by phi = 0.57
])
def test_a_trailer_steered_hard_walks_sideways_with_the_wheels_straight(tmp_path, robot_path, start, limits):
    """(stop 29) Half a unit sideways with the steering kept where it starts, near the pole of tan(phi):
    before, 'at this pace ... would need about 1e5 to 1e7 moves' (exit 1, 0.5 away), because a pass's
    error there is 20 to 100 times what it is at phi = 0 for the same step. Now the steering is turned
    straight first (one move), the walk goes sideways, and the steering is turned back last."""
    goal = {"y": 0.5}
    robot = load_robot(robot_path)
    result = plan(robot, start=start, goal=goal, tol=1e-9, limits=limits)
    assert result.converged and len(result.moves) < 4000, (result.stop, len(result.moves))
    told = [n for n in result.notes if "a detour" in n]  # the plan says what it did, and why
    assert len(told) == 1 and f"phi {start['phi']:.4g} -> " in told[0] and "times on the straight way" in told[0]
    error, states = replayed(tmp_path, result, robot_path, start=start, goal=goal)
    assert error < 1e-9
    phi = states[:, robot.state.index("phi")]
    low, high = (limits or robot.limits or {"phi": (-1.5, 1.5)})["phi"]  # inside the limits, or off the pole
    assert low - 1e-9 <= phi.min() and phi.max() <= high + 1e-9
    assert phi.min() <= max(low, 0) + 0.1 * (high - low) + 1e-9  # the walk went by (nearly) straight wheels


def test_a_far_walk_to_both_legs_on_one_bound_lands_the_legs_last(tmp_path):
    """(stop 29) The hexapod to x = 0.71, y = -0.47 with both legs on phi = 0.5 and |phi| <= 0.5: the
    straight path keeps the legs ever nearer the bound, so the steps shrank with the room left (1e-6
    after 1,800 passes) and the 30 s ran out 1e-3 away. Now the walk, once its steps are short,
    swings the legs to the middle of their range, walks the body there, and swings them to the bound last."""
    goal = {"x": 0.71, "y": -0.47, "phi1": 0.5, "phi2": 0.5}
    limits = {"phi1": (-0.5, 0.5), "phi2": (-0.5, 0.5)}
    path = ROBOTS / "hexapod.yaml"
    robot = load_robot(path)
    result = plan(robot, goal=goal, tol=1e-9, limits=limits)
    assert result.converged and len(result.moves) < 2000, (result.stop, len(result.moves))
    assert any("then phi1 to 0.5, phi2 to 0.5" in n for n in result.notes), result.notes
    error, states = replayed(tmp_path, result, path, goal=goal)
    assert error < 1e-9
    legs_ = [robot.state.index(k) for k in limits]
    assert np.abs(states[:, legs_]).max() <= 0.5 + 1e-9


def test_the_free_coordinates_are_those_one_field_moves_alone_and_no_contact():
    hexapod = load_robot(ROBOTS / "hexapod.yaml", cache=False)
    names = [hexapod.state[k] for k in free_coordinates(hexapod, hexapod.strata, np.zeros(hexapod.n))]
    assert names == ["phi1", "phi2"]  # each in the stratum with its group lifted; h1, h2 lift a foot
    bottom = [s for s in hexapod.strata if len(s.contacts) == 2]
    assert free_coordinates(hexapod, bottom, np.zeros(hexapod.n)) == ()  # with both groups down, none
    trailer = load_robot(ROBOTS / "car_trailer.yaml", cache=False)
    assert [trailer.state[k] for k in free_coordinates(trailer, trailer.strata, np.zeros(5))] == ["phi"]
    unicycle = load_robot(ROBOTS / "unicycle.yaml", cache=False)
    assert [unicycle.state[k] for k in free_coordinates(unicycle, unicycle.strata, np.zeros(3))] == ["theta"]


def test_the_candidate_detours_put_the_most_room_first_and_none_twice():
    state = ("x", "phi")
    x, end = np.array([0.0, 1.2]), np.array([1.0, 1.2])
    pairs = via_points(x, end, (1,), {"phi": (-1.0, 1.4)}, state)
    assert [p[1] for p, _ in pairs] == pytest.approx([0.2, 0.0])  # the middle, then 0; at x's (= end's) values: the straight walk
    for p, q in pairs:
        assert p[0] == x[0] and q[0] == end[0] and p[1] == q[1]
    # 0 outside the limits: a tenth of the range inside the bound nearest it
    assert [p[1] for p, _ in via_points(x, end, (1,), {"phi": (0.5, 1.4)}, state)] == pytest.approx([0.95, 0.59])
    assert [p[1] for p, _ in via_points(x, end, (1,), {"phi": (-1.4, -0.5)}, state)] == pytest.approx([-0.95, -0.59])
    assert [p[1] for p, _ in via_points(x, end, (1,), {"phi": (0.5, np.inf)}, state)] == []  # no middle, no 0: none
    p, q = pairs[0]
    np.testing.assert_allclose(legs(x, p, q, end), [[0.0, 0.2], [1.0, 0.2], [1.0, 1.2]])
    assert [list(w) for w in legs(x, x, end, end)] == [[1.0, 1.2]]  # legs of no length are left out


def test_a_path_of_the_users_own_is_never_left_for_a_detour(monkeypatch):
    """A detour leaves the straight way between start and goal; a --path is the user's way and is kept."""
    import stratplan.planning.refinement as refinement

    robot, seen, real = load_robot(ROBOTS / "car_trailer.yaml"), [], refinement.Refinement.__init__

    def spy(self, robot, path, options, *rest, **kw):
        seen.append(None if options.free is None else options.free())
        real(self, robot, path, options, *rest, **kw)

    monkeypatch.setattr(refinement.Refinement, "__init__", spy)
    plan(robot, path={"y": "0.05*t"}, segments=2, tol=1e-6)
    plan(robot, goal={"y": 0.05}, tol=1e-6)
    assert seen == [None, (robot.state.index("phi"),)]


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 5), st.data())
def test_every_candidate_moves_only_the_free_coordinates_and_stays_inside(n, data):
    """Property: each candidate (p, q) is x and the end with the free coordinates set alike, inside the
    limits whenever x and the end are, never twice, never the straight walk itself."""
    free = tuple(sorted(data.draw(st.sets(st.integers(0, n - 1), min_size=1))))
    state = tuple(f"q{k}" for k in range(n))
    limits = {}
    for k in range(n):
        if data.draw(st.booleans()):
            low = data.draw(st.floats(-3, 2))
            limits[state[k]] = (low, low + data.draw(st.floats(0.01, 4)))
    def inside(k):
        low, high = limits.get(state[k], (-5.0, 5.0))
        return st.floats(max(low, -5.0), min(high, 5.0))
    x = np.array([data.draw(inside(k)) for k in range(n)])
    end = np.array([data.draw(inside(k)) for k in range(n)])
    pairs = via_points(x, end, free, limits, state)
    others = [k for k in range(n) if k not in free]
    seen = [(x, end)]
    for p, q in pairs:
        assert np.array_equal(p[others], x[others]) and np.array_equal(q[others], end[others])
        assert np.array_equal(p[list(free)], q[list(free)])
        for k in free:
            low, high = limits.get(state[k], (-np.inf, np.inf))
            assert low <= p[k] <= high
        assert not any(np.array_equal(p, a) and np.array_equal(q, b) for a, b in seen)
        seen.append((p, q))
        way = legs(x, p, q, end)
        assert np.array_equal(way[-1], end) and all(not np.array_equal(a, b) for a, b in zip([x] + way, way))
