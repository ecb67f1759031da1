"""The planner (planning.planner), judged by an independent replay of controls.csv on the true equations;
the spectral P. Hall coordinates against the ODE they replace; orders and iteration."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import sympy
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from stratplan import PlanningError, load_robot, plan, write_outputs
from stratplan.model import build_robot
from stratplan.planning.paths import ExpressionPath, PathPiece, StraightPath
from stratplan.planning.planner import backward_coordinates, extended_system
from stratplan.spec import parse_spec

from conftest import assert_replays, replay_passes, replayed_error, request_of

HERE = Path(__file__).parent


def plan_and_replay(tmp_path, robot_path, **kw):
    robot = load_robot(robot_path, kw.pop("params", None))
    result = plan(robot, **kw)
    write_outputs(result, tmp_path, plots=False)
    final, err, summary = replayed_error(tmp_path, robot_path, {k: float(v) for k, v in robot.parameters.items()},
                                         **request_of(kw))
    np.testing.assert_allclose(final, result.final, atol=1e-9)  # the file replays to the reported state
    assert summary["moves"] == len(result.moves)
    return result, err


def hexapod_extended(robots_dir, l=0.5):
    robot = load_robot(robots_dir / "hexapod.yaml", {"l": l})
    strata = robot.strata_around(robot.stratum("S12"))
    return robot, extended_system(robot, strata, {s.name: 2 for s in strata})


def test_paper_fictitious_inputs(robots_dir):
    for l in (0.5, 1.0):
        robot, ext = hexapod_extended(robots_dir, l)
        v = ext.fictitious_inputs(np.zeros(7), np.array([1, 1, 0, 0, 0, 0, 0.0]))
        got = dict(zip([c.label for c in ext.columns], v))
        assert got == pytest.approx({"S12:u1": 0.5, "S12:u2": 0.5, "S12:[u1,u2]": 1 / (2 * l),
                                     "S1:u2": -0.5, "S1:u4": 0, "S2:u1": -0.5, "S2:u3": 0}, abs=1e-12)
        assert "S1:u1" not in got and "S2:u2" not in got  # merged into S12 (ERRATA Section 5)


def test_paper_backward_coordinates(robots_dir):
    """h3(1) = 1/(2l) + 1/8 (ERRATA; the paper's 3/4 holds only for l = 4/5)."""
    for l in (0.5, 0.8):
        robot, ext = hexapod_extended(robots_dir, l)
        h = backward_coordinates(ext, StraightPath(np.zeros(7), [1, 1, 0, 0, 0, 0, 0]))
        np.testing.assert_allclose(h[0], [0.5, 0.5, 1 / (2 * l) + 1 / 8], atol=1e-11)
        np.testing.assert_allclose(h[1][:3], [0, -0.5, 0], atol=1e-12)


@pytest.mark.parametrize("l, one_pass", [(0.5, 2.75e-2), (1.0, 7.2e-2)])
def test_hexapod_reference_replays(tmp_path, robots_dir, l, one_pass):
    """ERRATA reference: one pass 2.75e-2 (7.2e-2 at l=1), x error ~ l^2/24."""
    result, err = plan_and_replay(tmp_path, robots_dir / "hexapod.yaml", params={"l": l},
                                  goal={"x": 1, "y": 1}, iterations=1, fixed_segments=True)
    assert err == pytest.approx(one_pass, rel=0.03)
    assert 1 - result.final[0] == pytest.approx(l ** 2 / 24, rel=0.15)


def test_hexapod_iterated_and_segmented(tmp_path, robots_dir):
    result, err = plan_and_replay(tmp_path / "a", robots_dir / "hexapod.yaml", goal={"x": 1, "y": 1},
                                  iterations=3, fixed_segments=True, tol=1e-14)
    goal = np.array([1, 1, 0, 0, 0, 0, 0])
    errors = [float(np.linalg.norm(x - goal))
              for x in replay_passes(tmp_path / "a", robots_dir / "hexapod.yaml", goal={"x": 1, "y": 1})]
    assert errors[1] == pytest.approx(1.35e-5, rel=0.05) and errors[2] < 1e-11 and err < 1e-11
    result, err = plan_and_replay(tmp_path / "b", robots_dir / "hexapod.yaml", goal={"x": 1, "y": 1},
                                  segments=4, iterations=1, fixed_segments=True)
    assert err == pytest.approx(1.4e-3, rel=0.05)


def test_hexapod_straight_task_reaches_tol(tmp_path, robots_dir):
    result, err = plan_and_replay(tmp_path, robots_dir / "hexapod.yaml", task="straight")
    assert result.converged and err < 1e-6 and result.problem.segments == 4


@pytest.mark.parametrize("robot, task", [("robots/heisenberg.yaml", "corner"),
                                         ("robots/heisenberg.yaml", "lift"),
                                         ("tests/robots/free_step2_three_inputs.yaml", "far"),
                                         ("tests/robots/nilpotent_hexapod.yaml", "corner")])
def test_one_pass_exact_on_nilpotent_order_two(tmp_path, robot, task):
    result, err = plan_and_replay(tmp_path, HERE.parent / robot, task=task, iterations=1, fixed_segments=True)
    assert err < 1e-13 and len(result.passes) == 1


def test_unicycle_iteration_matches_method_notes(tmp_path, robots_dir):
    result, err = plan_and_replay(tmp_path, robots_dir / "unicycle.yaml", goal={"y": 1}, iterations=4,
                                  fixed_segments=True, tol=1e-12)
    errors = [float(np.linalg.norm(x - [0, 1, 0]))
              for x in replay_passes(tmp_path, robots_dir / "unicycle.yaml", goal={"y": 1})]
    np.testing.assert_allclose(errors, [0.486, 0.031, 1.3e-4, 2.4e-9], rtol=0.05)
    assert err == pytest.approx(errors[-1], rel=1e-3)


def test_path_tracking_stays_near_the_path(tmp_path, robots_dir):
    """Every segment of the paper's ellipse ends on the ellipse: the independent replay, cut at the
    last pass of each segment, against the points the test computes itself."""
    result, err = plan_and_replay(tmp_path, robots_dir / "hexapod.yaml", task="ellipse")
    assert result.converged and err < 1e-6
    states = replay_passes(tmp_path, robots_dir / "hexapod.yaml", task="ellipse")
    last = {p.segment: k for k, p in enumerate(result.passes)}  # the last kept pass of each segment
    t = np.arange(1, 21) / 20
    want = np.stack([np.cos(2 * np.pi * t) - 1, 0.5 * np.sin(2 * np.pi * t)], axis=1)
    got = np.array([states[last[k]][:2] for k in range(1, 21)])
    np.testing.assert_allclose(got, want, atol=1e-6)
    for p, x in zip(result.passes, states):  # each pass's reported state and error, replayed
        np.testing.assert_allclose(x, p.reached, atol=1e-9)


coef = st.floats(-2, 2).filter(lambda c: abs(c) > 1e-3)


def random_nilpotent_text(a, b, c, d, e, stratified):
    """Triangular polynomial systems, nilpotent of order 2: [u1, u2] = (0, 0, c - a + ...) is constant."""
    if not stratified:
        return f"""
name: random_smooth
state: [p, q, r]
strata:
  - name: smooth
    fields:
      u1: [1, 0, {a}*q + {b}*p]
      u2: [0, 1, {c}*p + {d}*q + {e}]
"""
    return f"""
name: random_stratified
state: [p, q, r, s1, s2, h1, h2]
contacts: {{A: h1, B: h2}}
strata:
  - name: S12
    contacts: [A, B]
    fields:
      u1: {{p: 1, r: {a}*q + {b}*p, s1: 1}}
      u2: {{q: 1, r: {c}*p + {d}*q + {e}, s2: 1}}
  - name: S1
    contacts: [A]
    fields:
      u1: {{p: 1, r: {a}*q + {b}*p, s1: 1}}
      u2: {{s2: 1}}
      u4: {{h2: 1}}
  - name: S2
    contacts: [B]
    fields:
      u1: {{s1: 1}}
      u2: {{q: 1, r: {c}*p + {d}*q + {e}, s2: 1}}
      u3: {{h1: 1}}
"""


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(coef, coef, coef, coef, coef, st.booleans(), st.lists(st.floats(-1, 1), min_size=5, max_size=5))
def test_random_nilpotent_systems_exact_in_one_pass(tmp_path_factory, a, b, c, d, e, stratified, goal):
    if abs(c - a) < 0.05:
        return  # [u1, u2] vanishes: not controllable
    text = random_nilpotent_text(a, b, c, d, e, stratified)
    path = tmp_path_factory.mktemp("rnd") / "robot.yaml"
    path.write_text(text)
    robot = build_robot(parse_spec(text, str(path)))
    names = ["p", "q", "r", "s1", "s2"][: robot.n if not stratified else 5]
    result = plan(robot, goal=dict(zip(names, goal)), iterations=1, fixed_segments=True, tol=1e-14)
    out = path.parent / "out"
    write_outputs(result, out, plots=False)
    _, err, _ = replayed_error(out, path, goal=dict(zip(names, goal)))
    assert err < 1e-12


ROBOTS = Path(__file__).resolve().parents[1] / "robots"


LIBRARY = ["unicycle", "car", "chained5", "hexapod", "quadruped", "fingers", "biped", "free_step3",
           "coupled_walker"]


def _extended(name):
    robot = load_robot(ROBOTS / f"{name}.yaml")
    task = next(iter(robot.tasks))
    result = plan(robot, task)
    assert assert_replays(result, ROBOTS / f"{name}.yaml", task=task) <= result.problem.tol
    return robot, result, list(robot._extended_cache.values())[-1]  # one the plan built


@pytest.mark.parametrize("name", LIBRARY)
def test_spectral_coordinates_match_the_ode(name):
    robot, result, ext = _extended(name)
    x0, x1 = result.problem.start, result.problem.goal
    for gamma in (StraightPath(x0, x1), PathPiece(StraightPath(x0, x1), 0.2, 0.7, x0 + 0.01)):
        degree = ext.spanning_degree(gamma)
        fast = backward_coordinates(ext, gamma, degree)
        slow = backward_coordinates(ext, gamma, degree, method="ode")
        for a, b in zip(fast, slow):
            np.testing.assert_allclose(a, b, atol=1e-11)


def test_spectral_coordinates_on_a_curved_path_and_with_the_fallback(monkeypatch):
    robot = load_robot(ROBOTS / "hexapod.yaml")
    strata = robot.strata_around(robot.stratum("S12"))
    ext = extended_system(robot, strata, {s.name: 3 for s in strata})
    t = sympy.Symbol("t")
    gamma = ExpressionPath([sympy.cos(4 * t) - 1, sympy.sin(4 * t), t, 0, 0, 0, 0], t)
    slow = backward_coordinates(ext, gamma, 2, method="ode")
    for a, b in zip(backward_coordinates(ext, gamma, 2), slow):
        np.testing.assert_allclose(a, b, atol=1e-11)
    # no node count resolves the inputs: the DOP853 integration takes over, with the same answer
    monkeypatch.setattr("stratplan.planning.coordinates.NODE_COUNTS", (3,))
    for a, b in zip(backward_coordinates(ext, gamma, 2), slow):
        np.testing.assert_allclose(a, b, atol=1e-14)


def test_the_order_a_rank_loss_names_is_one_the_plan_would_span_at():
    """(stop 34) The fingers with every finger at one point of the rim (the file's default start
    then) lose rank at order 2. The message said "use --order 3", and --order 3 then said "use --order 4": the
    default switching depends on the order (exact while the merged algebra is small: 45 elements at
    order 2, 285 at 3, so rapid switching of blocks there), and the search built order 3 with the
    exact switching of order 2. Each order searched is now built with its own switching."""
    robot = load_robot(ROBOTS / "fingers.yaml")
    for order in (None, 3):
        with pytest.raises(PlanningError, match="smallest order that spans along the path is 4: use --order 4"):
            plan(robot, start={"s_F2": 0, "s_F3": 0}, goal={"psi": 1}, order=order)


SLOW_ZONE = """name: slowzone
parameters: {eps: 0.001}
state: [x, y, theta]
strata:
  - name: ground
    fields:
      drive: [((x - 0.5)**2 + eps)*cos(theta), ((x - 0.5)**2 + eps)*sin(theta), 0]
      turn: [0, 0, 1]
"""


def test_coordinates_not_resolved_on_the_whole_path_are_solved_on_pieces_of_it(monkeypatch):
    """(stop 34) Where no node count resolves the fictitious inputs on the whole path, the path is
    halved (up to 64 pieces, each from where the one before ended) and DOP853 takes only the pieces
    still not resolved. The drive of this robot nearly vanishes at x = 0.5, so the inputs along a
    path across it have a sharp peak: the whole path went to DOP853 (1,034 evaluations, 2.3 s a
    pass here; the fingers' probes from their degenerate start took 36 s), pieces resolve it. The
    same coordinates, from the pieces or from DOP853 on some of them."""
    from stratplan.planning import coordinates

    robot = build_robot(parse_spec(SLOW_ZONE, "slowzone.yaml"), cache=False)
    ext = extended_system(robot, robot.strata, {"ground": 2})
    gamma = StraightPath(np.zeros(3), np.array([1.0, 0.0, 0.0]))
    reference = backward_coordinates(ext, gamma, 2, method="ode")
    calls = []
    real = coordinates._ode_coordinates
    monkeypatch.setattr(coordinates, "_ode_coordinates", lambda *a, **k: calls.append(a[5:8]) or real(*a, **k))
    assert coordinates._spectral_piece(ext, gamma, 2, None, ext.basis_lengths(None), 0.0, 1.0, None,
                                       coordinates.NODE_COUNTS) is None  # not on the whole path
    for a, b in zip(backward_coordinates(ext, gamma, 2), reference):
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-12)
    assert calls == []
    monkeypatch.setattr(coordinates, "PIECE_NODES", (3,))  # no piece resolved: DOP853 on the 2^k last ones
    monkeypatch.setattr(coordinates, "MAX_HALVINGS", 2)
    for a, b in zip(backward_coordinates(ext, gamma, 2), reference):
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-12)
    assert [(lo, hi) for lo, hi, _ in calls] == [(0.0, 0.25), (0.25, 0.5), (0.5, 0.75), (0.75, 1.0)]


ROOT = Path(__file__).resolve().parents[1]


def test_higher_order_lowers_the_one_pass_error():
    for name, goal in [("hexapod", {"x": 0.5, "y": 0.5}), ("unicycle", {"y": 0.5}), ("unicycle", {"y": 1})]:
        robot = load_robot(ROOT / "robots" / f"{name}.yaml")
        path = ROOT / "robots" / f"{name}.yaml"
        errors = [assert_replays(plan(robot, goal=goal, iterations=1, fixed_segments=True, order=k), path, goal=goal)
                  for k in (2, 3, 4, 5)]
        assert all(b < a for a, b in zip(errors, errors[1:])), (name, goal, errors)


@pytest.mark.parametrize("order", [2, 3, 4])
def test_iteration_converges_at_every_order(tmp_path, order):
    result, err = plan_and_replay(tmp_path, ROOT / "robots/unicycle.yaml", goal={"y": 1}, order=order, tol=1e-9)
    assert result.converged and err < 1e-9


def test_car_iteration_matches_method_notes(tmp_path):
    """METHOD-NOTES: the car to (0, .5, 0, 0), order 3, errors .255, 8.3e-3, 6.5e-5, 2.3e-8 after
    passes 1-4, each measured on the independent replay cut at that pass."""
    result, err = plan_and_replay(tmp_path, ROOT / "robots/car.yaml", task="sideways", iterations=4,
                                  fixed_segments=True, tol=1e-12)
    goal = np.array([0, 0.5, 0, 0])
    errors = [float(np.linalg.norm(x - goal)) for x in replay_passes(tmp_path, ROOT / "robots/car.yaml",
                                                                     task="sideways")]
    np.testing.assert_allclose(errors, [0.255, 8.3e-3, 6.5e-5, 2.3e-8], rtol=0.1)
    assert err == pytest.approx(errors[-1], rel=1e-3, abs=1e-12)


def test_auto_order_and_refusal():
    robot = load_robot(ROOT / "robots/chained5.yaml")
    result = plan(robot, task="reach", order="auto", iterations=1, fixed_segments=True)
    assert result.orders == {"smooth": 4} and assert_replays(result, ROOT / "robots/chained5.yaml", task="reach") < 1e-12
    with pytest.raises(PlanningError) as exc:
        plan(robot, task="reach", order=3)
    msg = str(exc.value)
    assert "missing directions: x5" in msg and "smallest order that spans along the path is 4" in msg


def test_a_file_without_an_order_is_planned_at_the_smallest_that_spans(tmp_path):
    """The default order 2 is only a default: a file that sets none (here chained5, which needs 4)
    is planned at the smallest order that spans, with a note; an order the file, the task or the call
    sets is kept, and refused with the hint when it cannot span."""
    text = (ROOT / "robots/chained5.yaml").read_text()
    assert "\norder: 4" in text
    implicit = tmp_path / "chained5_no_order.yaml"
    implicit.write_text(text.replace("\norder: 4", "\n"))
    result, err = plan_and_replay(tmp_path / "a", implicit, task="reach", tol=1e-12)
    assert result.orders == {"smooth": 4} and err < 1e-12 and result.converged
    assert any("sets no order" in n and "order 4" in n for n in result.notes)
    explicit = tmp_path / "chained5_order_2.yaml"
    explicit.write_text(text.replace("\norder: 4", "\norder: 2"))
    with pytest.raises(PlanningError, match="smallest order that spans along the path is 4"):
        plan(load_robot(explicit), task="reach")
    with pytest.raises(PlanningError, match="smallest order that spans along the path is 4"):
        plan(load_robot(implicit), task="reach", order=3)
    unicycle = plan(load_robot(ROOT / "robots/unicycle.yaml"), task="parallel_park")  # order 2 spans: no note
    assert not any("sets no order" in n for n in unicycle.notes)


def test_cli_refuses_too_low_an_order_and_unicycle_reaches_tol(tmp_path):
    cmd = [sys.executable, "-m", "stratplan.cli.main", "plan"]
    p = subprocess.run(cmd + ["robots/chained4.yaml", "--task", "park", "--order", "2", "--out", tmp_path / "a"],
                       capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 2 and "x4" in p.stderr and "--order 3" in p.stderr and "Traceback" not in p.stderr
    p = subprocess.run(cmd + ["robots/unicycle.yaml", "--task", "parallel_park", "--tol", "1e-9", "--order", "3",
                              "--out", tmp_path / "b"], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    _, err, _ = replayed_error(tmp_path / "b", ROOT / "robots/unicycle.yaml", task="parallel_park")
    assert err < 1e-9


# ---- random nilpotent systems: weighted-homogeneous triangular polynomial fields ---------------


def _chained(tmp_path, n):
    """The chained form of n states (two inputs): its brackets span only at degree n - 1."""
    f1 = ["1", "0"] + [f"x{i}" for i in range(2, n)]
    f2 = ["0", "1"] + ["0"] * (n - 2)
    path = tmp_path / f"chain{n}.yaml"
    path.write_text(f"name: chain{n}\nstate: [{', '.join(f'x{i}' for i in range(1, n + 1))}]\nstrata:\n"
                    f"  - name: s\n    fields:\n      u1: [{', '.join(f1)}]\n      u2: [{', '.join(f2)}]\n")
    return path


def test_a_robot_that_spans_only_deeper_than_auto_is_told_which_order(tmp_path):
    """A chained form of 9 states needs order 8, deeper than auto's 6: the message used to say "not
    controllable there" (check-controllability at depth 6) and to choose another path, though the
    command itself says controllable. Now it names --order 8, which plans exactly; with 12 states
    (degree 11) it says that no order of the planner will do."""
    path = _chained(tmp_path, 9)
    robot = load_robot(path, cache=False)
    with pytest.raises(PlanningError, match=r"controllable there, but only with brackets of degree 8\. Try --order 8"):
        plan(robot, goal={"x9": 0.01})
    result = plan(robot, goal={"x9": 0.01}, order=8)
    assert result.converged and assert_replays(result, path, goal={"x9": 0.01}) < 1e-12
    with pytest.raises(PlanningError, match=r"degree 11\. The planner's orders go up to 8: model the robot"):
        plan(load_robot(_chained(tmp_path, 12), cache=False), goal={"x12": 0.01})


def test_the_api_takes_numpy_numbers_and_state_vectors(tmp_path):
    """What a notebook passes: np.float64 in a goal was an internal error (its repr is not a decimal),
    np.int64 segments and np.float32 tol were "out of range", and a goal or start given as a vector
    (a list, an array) crashed. Each now plans exactly as the plain Python values do."""
    from stratplan import UsageError

    robot = load_robot(ROBOTS / "unicycle.yaml", cache=False)
    write_outputs(plan(robot, goal={"y": 0.3}, segments=2, tol=1e-9), tmp_path / "plain", plots=False)
    for k, kw in enumerate((dict(goal={"y": np.float64(0.3)}, segments=np.int64(2), tol=np.float64(1e-9)),
                            dict(goal=[0, 0.3, 0], start=np.zeros(3), segments=2, tol=1e-9),
                            dict(goal=np.array([0.0, 0.3, 0.0]), segments=np.int32(2), tol=1e-9))):
        result = plan(robot, **kw)
        write_outputs(result, tmp_path / str(k), plots=False)  # summary.json takes them as plain numbers
        for name in ("controls.csv", "trajectory.csv"):
            assert (tmp_path / str(k) / name).read_bytes() == (tmp_path / "plain" / name).read_bytes(), (k, name)
        mine, theirs = (json.loads((tmp_path / d / "summary.json").read_text()) for d in (str(k), "plain"))
        assert {**mine, "seconds": 0} == {**theirs, "seconds": 0}  # all but the time it took
        assert assert_replays(result, ROBOTS / "unicycle.yaml", goal={"y": 0.3}) < 1e-9
    with pytest.raises(UsageError, match="2 values for the 3 state coordinates"):
        plan(robot, goal=(0, 0.3))
    with pytest.raises(UsageError, match="one value per state coordinate"):
        plan(robot, goal="y=0.3")
    # the rest of the API the same way: a point as a vector, numpy limits, a parameter as text
    from stratplan import check_controllability, replay_moves

    assert check_controllability(robot, at=np.array([0.0, 0.0, 0.3])).to_dict() == \
        check_controllability(robot, at={"theta": 0.3}).to_dict()
    with pytest.raises(UsageError, match="2 values for the 3"):
        check_controllability(robot, at=[0, 0])
    with pytest.raises(UsageError, match="the start has 2 values"):
        replay_moves(robot, [0, 0], plain_moves := plan(robot, goal={"y": 0.3}).moves)
    capped = plan(robot, goal={"y": 0.3}, input_limits={"drive": np.float32(0.5)})
    assert capped.converged and capped.problem.input_limits["drive"] == 0.5 and len(plain_moves) == len(capped.moves)
    hexapod = load_robot(ROBOTS / "hexapod.yaml", {"l": "pi/8"}, cache=False)
    assert hexapod.parameters["l"] == sympy.pi / 8


def test_a_robot_that_lacks_directions_everywhere_is_told_so():
    """With l = 0 the hexapod never turns: the message said to choose another path, which cannot
    help; it now says the fields lack the directions at other states too. A state that is singular
    only there (the car steered to pi/2) keeps the advice to avoid it."""
    flat = load_robot(ROBOTS / "hexapod.yaml", {"l": 0}, cache=False)
    with pytest.raises(PlanningError, match="Nor at other states with the same contacts"):
        plan(flat, "straight")
    car = load_robot(ROBOTS / "car.yaml", cache=False)
    with pytest.raises(PlanningError, match="Choose another path") as info:
        plan(car, start={"phi": 1.5707963}, goal={"y": 0.5})
    assert "Nor at other states" not in str(info.value)


def test_parameters_written_as_expressions_plan_and_replay(tmp_path):
    """(stop 24) 'parameters: {r: sqrt(2)/2, k: 2*pi}' (constant expressions, new this stop): the plan
    replays independently (which evaluates the file's parameters itself) at round-off; and a
    notebook's echo of the result is one line, not every move."""
    path = tmp_path / "penny.yaml"
    path.write_text("name: penny\nparameters: {r: sqrt(2)/2, k: pi/4}\nstate: [x, y, theta, phi]\norder: 3\n"
                    "strata:\n  - name: rolling\n    fields:\n      roll: [r*cos(theta), r*sin(theta), 0, 1]\n"
                    "      spin: [0, 0, k, 0]\n")
    robot = load_robot(path, cache=False)
    assert float(robot.parameters["r"]) == pytest.approx(2 ** -0.5, abs=1e-15)
    result = plan(robot, goal={"x": 0.2, "y": 0.1}, tol=1e-10)
    assert result.converged
    assert assert_replays(result, path, goal={"x": 0.2, "y": 0.1}) <= 1e-10
    text = repr(result)
    assert text.startswith("<PlanResult penny/custom: converged, error ") and "\n" not in text and len(text) < 120
    # a parameter using another (rate: 2*k) follows an override of k; the independent replay
    # evaluates the file's parameters in order, given only the override
    path.write_text(path.read_text().replace("k: pi/4}", "k: pi/4, rate: 2*k}").replace("[0, 0, k, 0]", "[0, 0, rate, 0]"))
    robot = load_robot(path, params={"k": "pi/8"}, cache=False)
    assert robot.parameters["rate"] == sympy.pi / 4
    result = plan(robot, goal={"x": 0.2, "y": 0.1}, tol=1e-10)
    write_outputs(result, tmp_path / "derived", plots=False)
    _, err, _ = replayed_error(tmp_path / "derived", path, {"k": np.pi / 8}, goal={"x": 0.2, "y": 0.1})
    assert result.converged and err <= 1e-10


def test_the_best_prefix_is_found_after_a_rejected_pass():
    """(stop 24) Found on a terrain with a pole (tan): a plan that did not converge, whose best
    prefix was not its first pass, ended in "internal error: ValueError: The truth value of an array
    ... is ambiguous": list.index compared PassRecords field by field, arrays included. Records now
    compare by identity, and the prefix is cut at the best kept pass."""
    from types import SimpleNamespace

    from stratplan.planning.planner import _best_prefix
    from stratplan.planning.refinement import PassRecord

    goal = np.array([1.0, 0.0])

    def record(reached, accepted, moves):
        return PassRecord(1, 1, goal, np.array(reached, float), float(np.linalg.norm(np.subtract(reached, goal))),
                          moves, accepted)

    passes = [record([0.2, 0.0], False, 3), record([0.9, 0.0], True, 4), record([0.5, 0.0], False, 2),
              record([0.4, 0.0], True, 5)]
    walk = SimpleNamespace(passes=list(passes), moves=list(range(9)))  # the kept passes' 4 + 5 moves
    x = _best_prefix(walk, goal, np.array([0.4, 0.0]))
    np.testing.assert_array_equal(x, [0.9, 0.0])
    assert walk.moves == [0, 1, 2, 3] and walk.passes == passes[:3]


def test_a_field_in_other_units_gets_the_same_moves_in_the_state(tmp_path):
    """(stop 25) A unicycle whose turn field is k d/dtheta (theta in other units, a geared motor)
    needed 1,153 moves for y = 0.5 at k = 1000 and did not converge at k = 1e6 (8 moves at k = 1e-3):
    each commutator gave both inputs sqrt(c), so the turn flowed k times farther than the drive,
    far outside where the commutator's expansion holds. The moves' amplitudes are now balanced by
    the fields' lengths: every k gives the same moves in the state, the turn's input scaled by 1/k,
    each replayed independently."""
    text = """name: geared
parameters: {k: 1}
state: [x, y, theta]
inputs: [drive, turn]
strata:
  - {name: s, contacts: [], fields: {drive: {x: cos(theta), y: sin(theta)}, turn: {theta: k}}}
"""
    (tmp_path / "geared.yaml").write_text(text)
    plans = {}
    for k in (1e-6, 1e-3, 1.0, 1e3, 1e6):
        robot = build_robot(parse_spec(text, str(tmp_path / "geared.yaml")), {"k": k})
        result = plan(robot, goal={"y": 0.5})
        assert result.converged and assert_replays(result, tmp_path / "geared.yaml",
                                                   goal={"y": 0.5}) < 1e-6
        plans[k] = [(m.input, m.amplitude * (k if m.input == "turn" else 1.0)) for m in result.moves]
    for k, moves in plans.items():
        assert [i for i, _ in moves] == [i for i, _ in plans[1.0]], k
        np.testing.assert_allclose([a for _, a in moves], [a for _, a in plans[1.0]], rtol=1e-6, err_msg=str(k))


def test_the_time_limit_cuts_the_search_for_an_order_and_its_diagnosis(robots_dir):
    """(stop 26) A robot that loses rank at its order made the planner build every higher order up
    to 6 and run check-controllability at four states before any pass, whatever --time-limit said:
    a broken octopod took 71 s with --time-limit 20. Past the limit the search stops, and the
    message says so and which check to run."""
    robot = load_robot(robots_dir / "car_trailer.yaml")
    with pytest.raises(PlanningError, match="smallest order that spans along the path is 4"):
        plan(robot, goal={"y": 0.5}, order=2)
    with pytest.raises(PlanningError, match=r"no order up to 2 spans.*time limit ran out.*check-controllability "
                                            r"--at x=0,y=0,theta=0,phi=0,theta1=0"):
        plan(robot, goal={"y": 0.5}, order=2, time_limit=1e-9)


@pytest.mark.parametrize("k", ["1e-30", "1e30"])
def test_a_car_in_any_units_gets_the_same_plan(robots_dir, tmp_path, k):
    """(stop 26) The car with every field k times longer is the same car with its inputs in other
    units: the same moves, each amplitude / k, replayed to the task's tol. At k = 1e-30 the symbolic
    zero test (absolute below 1e-25) dropped every field and plan crashed; with it fixed, the rank
    tests (relative to the longest field) dropped the brackets (1e-60, 1e-90) and check said the
    car was not controllable; at k = 1e30 plan said the fields differ in size by 1e60."""
    text = (robots_dir / "car.yaml").read_text()
    scaled = text.replace("drive: [cos(theta), sin(theta), tan(phi), 0]",
                          f"drive: [{k}*cos(theta), {k}*sin(theta), {k}*tan(phi), 0]")
    scaled = scaled.replace("steer: [0, 0, 0, 1]", f"steer: [0, 0, 0, {k}]")
    assert scaled.count(k) == 4
    (tmp_path / "car.yaml").write_text(scaled)
    robot = load_robot(tmp_path / "car.yaml")
    from stratplan import check_controllability

    assert check_controllability(robot).controllable
    ref = plan(load_robot(robots_dir / "car.yaml"), task="sideways")
    got = plan(robot, task="sideways")
    assert got.converged and [(m.stratum, m.input) for m in got.moves] == [(m.stratum, m.input) for m in ref.moves]
    assert np.allclose([m.amplitude * float(k) for m in got.moves], [m.amplitude for m in ref.moves], rtol=1e-9)
    assert assert_replays(got, tmp_path / "car.yaml", task="sideways") <= got.problem.tol


@pytest.mark.parametrize("drive, turn", [("1", "1e20"), ("1e-20", "1"), ("1e12", "1e-12")])
def test_a_unicycle_with_inputs_in_very_different_units_gets_the_same_plan(robots_dir, tmp_path, drive, turn):
    """(stop 26) Fields 1e20 apart: the zero tests measured brackets against the longest field
    (the check called the unicycle not controllable at 1e20 once its floor was 1e-3 of the longest
    field, not of the field's own typical length), and the relations between fields (lstsq with its
    default cut) dropped the shorter field from the moves: the plan never moved x and ended 0.49
    from the goal. Now the same moves as at 1:1, each amplitude divided by its field's factor."""
    text = (robots_dir / "unicycle.yaml").read_text()
    scaled = text.replace("drive: [cos(theta), sin(theta), 0]", f"drive: [{drive}*cos(theta), {drive}*sin(theta), 0]")
    scaled = scaled.replace("turn: [0, 0, 1]", f"turn: [0, 0, {turn}]")
    (tmp_path / "u.yaml").write_text(scaled)
    robot = load_robot(tmp_path / "u.yaml")
    from stratplan import check_controllability

    assert check_controllability(robot).controllable
    ref = plan(load_robot(robots_dir / "unicycle.yaml"), task="parallel_park")
    got = plan(robot, task="parallel_park")
    factor = {"drive": float(drive), "turn": float(turn)}
    assert got.converged and [m.input for m in got.moves] == [m.input for m in ref.moves]
    assert np.allclose([m.amplitude * factor[m.input] for m in got.moves], [m.amplitude for m in ref.moves], rtol=1e-9)
    assert assert_replays(got, tmp_path / "u.yaml", task="parallel_park") <= got.problem.tol


def test_a_goal_on_no_stratum_is_named_with_its_contacts():
    """(stop 34) The biped from --start h2=0.05 to --goal x=0.3,h1=0.1: the goal keeps h2 = 0.05, so no
    foot touches there, and the message said only "at this state (none)", not which end nor why."""
    from stratplan import UsageError

    robot = load_robot(ROBOTS / "biped.yaml")
    with pytest.raises(UsageError, match=r"touching at the goal \(none; F1=0\.1, F2=0\.05\).*a goal keeps the "
                                         r"start's value of a coordinate it does not name"):
        plan(robot, start={"h2": 0.05}, goal={"x": 0.3, "h1": 0.1})
    with pytest.raises(UsageError, match=r"touching at the start \(none; F1=0\.1, F2=0\.05\); [^(]*$"):
        plan(robot, start={"h1": 0.1, "h2": 0.05}, goal={"x": 0.3, "h1": 0.0, "h2": 0.0})


BALL = HERE / "robots" / "rolling_ball.yaml"


def test_p_hall_coordinates_across_a_pole_of_a_field_fail_within_their_budget(monkeypatch):
    """(stop 41) A path across beta = pi/2 of the rolling ball, where tan(beta) and 1/cos(beta) have
    poles: no piece of the path about the pole is resolved, and DOP853 there took all it was given
    (200,000 evaluations, or the plan's whole time limit). It now gives up after
    PIECE_EVALUATIONS on that piece, with a reason naming the piece."""
    from stratplan.planning import coordinates

    robot = load_robot(BALL)
    ext = extended_system(robot, robot.strata, {"rolling": 3})
    calls = []
    real = ext.fictitious_inputs
    monkeypatch.setattr(ext, "fictitious_inputs", lambda *a, **k: calls.append(1) or real(*a, **k))
    gamma = StraightPath(np.zeros(5), np.array([1.5, -1.0, 1.077, 1.673, 1.502]))  # an aim the ball's plan tried
    with pytest.raises(PlanningError, match=r"more than 1000 evaluations on t in \[0\.9\d*, 0\.9\d*\]"):
        backward_coordinates(ext, gamma, 3)
    assert len(calls) <= 2 * coordinates.PIECE_EVALUATIONS  # the pieces before it took a few tens each
    # a path that stays off the pole is solved as before
    near = backward_coordinates(ext, StraightPath(np.zeros(5), np.array([0.5, -0.3, 0.2, 0.4, 0.3])), 3)
    assert all(np.all(np.isfinite(h)) for h in near)


def test_the_rolling_ball_reaches_a_far_goal_whose_aims_cross_a_pole():
    """(stop 41) The goal of 3.74 away ran out its 30 s having kept nothing; it converges, replayed
    independently, with the coordinates' budget on a pole (above)."""
    robot = load_robot(BALL)
    result = plan(robot, "roll_far", time_limit=60)
    assert result.converged
    assert assert_replays(result, BALL, task="roll_far") <= result.problem.tol


SPACE = ROOT / "docs" / "examples" / "space_robot.yaml"


def test_a_free_floating_base_turns_by_its_joints_at_the_order_its_start_needs(tmp_path):
    """(stop 42) docs/examples/space_robot.yaml: the base turns through its arm's joints (rational
    fields of the joint angles, angular momentum zero). The file sets no order: from the arm
    straight, where the first bracket has no theta component, the plan is raised to order 3 and
    reorients the base in one pass; from q = (0.5, -0.5) it keeps order 2, and with the joints
    limited to |q| <= 1 turns the base by 2 rad in about 190 cycles (793 moves measured; at order 3
    that goal did not converge). Each plan replayed independently."""
    robot = load_robot(SPACE)
    result = plan(robot, goal={"theta": 3.0}, tol=1e-9)
    assert result.converged and result.orders == {"floating": 3} and len(result.passes) <= 3
    assert "planned at order 3" in " ".join(result.notes)
    assert assert_replays(result, SPACE, goal={"theta": 3.0}) <= 1e-9
    start, goal = {"q1": 0.5, "q2": -0.5}, {"theta": -2.0, "q1": 0.9}
    result = plan(robot, start=start, goal=goal, tol=1e-9, limits={"q1": (-1, 1), "q2": (-1, 1)})
    assert result.converged and result.orders == {"floating": 2}, result.stop
    assert len(result.moves) <= 2000
    assert assert_replays(result, SPACE, start=start, goal=goal) <= 1e-9
    from independent_replay import replay_controls

    write_outputs(result, tmp_path, plots=False)
    states = []
    replay_controls((tmp_path / "controls.csv").read_text(), SPACE.read_text(), [0.0, 0.5, -0.5], samples=16,
                    dense=states)
    assert np.abs(np.array(states)[:, 1:]).max() <= 1.0 + 1e-9  # the joints inside their limits, sampled
