"""The iteration around the method (planning.refinement): passes kept only when they help, aim
correction, adaptive segments, limits, tubes, budgets and an honest end. Every plan is replayed by
tests/independent_replay.py from the start the test asked for and judged against the goal it asked for."""
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from conftest import assert_replays, replayed_error, requested, walker_text
from independent_replay import replay_controls
from stratplan import load_robot, plan, write_outputs
from stratplan.model import build_robot
from stratplan.spec import parse_spec

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ROOT / "robots"
#: the issue's robot, word for word: no limits, nothing but the goal
TRAILER = ROOT / "tests/robots/car_trailer_plain.yaml"


def cli(*args):
    return subprocess.run([sys.executable, "-m", "stratplan.cli.main", *map(str, args)], capture_output=True,
                          text=True, cwd=ROOT, timeout=600)


def dense_replay(out, robot_path, samples=16, **request):
    """The independent replay of controls.csv, sampled inside every move: (final, states)."""
    states = []
    x0, _ = requested(robot_path, **request)
    final, _ = replay_controls((out / "controls.csv").read_text(), Path(robot_path).read_text(), x0,
                               samples=samples, dense=states)
    return final, np.array(states)


@pytest.fixture(scope="module")
def trailer_file():
    return TRAILER


def test_the_trailer_reaches_the_sideways_goal_with_the_defaults(tmp_path, trailer_file):
    p = cli("plan", trailer_file, "--task", "sideways", "--tol", "1e-9", "--out", tmp_path, "--no-plots")
    assert p.returncode == 0, p.stdout + p.stderr
    final, err, summary = replayed_error(tmp_path, trailer_file, task="sideways")
    assert err < 1e-9 and summary["converged"]
    assert np.allclose(final, list(summary["final_state"].values()), atol=1e-9)
    kept, thrown = summary["passes"], summary["rejected_passes"]
    assert all(r["reason"] for r in thrown)
    # the full step's pass lands 2.3 from its target, 4.6 times as far as it began: its moves are
    # corrected (planning/shooting.py) instead of the step being cut (303 moves in 26 trials before)
    assert kept[0]["shot"] and not kept[0]["aimed"] and summary["moves"] < 100
    assert sum(p["moves"] for p in kept) == summary["moves"]  # no rejected pass left a move behind
    assert summary["trial_passes"] > len(kept)


def test_each_kept_pass_contracts_toward_its_target(tmp_path):
    """The replay, cut at the ends of the kept passes, must be where each pass says it ended, each at
    most half as far from its target as the pass before it began (or within tol)."""
    robot = load_robot(ROBOTS / "unicycle.yaml")
    result = plan(robot, goal={"y": 50}, tol=1e-9)
    assert result.converged and result.rejected and len(result.passes) > 3
    write_outputs(result, tmp_path, plots=False)
    rows = (tmp_path / "controls.csv").read_text().splitlines()
    x = requested(ROBOTS / "unicycle.yaml", goal={"y": 50})[0]
    used = 0
    for p in result.passes:
        text = "\n".join([rows[0]] + rows[1 + used:1 + used + p.moves]) + "\n"
        reached, _ = replay_controls(text, (ROBOTS / "unicycle.yaml").read_text(), x)
        np.testing.assert_allclose(reached, p.reached, atol=1e-9)
        before = float(np.linalg.norm(x - p.target))
        after = float(np.linalg.norm(reached - p.target))
        assert after <= max(0.5 * before, 1e-9) + 1e-12, (before, after)
        x, used = reached, used + p.moves
    assert used == len(result.moves)


@pytest.mark.parametrize("goal", [{"y": 2}, {"theta": "pi", "theta1": "pi"}])
def test_the_library_trailer_stays_inside_its_steering_limit(tmp_path, goal):
    path = ROBOTS / "car_trailer.yaml"
    result = plan(load_robot(path), goal=goal, tol=1e-9)
    assert result.converged
    write_outputs(result, tmp_path, plots=False)
    final, states = dense_replay(tmp_path, path, goal=goal)
    _, want = requested(path, goal=goal)
    assert np.linalg.norm(final - want) < 1e-9
    assert np.abs(states[:, 3]).max() <= 1.2 + 1e-9  # phi, at 16 instants inside every move


@pytest.mark.parametrize("robot, goal, before", [("car", {"phi": 1.2, "y": 0.3}, None),
                                                 ("car", {"phi": 1.19, "y": 0.3}, 36238),
                                                 ("car_trailer", {"phi": 1.2, "y": 0.3}, None)])
def test_goals_at_a_limit_are_reached_with_commutators_turned_inside(tmp_path, robot, goal, before):
    """Found at stop 27: a goal at or next to the steering limit |phi| <= 1.2. Every commutator's
    excursion along steer went +a first, past the bound, so the planner could only shorten its steps
    (the moves' amplitude shrinks as a root of the step): the car to phi = 1.19 took 36,238 moves and
    25 s, the trailer to phi = 1.1 44,375, and the goals on the bound did not converge at all (None).
    A pass that leaves a limit is now planned again with the commutators that would cross the bound
    turned away from it (excursions): 51, 51 and 578 moves (the trailer to phi = 1.1: 814, in
    benchmarks/limits.py)."""
    path = ROBOTS / f"{robot}.yaml"
    limits = {"phi": (-1.2, 1.2)}
    result = plan(load_robot(path), goal=goal, tol=1e-9, limits=limits)
    assert result.converged and (before is None or len(result.moves) < before / 10)
    assert any("turned to keep phi from that bound" in r.reason for r in result.rejected)
    write_outputs(result, tmp_path, plots=False)
    final, states = dense_replay(tmp_path, path, goal=goal)
    _, want = requested(path, goal=goal)
    assert np.linalg.norm(final - want) < 1e-9
    assert np.abs(states[:, 3]).max() <= 1.2 + 1e-9  # phi, at 16 instants inside every move


def test_a_field_that_lowers_the_guarded_quantity_is_turned_the_other_way(tmp_path):
    """(stop 27, a surviving mutant) The car with its steering reversed (phi' = -u2): a guard that
    took only the size of each field's rate, not its sign, turned the commutators toward the bound
    (31,009 moves, not converged); with the sign, 52 moves."""
    text = (ROBOTS / "car.yaml").read_text().replace("steer: [0, 0, 0, 1]", "steer: [0, 0, 0, -1]")
    path = tmp_path / "car_reversed.yaml"
    path.write_text(text)
    goal = {"phi": 1.2, "y": 0.3}
    result = plan(build_robot(parse_spec(text, str(path))), goal=goal, tol=1e-9, limits={"phi": (-1.2, 1.2)})
    assert result.converged and len(result.moves) < 500
    write_outputs(result, tmp_path / "out", plots=False)
    final, states = dense_replay(tmp_path / "out", path, goal=goal)
    assert np.linalg.norm(final - requested(path, goal=goal)[1]) < 1e-9
    assert np.abs(states[:, 3]).max() <= 1.2 + 1e-9


LEGS_INSIDE = {"phi1": (-0.2, 0.2), "phi2": (-0.2, 0.2)}


@pytest.mark.parametrize("goal,limits,most", [
    ({"x": 1, "phi1": 0.2}, {"phi1": (-0.2, 0.2)}, 100),
    ({"x": 1, "phi1": 0.2, "phi2": -0.2}, LEGS_INSIDE, 100),
    # stop 27's report, the leg alone to its bound (3 moves); sideways (60 to 105 moves, by the BLAS's
    # last bits) and turning (24) walks that end on it
    ({"phi1": 0.2}, LEGS_INSIDE, 10),
    ({"y": 0.2, "phi1": 0.2}, LEGS_INSIDE, 200),
    ({"theta": 0.1, "phi1": -0.2}, LEGS_INSIDE, 100),
])
def test_a_leg_swung_to_its_bound_swings_back_in_the_air_first(tmp_path, goal, limits, most):
    """(stop 28) The hexapod walking to x = 1 with a leg at the end of its range: the stance pushes
    the leg forward and the swing in the air brings it back, so the stratum in the air must come
    first in every pass near the bound. Before, the blocks ran in the planned order and every pass
    crossed it ('no step helps, even one of 1e-07'); the order that keeps every limited leg inside
    (excursions.order_blocks) converges in under 100 moves."""
    path = ROBOTS / "hexapod.yaml"
    result = plan(load_robot(path), goal=goal, tol=1e-9, limits=limits)
    assert result.converged and len(result.moves) < most, (result.stop, len(result.moves))
    write_outputs(result, tmp_path, plots=False)
    final, states = dense_replay(tmp_path, path, goal=goal)
    assert np.linalg.norm(final - requested(path, goal=goal)[1]) < 1e-9
    robot = load_robot(path)
    for name, (low, high) in limits.items():
        column = states[:, robot.state.index(name)]
        assert low - 1e-9 <= column.min() and column.max() <= high + 1e-9  # at 16 instants inside every move


@pytest.mark.parametrize("robot,goal,heights", [
    ("hexapod", {"x": 0.5, "y": -0.25, "phi1": 0.5, "phi2": 0.5}, False),  # blocks: both legs at the same side
    # the feet's heights limited too: a retreat that lifted them (h = 0 is a bound) failed every time
    ("hexapod", {"x": 0.5, "y": -0.25, "phi1": 0.5, "phi2": 0.5}, True),
    ("coupled_walker", {"x": 0.2, "y": 0.2, "phi1": -0.5}, False),  # one algebra over the strata (exact switching)
])
def test_a_walk_pinned_at_a_bound_retreats_before_it_lands(tmp_path, robot, goal, heights):
    """(stop 28) The first pass lands on the bound with an error left in x and y; every correction
    from there needs room on the bound's side (its bracket moves are about sqrt of the error), so
    before it ended 'no step helps' at 1.7e-3 (hexapod, 12 moves) or 8e-8 (coupled walker). A final
    approach that crosses the limit its target is on now retreats: one pass moves only the legs
    inside, one lands with them inside, and the next approach has room (excursions.retreat)."""
    path = ROBOTS / f"{robot}.yaml"
    limits = {"phi1": (-0.5, 0.5), "phi2": (-0.5, 0.5)}
    result = plan(load_robot(path), goal=goal, tol=1e-9, limits={**limits, **({"h1": (0, 0.3), "h2": (0, 0.3)}
                                                                             if heights else {})})
    # the coupled walker took 212 moves on the machine of stop 28 and 883 on that of stop 29 with the same
    # code and packages (the walk's accept decisions follow the last bits of the BLAS); 375 with detours
    assert result.converged and len(result.moves) < 1500, (result.stop, len(result.moves))
    write_outputs(result, tmp_path, plots=False)
    final, states = dense_replay(tmp_path, path, goal=goal)
    assert np.linalg.norm(final - requested(path, goal=goal)[1]) < 1e-9
    legs = [load_robot(path).state.index(k) for k in limits]
    assert np.abs(states[:, legs]).max() <= 0.5 + 1e-9  # at 16 instants inside every move


def test_a_limit_that_blocks_ends_honestly(tmp_path):
    """The heading and x both within 0.001: a sideways commutator moves y by at most 1e-6, so a
    goal 1 away would take millions of moves (before stop 35 the heading alone blocked it; a
    squeezed commutator now parks with it, see the test below)."""
    p = cli("plan", "robots/unicycle.yaml", "--goal", "y=1", "--limit", "theta=-0.001:0.001", "--limit",
            "x=-0.001:0.001", "--tol", "1e-9", "--out", tmp_path, "--no-plots")
    assert p.returncode == 1, p.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["converged"] is False and "limit" in summary["stopped"]["reason"]
    assert "widen it" in summary["stopped"]["hint"] and "limit" in p.stdout
    final, states = dense_replay(tmp_path, ROBOTS / "unicycle.yaml", goal={"y": 1})
    np.testing.assert_allclose(final, list(summary["final_state"].values()), atol=1e-9)  # the best plan written
    assert np.abs(states[:, 2]).max() <= 0.001 + 1e-9 and np.abs(states[:, 0]).max() <= 0.001 + 1e-9
    assert np.linalg.norm(final - [0, 1, 0]) <= 1.0 + 1e-12  # never worse than standing still


@pytest.mark.parametrize("robot, goal, limits, passes, exact", [
    ("unicycle", {"y": 1}, {"theta": (-0.01, 0.01)}, 4, False),
    ("unicycle", {"y": 1}, {"theta": (-0.01, 0.01), "x": (-5, 5)}, 100, False),
    ("car", {"y": 0.5}, {"phi": (-0.05, 0.05)}, 6, False),
    ("chained4", {"x4": 0.5}, {"x2": (-0.1, 0.1)}, 1, True)])
def test_a_tight_limit_is_kept_by_squeezed_commutators(tmp_path, robot, goal, limits, passes, exact):
    """Found at stop 35: with a tight limit every commutator crossed it, whichever way it was turned,
    so the steps shrank until the moves' amplitude (a root of the step) fit: the unicycle with
    |theta| <= 0.01 went 12 % of the way to y = 1 in 10 s (1,998 passes), the car with |phi| <= 0.05
    ran out its 30 s at 0.26 from y = 0.5, chained4 with |x2| <= 0.1 took 512 passes. A commutator
    still crossing is now squeezed (moves.squeeze): its leaves along the fields that move the
    limited coordinate shrink and the others grow, the product kept. Each plan converges in a few
    passes (65 with x kept within 5 as well, where the long drives must be cut), stays inside at 16
    instants of every move, and the nilpotent one is exact."""
    path = ROBOTS / f"{robot}.yaml"
    result = plan(load_robot(path), goal=goal, tol=1e-9, limits=limits)
    assert result.converged and result.iterations <= passes
    write_outputs(result, tmp_path, plots=False)
    final, states = dense_replay(tmp_path, path, goal=goal)
    _, want = requested(path, goal=goal)
    assert np.linalg.norm(final - want) < (1e-13 if exact else 1e-9)
    state = load_robot(path).state
    for name, (low, high) in limits.items():
        q = states[:, state.index(name)]
        assert q.min() >= low - 1e-9 and q.max() <= high + 1e-9, name


def test_inputs_outside_the_limits_or_below_the_ground_are_refused(tmp_path):
    p = cli("plan", "robots/car_trailer.yaml", "--goal", "phi=1.3", "--out", tmp_path / "a")
    assert p.returncode == 2 and "outside its limits" in p.stderr and "phi" in p.stderr
    p = cli("plan", "robots/hexapod.yaml", "--start", "h1=-0.1", "--goal", "x=1", "--out", tmp_path / "b")
    assert p.returncode == 2 and "contact A" in p.stderr and "below the ground" in p.stderr
    assert "contact A (h1) at -0.1" in p.stderr  # (stop 24) the expression: on a slope it is not one coordinate
    p = cli("plan", "robots/unicycle.yaml", "--path", "theta=2*sin(pi*t)", "--limit", "theta=-1:1", "--out", tmp_path / "c")
    assert p.returncode == 2 and "the path leaves the limits" in p.stderr
    p = cli("plan", "robots/unicycle.yaml", "--goal", "y=1", "--limit", "theta=1:-1", "--out", tmp_path / "d")
    assert p.returncode == 2 and "must be below" in p.stderr
    assert not any((tmp_path / k).exists() for k in "abcd")


def test_a_closed_path_in_one_segment_is_followed(tmp_path):
    path = {"x": "cos(2*pi*t) - 1", "y": "0.5*sin(2*pi*t)"}
    hexapod = ROBOTS / "hexapod.yaml"
    result = plan(load_robot(hexapod), path=path)
    assert result.converged and len(result.moves) > 20  # standing still is not following
    assert assert_replays(result, hexapod, path=path) < 1e-6
    write_outputs(result, tmp_path, plots=False)
    _, states = dense_replay(tmp_path, hexapod, samples=8, path=path)
    assert result.tube == pytest.approx(0.5)  # the default: a quarter of the extent (2)
    assert states[:, 0].min() < -2 + result.tube  # it went round: x = -2 is the far side of the ellipse
    assert _deviation(states[:, :2], path) <= result.tube + 1e-9


def _deviation(xy, path, count=20001):
    t = np.linspace(0, 1, count)
    ref = np.column_stack([np.cos(2 * np.pi * t) - 1, 0.5 * np.sin(2 * np.pi * t)])
    return max(np.sqrt(((ref - p) ** 2).sum(axis=1)).min() for p in xy)


def test_a_tube_adds_segments_until_it_holds(tmp_path):
    path = {"x": "cos(2*pi*t) - 1", "y": "0.5*sin(2*pi*t)"}
    hexapod = ROBOTS / "hexapod.yaml"
    loose = plan(load_robot(hexapod), path=path, segments=8)
    tight = plan(load_robot(hexapod), path=path, segments=8, tube=0.15, time_limit=600)
    assert loose.max_path_deviation() > 0.15 and tight.converged
    assert len(tight.passes) > len(loose.passes)
    # (stop 23) 212 passes left the tube in mid-pass, farther than they landed off target, and each was
    # re-aimed (about 10 trial passes that could not help: 2,573 trials, 31 s, past the default limit
    # on a slow machine); only a shorter step helps there, and the same plan takes 457 trials
    assert tight.trials < 600
    write_outputs(tight, tmp_path, plots=False)
    final, states = dense_replay(tmp_path, hexapod, samples=8, path=path)
    assert _deviation(states[:, :2], path) <= 0.15 + 1e-3  # independently measured, finer than the planner samples
    assert tight.max_path_deviation() <= 0.15 + 1e-9
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["tube"] == 0.15 and summary["max_path_deviation"] <= 0.15 + 1e-9


def cli_on_a_steady_clock(monkeypatch, capsys, *args, readings_per_second=400):
    """The command in-process, the planner's clock advancing 1/readings_per_second at each reading: a
    time limit then ends a plan after the same passes on any machine (with the real clock a slow
    runner reached a 0.3 s limit before its first pass, and the test of "the best plan is kept" failed)."""
    import time
    import types

    from stratplan.cli.main import main
    from stratplan.planning import planner, refinement

    now = [0.0]

    def perf_counter():
        now[0] += 1.0 / readings_per_second
        return now[0]

    from stratplan import replay

    now[0] = time.perf_counter()  # the preparation's deadlines read the real one
    monkeypatch.setattr(refinement, "time", types.SimpleNamespace(perf_counter=perf_counter))
    monkeypatch.setattr(planner, "time", types.SimpleNamespace(perf_counter=perf_counter))  # the plan's start
    # the replay reads the plan's deadline before every move: on the same clock, without advancing it
    monkeypatch.setattr(replay, "time", types.SimpleNamespace(perf_counter=lambda: now[0]))
    with pytest.raises(SystemExit) as stop:
        main([str(a) for a in args])
    out = capsys.readouterr()
    return types.SimpleNamespace(returncode=stop.value.code, stdout=out.out, stderr=out.err)


@pytest.mark.parametrize("robot, goal, option, value, reason", [
    ("unicycle", {"y": 50}, "--max-moves", "12", "moves"),
    ("car_trailer", {"theta": "pi", "theta1": "pi"}, "--time-limit", "0.3", "time limit")])
def test_budgets_end_with_the_best_plan(tmp_path, monkeypatch, capsys, robot, goal, option, value, reason):
    path = ROBOTS / f"{robot}.yaml"
    args = ("plan", path, "--goal", ",".join(f"{k}={v}" for k, v in goal.items()), option, value, "--out", tmp_path,
            "--no-plots")
    p = cli_on_a_steady_clock(monkeypatch, capsys, *args) if option == "--time-limit" else cli(*args)
    assert p.returncode == 1 and reason in p.stdout
    summary = json.loads((tmp_path / "summary.json").read_text())
    final, err, _ = replayed_error(tmp_path, path, goal=goal)
    np.testing.assert_allclose(final, list(summary["final_state"].values()), atol=1e-9)
    start_err = float(np.linalg.norm(np.subtract(*requested(path, goal=goal))))
    assert err == pytest.approx(summary["error"], abs=1e-9) and err < start_err  # some progress, and it is kept
    assert reason in summary["stopped"]["reason"] and summary["stopped"]["hint"]
    assert "spans here" not in summary["stopped"]["hint"]  # planned at the smallest order that spans
    if option == "--max-moves":  # a cap on the plan written: the pass past it was not kept (it used to be)
        assert 0 < summary["moves"] <= int(value)


def test_a_time_limit_reached_at_a_limit_names_it(tmp_path, monkeypatch, capsys):
    """(stop 35) The heading and x both within 0.001, the move budget lifted so that the clock ends
    the walk: the message said only "the time limit ran out; give more --segments or a nearer goal".
    It now names the bound that cut the steps short and says to widen it."""
    path = ROBOTS / "unicycle.yaml"
    p = cli_on_a_steady_clock(monkeypatch, capsys, "plan", path, "--goal", "y=1", "--limit", "theta=-0.001:0.001",
                              "--limit", "x=-0.001:0.001", "--max-moves", "100000000", "--time-limit", "0.5",
                              "--out", tmp_path, "--no-plots")
    assert p.returncode == 1, p.stderr
    stopped = json.loads((tmp_path / "summary.json").read_text())["stopped"]
    assert "time limit" in stopped["reason"] and "cut short by: limit:" in stopped["reason"]
    assert "widen it" in stopped["hint"] and "raise --time-limit" in stopped["hint"]
    final, err, _ = replayed_error(tmp_path, path, goal={"y": 1})
    assert err < 1.0  # some progress, kept


def test_a_stop_at_a_higher_order_than_spans_says_so(tmp_path, monkeypatch, capsys):
    """The trailer at order 5 (4 spans) stalls on its degree-5 corrections: the hint names the order
    that spans, and the best plan found replays to the error it reports. (y = 0.5 now converges in
    0.5 s: its moves are corrected by Newton's method on their amplitudes; y = 1 stalls, though on
    the steady clock with the replays reading it too (stop 40) it converges in 0.5 s of its 400
    readings a second, so the limit is 0.2 s: 0.1 to 0.3 stop with the same hint.)"""
    p = cli_on_a_steady_clock(monkeypatch, capsys, "plan", TRAILER, "--goal", "y=1", "--order", "5",
                              "--time-limit", "0.2", "--out", tmp_path, "--no-plots")
    assert p.returncode == 1
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert "time limit" in summary["stopped"]["reason"]
    assert "a lower --order: 4 spans here" in summary["stopped"]["hint"] and "lower --order: 4" in p.stdout
    _, err, _ = replayed_error(tmp_path, TRAILER, goal={"y": 1})
    assert err == pytest.approx(summary["error"], abs=1e-9) and err < 1


def test_fixed_segments_keep_the_papers_scheme():
    """ERRATA: four segments, one pass each, 1.4e-3; the default planner goes further."""
    hexapod = ROBOTS / "hexapod.yaml"
    robot = load_robot(hexapod)
    fixed = plan(robot, goal={"x": 1, "y": 1}, segments=4, iterations=1, fixed_segments=True)
    assert [p.segment for p in fixed.passes] == [1, 2, 3, 4] and not fixed.rejected
    assert assert_replays(fixed, hexapod, goal={"x": 1, "y": 1}) == pytest.approx(1.4e-3, rel=0.05)
    adaptive = plan(robot, goal={"x": 1, "y": 1}, segments=4, tol=1e-9)
    assert adaptive.converged and assert_replays(adaptive, hexapod, goal={"x": 1, "y": 1}) < 1e-9


def test_fixed_segments_that_stop_helping_say_so_and_can_be_undone(tmp_path):
    """Found at stop 27: the hexapod with l = 30 on its task `straight` (fixed_segments: true in the
    file) stopped after one pass of segment 1, the next having ended farther, and said "after 10
    passes"; its hint to drop --fixed-segments could not be followed, the task setting it. Now the
    reason counts the kept passes and names the one thrown away, and --no-fixed-segments plans it."""
    hexapod = ROBOTS / "hexapod.yaml"
    robot = load_robot(hexapod, params={"l": 30})
    fixed = plan(robot, "straight")
    assert not fixed.converged and fixed.rejected[0].reason == "no improvement"
    assert assert_replays(fixed, hexapod, task="straight") > 0.1  # the best prefix, replayed
    reason = fixed.stop["reason"]
    assert "segment 1 of 4" in reason and "after 1 pass the next one ended" in reason and "10 passes" not in reason
    assert f"{fixed.rejected[0].error:.3g} away" in reason and "--no-fixed-segments" in fixed.stop["hint"]
    p = cli("plan", hexapod, "--task", "straight", "--param", "l=30", "--no-fixed-segments", "--out", tmp_path,
            "--no-plots", "--quiet")
    assert p.returncode == 0, p.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["fixed_segments"] is False and summary["segments"] == 4
    final, err, _ = replayed_error(tmp_path, hexapod, task="straight", params={"l": 30})
    assert err <= summary["tol"]


def test_far_goals_converge():
    for name, goal in [("unicycle", {"y": 50}), ("hexapod", {"x": 50}), ("car", {"y": 2})]:
        path = ROBOTS / f"{name}.yaml"
        result = plan(load_robot(path), goal=goal, tol=1e-9)
        assert result.converged and assert_replays(result, path, goal=goal) < 1e-9, name


BOX = st.fixed_dictionaries({"x": st.floats(-1.5, 1.5), "y": st.floats(-1.5, 1.5), "theta": st.floats(-3, 3)})


@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(goal=BOX, robot=st.sampled_from(["car", "car_trailer"]), trailer=st.floats(-1, 1))
def test_random_goals_converge_or_end_honestly(tmp_path_factory, goal, robot, trailer):
    path = ROBOTS / f"{robot}.yaml"
    if robot == "car_trailer":
        goal = {**goal, "theta1": goal["theta"] + trailer}
    out = tmp_path_factory.mktemp("goal")
    p = cli("plan", path, "--goal", ",".join(f"{k}={v!r}" for k, v in goal.items()), "--tol", "1e-9",
            "--out", out, "--no-plots", "--quiet")
    assert p.returncode in (0, 1), p.stderr
    summary = json.loads((out / "summary.json").read_text())
    final, err, _ = replayed_error(out, path, goal=goal)
    np.testing.assert_allclose(final, list(summary["final_state"].values()), atol=1e-8)
    if p.returncode == 0:
        assert err < 1e-9
    else:
        assert summary["stopped"]["reason"] and "not converged" in p.stderr


#: a coordinate one field moves alone, to limit tightly: the heading, the steering, x2 of the chain
TIGHT = {"unicycle": ("theta", ["x", "y"]), "car": ("phi", ["x", "y"]), "chained4": ("x2", ["x3", "x4"])}


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(robot=st.sampled_from(sorted(TIGHT)), a=st.floats(-1, 1), b=st.floats(-1, 1), width=st.floats(-2.3, -0.7))
def test_random_goals_under_a_tight_limit_converge_inside_it(tmp_path_factory, robot, a, b, width):
    """(stop 35) A campaign of 30 random goals with a tight limit on 8 library robots converged 10
    before the squeezed commutators and 23 after (every plan inside its limit at 16 instants of each
    move). On these three, where one field alone moves the limited coordinate, every draw
    converged: each must, replayed independently, inside the limit."""
    limited, named = TIGHT[robot]
    path = ROBOTS / f"{robot}.yaml"
    goal, w = dict(zip(named, (round(a, 3), round(b, 3)))), 10 ** width
    result = plan(load_robot(path), goal=goal, tol=1e-9, limits={limited: (-w, w)})
    assert result.converged, result.stop
    out = tmp_path_factory.mktemp("tight")
    write_outputs(result, out, plots=False)
    final, states = dense_replay(out, path, goal=goal)
    _, want = requested(path, goal=goal)
    assert np.linalg.norm(final - want) < 1e-8
    q = states.reshape(-1, len(want))[:, load_robot(path).state.index(limited)]  # none: the goal is the start
    assert np.all(q >= -w - 1e-9) and np.all(q <= w + 1e-9)


def test_rank_loss_along_the_way_is_a_rejection_not_a_crash():
    """A field that loses rank on a line the straight path does not cross, but a long step's moves do:
    the planner shortens the step instead of failing."""
    text = ("name: ridge\nstate: [x, y, z]\nstrata:\n  - name: s\n    fields:\n"
            "      a: [1, 0, 0]\n      b: [0, 1, 'x**2']\n")
    robot = build_robot(parse_spec(text, "ridge.yaml"))
    result = plan(robot, start={"x": 0.3}, goal={"x": 0.3, "z": 0.5}, tol=1e-9)
    assert result.converged and result.error < 1e-9


def test_a_plan_whose_passes_run_out_says_so(monkeypatch):
    """Found by the random-goal test: the trailer to this goal ends 1.7e-7 away after the 10 passes at
    the segment's end, with exit 1 but no reason (summary.json's stopped was null). Now the reason
    and the hint are there, and the hint works: --iterations 30 reaches tol. (Since stop 24's
    back-off on failing aims the default 10 passes reach tol there: 5 are given, which do not. Since
    stop 37 one pass does, its moves corrected: that is turned off here, to reach the end.)"""
    from stratplan.planning import refinement

    monkeypatch.setattr(refinement, "SHOT_RATIO", 0.0)
    path = ROBOTS / "car_trailer.yaml"  # the library's, with its steering limit
    robot = load_robot(path, cache=False)
    goal = {"x": -0.0625, "y": -1.2421875, "theta": -0.9296875, "theta1": -0.9296875}
    short = plan(robot, goal=goal, tol=1e-9, iterations=5)
    assert not short.converged and short.error < 1e-4
    assert "passes at the end of segment 1 of 1" in short.stop["reason"] and "--iterations" in short.stop["hint"]
    assert any(n.startswith("stopped: after 5 passes") for n in short.notes)
    longer = plan(robot, goal=goal, tol=1e-9, iterations=30)
    assert longer.converged and assert_replays(longer, path, goal=goal) < 1e-9


@given(st.floats(0.0, 1.0), st.floats(-0.3, 0.3), st.integers(2, 9))
@settings(max_examples=60, deadline=None)
def test_the_tube_measures_the_distance_to_the_path_between_its_points(s, off, count):
    """max_path_deviation is the distance to the nearest point of the path, between its sample
    points too (a mutant measuring to the sample points only overstated it by up to half their
    spacing, which no plan test could see among 4097 points)."""
    from stratplan.planning.paths import StraightPath, Tube

    tube = Tube(StraightPath([0.0, 0.0, 5.0], [2.0, 0.0, 5.0]), [0, 1], count=count)
    X = np.array([[2.0 * s, off, 99.0]])  # the third coordinate is not the path's: it does not count
    assert tube.deviation(X) == pytest.approx(abs(off), abs=1e-12)
    beyond = np.array([[2.0 + abs(off), 0.0, 0.0]])  # past the end: the distance to the end point
    assert tube.deviation(beyond) == pytest.approx(abs(off), abs=1e-12)


@given(st.integers(0, 2**32 - 1), st.integers(1, 4), st.integers(1, 400), st.sampled_from(["walk", "loops", "line"]),
       st.floats(-7, 1))
@settings(max_examples=80, deadline=None)
def test_distances_to_a_polyline_by_blocks_are_those_to_every_segment(seed, d, K, shape, spread):
    """(stop 23) the tube's distances measure only the blocks of segments that can hold the nearest
    point (it was half of a tube plan's time to measure them all): the same numbers, bit for bit, as
    measuring every segment, on random walks, paths that loop over themselves and straight lines."""
    from stratplan.planning.paths import polyline_distances

    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, K + 1)
    P = {"walk": lambda: np.cumsum(rng.normal(size=(K + 1, d)), axis=0),
         "loops": lambda: np.stack([np.cos(6 * np.pi * t) * (1 + 0.1 * j) for j in range(d)], axis=1),
         "line": lambda: np.outer(t, np.eye(d)[0])}[shape]()
    X = P[rng.integers(0, K + 1, 50)] + rng.normal(scale=10.0 ** spread, size=(50, d))
    A, B = P[:-1], P[1:]
    AB = B - A
    Y = X[:, None, :] - A[None]
    s = np.clip(np.einsum("mkd,kd->mk", Y, AB) / np.maximum(np.einsum("kd,kd->k", AB, AB), 1e-300), 0.0, 1.0)
    every = np.linalg.norm(Y - s[:, :, None] * AB[None], axis=2).min(axis=1)
    assert np.array_equal(polyline_distances(X, A, B), every)


def test_passes_that_do_not_contract_even_when_short_say_so(tmp_path, monkeypatch):
    """A car with two trailers (order 5): even steps of 5e-4 end farther from their targets than they
    began (a pass's error grows like step^1.2 here, with a large constant). The hint used to suggest
    more --segments or a nearer goal, which do not help; it now says why they do not. The moves'
    correction is off: with it this goal converges (since stop 38's wider gate, in under 5,000 moves)."""
    from stratplan.planning import refinement

    monkeypatch.setattr(refinement, "SHOT_RATIO", 0.0)
    robot_file = tmp_path / "two_trailers.yaml"
    robot_file.write_text("""
name: car_two_trailers
parameters: {L: 1, d1: 1, d2: 1}
state: [x, y, theta, phi, theta1, theta2]
order: 5
strata:
  - name: smooth
    fields:
      drive: [cos(theta), sin(theta), tan(phi)/L, 0, sin(theta - theta1)/d1, cos(theta - theta1)*sin(theta1 - theta2)/d2]
      steer: [0, 0, 0, 1, 0, 0]
""")
    result = plan(load_robot(robot_file), goal={"y": 0.5}, max_moves=5000)
    assert not result.converged
    hint = result.stop["hint"]
    assert "times as far from their targets as they began" in hint and "do not help" in hint, hint
    assert "singular" not in hint  # lower orders lose rank everywhere here, not only at the start
    write_outputs(result, tmp_path / "out", plots=False)
    _, err, _ = replayed_error(tmp_path / "out", robot_file, goal={"y": 0.5})
    assert err == pytest.approx(result.error, abs=1e-9) and err <= 0.5  # the best plan, never worse than none


def test_time_spent_on_too_many_segments_asks_for_fewer(tmp_path, monkeypatch, capsys):
    """(stop 23) the unicycle parallel parking in 100,000 segments ran 30 s and was told to "give more
    --segments": every pass was kept, and the time went to the segments. Now it asks for fewer."""
    unicycle = ROBOTS / "unicycle.yaml"
    p = cli_on_a_steady_clock(monkeypatch, capsys, "plan", unicycle, "--goal", "y=1", "--segments", "2000",
                              "--time-limit", "3", "--out", tmp_path, "--no-plots")
    assert p.returncode == 1, p.stderr
    stopped = json.loads((tmp_path / "summary.json").read_text())["stopped"]
    assert stopped["reason"].startswith("the time limit of 3 s ran out at segment ") and "of 2000" in stopped["reason"]
    assert "give fewer --segments" in stopped["hint"] and "more --segments" not in stopped["hint"]
    _, err, _ = replayed_error(tmp_path, unicycle, goal={"y": 1})
    assert err < 1.0  # the best plan found is written and replays to some progress


def test_an_aim_whose_steps_stopped_paying_gives_up_without_differencing_again(monkeypatch):
    """(stop 23) the car to theta = 10: 54 aim corrections, none successful, 747 trial passes for 47
    kept. After steps that hardly shrank the miss, a failed line search differenced the Jacobian
    again (a pass per coordinate) and went on. Now it gives up there; the 66 library CSVs are
    byte-identical, and the car to theta = 10 takes 607 trials. Here a map aim -> reached on which
    Newton stalls: the same verdict (no correction) in 7 passes instead of 12."""
    import types

    from stratplan.planning import aiming

    rng = np.random.default_rng(0)
    for _ in range(10):
        A, c, k = rng.normal(size=(2, 2)), rng.normal(size=2) * rng.uniform(0.5, 3), rng.uniform(0.5, 5)
    target = np.zeros(2)

    def correct():
        calls = []

        def run(aim):
            calls.append(aim)
            x = A @ aim + c + k * np.sin(3 * aim)
            return types.SimpleNamespace(final=x, error=float(np.linalg.norm(x - target)), failure=None)

        first = run(target.copy())
        return aiming.correct_aim(run, target, 1.0, first, 1e-6), len(calls) - 1

    assert correct() == (None, 7)
    monkeypatch.setattr(aiming, "STALE_GAIN", 0.0)  # differencing again after any step, as before
    assert correct() == (None, 12)


def test_aims_that_keep_failing_are_tried_less_often():
    """(stop 24) After more than AIM_STREAK aims in a row that failed, chances to aim are passed over,
    2^(k - AIM_STREAK) - 1 after k failures (at most AIM_BACKOFF); a success resets the count."""
    from stratplan.planning.refinement import AIM_BACKOFF, AIM_STREAK, Refinement

    ref = Refinement.__new__(Refinement)  # only the back-off's own state
    ref.aim_failures, ref.aims_to_skip = 0, 0
    taken = []
    for outcome in [False] * (AIM_STREAK + 5) + [True, False]:
        while not ref._may_aim():
            taken.append("-")
        taken.append("S" if outcome else "f")
        ref._aimed(outcome)
    skips = [len(run) for run in "".join(taken).replace("S", "f").split("f")[1:-1]]
    assert skips == [0] * (AIM_STREAK - 1) + [min(2 ** k - 1, AIM_BACKOFF) for k in range(0, 6)] + [0], taken
    assert ref._may_aim()  # one failure after a success: no chance passed over


def test_a_far_turn_of_the_car_does_not_spend_its_trials_on_failing_aims(tmp_path):
    """(stop 24) The car to theta = 10: 54 aim corrections, none successful, spent 560 of its 607 trial
    passes (47 kept). With the back-off the plan keeps the same 48 passes' worth of path in about 200
    trials; it converges and replays independently. The car to theta = 100 ran out of its 30 s
    before; it now converges in about 1,500 trials."""
    path = ROBOTS / "car.yaml"
    robot = load_robot(path, cache=False)
    result = plan(robot, goal={"theta": 10}, tol=1e-9)
    assert result.converged and result.trials < 300, result.trials
    assert assert_replays(result, path, goal={"theta": 10}) <= 1e-9


TERRAIN = ROOT / "tests" / "robots" / "terrain_walker.yaml"


@pytest.mark.parametrize("goal, segments", [
    ({"x": 0.5, "z1": "0.1*sin(0.5)", "z2": "0.1*sin(0.5)"}, 2),
    ({"x": 2, "y": 0.3, "z1": "0.1*sin(2)", "z2": "0.1*sin(2)"}, None),
    ({"x": -3, "theta": 1, "z1": "0.1*sin(-3)", "z2": "0.1*sin(-3)"}, None),
])
def test_a_walk_on_ground_that_is_not_flat(tmp_path, goal, segments):
    """(stop 24) Found by writing a robot on uneven ground (contacts z - s*sin(x)): the first goal ended
    0.5 away, exit 1, "no step along segment 1 of 2 helps ... a field is singular". The straight way
    from start to goal runs below the crest of sin, so its intermediate targets had a foot 7.7e-4 under
    the ground, which no pass can reach. The way is now kept on the ground (ContactPath): every goal
    converges, replays independently, and every move starts with its stratum's feet on the ground."""
    from conftest import assert_moves_start_touching

    robot = load_robot(TERRAIN, cache=False)
    result = plan(robot, goal=goal, segments=segments, tol=1e-9)
    assert result.converged, (result.error, result.stop)
    assert any("kept on it" in n for n in result.notes)
    write_outputs(result, tmp_path, plots=False)
    _, err, _ = replayed_error(tmp_path, TERRAIN, goal=goal)
    assert err <= 1e-9
    assert_moves_start_touching(tmp_path, TERRAIN, goal=goal)


def test_the_way_kept_on_the_ground_and_its_velocity(monkeypatch):
    """ContactPath: its points keep the contacts at round-off, its ends are the straight path's, its
    velocity is the derivative of its points (central differences), and on flat ground it is the
    straight path itself (so the plans of flat-ground robots are unchanged, byte for byte)."""
    from stratplan.model.robot import CONTACT_TOL
    from stratplan.planning.paths import ContactPath, StraightPath

    robot = load_robot(TERRAIN, cache=False)
    c, jac = robot.contact_functions(("L", "R"))
    p = np.array([0, 0, 0, 0, 0, 0, 0.0])
    q = np.array([2.5, 0.4, 0.3, 0.1, -0.2, 0.1 * np.sin(2.5), 0.1 * np.sin(2.5)])
    straight = StraightPath(p, q)
    assert np.abs(c(straight.points([0.5]))).max() > 1e-3  # the chord runs below the ground
    on = ContactPath.around(straight, c, jac, CONTACT_TOL)
    ts = np.linspace(0, 1, 41)
    P = on.points(ts)
    assert np.abs(c(P)).max() <= 1e-14
    np.testing.assert_array_equal(P[[0, -1]], [p, q])
    h = 1e-6
    fd = (on.points(ts[1:-1] + h) - on.points(ts[1:-1] - h)) / (2 * h)
    np.testing.assert_allclose(on.velocities(ts[1:-1]), fd, atol=1e-8)
    np.testing.assert_allclose(P[:, [0, 1, 2, 3, 4]], straight.points(ts)[:, [0, 1, 2, 3, 4]], atol=1e-15)  # z solved for
    flat = load_robot(ROBOTS / "biped.yaml", cache=False)
    fc, fj = flat.contact_functions(("F1", "F2"))
    line = StraightPath(np.zeros(7), np.array([1, 0.5, 0.2, 0.1, 0.3, 0, 0]))
    import stratplan.model.robot as model_robot

    monkeypatch.setattr(model_robot, "jacobian", None)  # on flat ground nothing is differentiated
    assert ContactPath.around(line, fc, fj, CONTACT_TOL) is line


def test_a_closed_path_on_uneven_ground_keeps_its_unnamed_coordinates_on_it(tmp_path):
    """(stop 24) A closed walk on the terrain, naming x and y only: z1 and z2 kept their start value,
    so the path ran under the ground and was refused ("contact L = -0.00157"). Its unnamed
    coordinates are now solved for to keep the feet on the ground, its own stay as written: it
    converges, replays independently, every move starts on the ground, and it stays in its tube. A
    path that names every coordinate a contact uses, and runs under the ground, is still refused."""
    from conftest import assert_moves_start_touching

    path = {"x": "0.5*sin(2*pi*t)", "y": "0.2*(1-cos(2*pi*t))"}
    result = plan(load_robot(TERRAIN, cache=False), path=path, tol=1e-9)
    assert result.converged and any("unnamed coordinate" in n for n in result.notes), (result.error, result.stop)
    assert result.max_path_deviation() <= result.tube
    write_outputs(result, tmp_path, plots=False)
    _, err, _ = replayed_error(tmp_path, TERRAIN, path=path)
    assert err <= 1e-9
    assert_moves_start_touching(tmp_path, TERRAIN, path=path)
    p = cli("plan", TERRAIN, "--path", "x=2*t,z1=0.1*sin(2)*t,z2=0.1*sin(2)*t", "--out", tmp_path / "b")
    assert p.returncode == 2 and "no coordinate it does not name keeps them on it" in p.stderr, p.stderr


def test_a_way_on_the_ground_through_a_singular_point_is_nan_not_a_crash():
    """ContactPath where the contact's derivative by its solved coordinate vanishes at some t (a
    ground c = z - x**2 solved for x through x = 0): NaN there, which the planner reports where the
    way breaks, never numpy's LinAlgError."""
    from stratplan.planning.paths import ContactPath, StraightPath

    def contacts(X):
        return (X[:, 1] - X[:, 0] ** 2)[:, None]

    def jacobian(X):
        return np.stack([-2 * X[:, 0], np.ones(len(X))], axis=1)[:, None, :]

    on = ContactPath(StraightPath([-1.0, 1.0], [1.0, 1.0]), contacts, jacobian, [0])
    P = on.points(np.linspace(0, 1, 5))  # x = 0 at t = 1/2: dc/dx = 0
    assert np.isnan(P).any()
    assert np.isnan(on.velocities(np.linspace(0, 1, 5))).any()


def test_the_time_limit_holds_inside_a_stiff_flow(tmp_path):
    """(stop 25) The time limit was checked between passes only, so one stiff flow (DOP853 up to
    200,000 field evaluations per move, or the P. Hall coordinates' ODE fallback) ran on: a plan with
    a 1 s limit took 8.4 s here, and a random nilpotent system with fields 1e7 apart took 352 s to
    say its coordinates were stiff. Every counted integration now stops at the plan's deadline; the
    plan ends as any other that ran out of time (exit 1, the best plan, the reason)."""
    import time

    text = """name: stiff
state: [x, y]
inputs: [a, b]
strata:
  - {name: s, contacts: [], fields: {a: {x: 1}, b: {x: -100000*(x - sin(y)), y: 1}}}
"""
    (tmp_path / "stiff.yaml").write_text(text)
    robot = build_robot(parse_spec(text, str(tmp_path / "stiff.yaml")))
    t = time.perf_counter()
    result = plan(robot, goal={"y": 1.0}, time_limit=0.5)
    assert time.perf_counter() - t < 4.0
    assert not result.converged and "time limit of 0.5 s ran out" in result.stop["reason"]
    assert assert_replays(result, tmp_path / "stiff.yaml", goal={"y": 1.0}) == pytest.approx(result.error)


def _walker(tmp_path, legs, side, stance, min_down, extra=""):
    text = walker_text(legs, side, stance, min_down, extra)
    (tmp_path / "walker.yaml").write_text(text)
    return load_robot(tmp_path / "walker.yaml", cache=False)


def test_the_time_limit_holds_in_the_coordinates_of_a_large_merged_algebra(tmp_path):
    """(stop 36, a campaign of random walkers) Three legs, any one down, order 3, exact switching:
    one free nilpotent algebra of 285 elements over the 9 merged fields. Its P. Hall coordinates fell
    back to DOP853, whose rates formed M(h) at O(dim^4), seconds a call, and the deadline was read
    every 64 calls: --time-limit 3 ran past 100 s. The rates now take the forward substitution
    (O(dim^3)) and the deadline is read at every call."""
    robot = _walker(tmp_path, ["L0", "L1", "L2"], [1, 1, -1],
                    '{x: "0.218*sin(theta)", y: "0.631*sin(theta) + 0.2*phi", theta: "side*0.110", phi: 1}', 1,
                    "order: 3\nlimits: {phi_L0: [-1.37, 1.37], phi_L1: [-1.37, 1.37], phi_L2: [-1.37, 1.37]}\n")
    goal = {"x": 0.851, "y": -0.459, "theta": 0.623, "phi_L0": 0.155}
    started = time.perf_counter()
    result = plan(robot, goal=goal, switching="exact", time_limit=3)
    assert time.perf_counter() - started < 40
    assert not result.converged and "time limit of 3 s ran out" in result.stop["reason"]
    assert assert_replays(result, tmp_path / "walker.yaml", goal=goal) == pytest.approx(result.error)


def test_the_preparation_deadline_covers_the_choice_of_strata(tmp_path, monkeypatch):
    """(stop 36, random walkers) Six legs, any two down: the strata around the start are chosen by
    building extended systems on more and more strata (22 at the last level), which ran before the
    preparation's deadline was set and compiled hundreds of fields with no timer at all: 29 s on
    an idle machine with --time-limit 20 (72 s under load). Now the choice is timed too, and so is
    all the symbolic work of building an extended system (here with a preparation floor of 1 s)."""
    import stratplan.planning.planner as planner
    from stratplan.errors import PlanningError

    monkeypatch.setattr(planner, "PREPARATION_FLOOR", 1.0)
    robot = _walker(tmp_path, [f"L{i}" for i in range(6)], [1, -1, 1, 1, -1, -1],
                    '{x: "0.973*cos(theta + phi)", y: "0.303*cos(theta)*sin(phi)", theta: "side*0.372", phi: 1}', 2,
                    "order: 2\n")
    started = time.perf_counter()
    with pytest.raises(PlanningError, match="time limit ran out in the symbolic preparation"):
        plan(robot, goal={"x": 1.443, "y": 0.471, "phi_L0": -0.045}, order=3, time_limit=1)
    assert time.perf_counter() - started < 8


@settings(max_examples=int(os.environ.get("WALKER_EXAMPLES", 3)), deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                 HealthCheck.filter_too_much])
@given(st.integers(3, 4), st.data())
def test_random_walkers_converge_or_end_with_a_reason(tmp_path_factory, legs, data):
    """(stop 36) Walkers the library does not have: leg templates with random stance fields (not
    nilpotent), sides and goals, all legs but one down. Each plan converges, replayed independently
    within tol, or ends with its reason (a plan that does not reach its goal still replays to where
    it says); never an exception other than a PlanningError (fields that lose rank, a preparation
    out of time), which does not count as an example; never past its time limit. The campaign
    behind it (110 robots at 20 s, 49 converged) found the two time limits above;
    ``WALKER_EXAMPLES=100`` runs a larger one."""
    from hypothesis import assume

    from stratplan.errors import PlanningError

    f = st.floats(0.2, 1.0)
    a, b, c, turn = data.draw(f), data.draw(f), data.draw(st.floats(0.3, 1.2)), data.draw(st.floats(0.1, 0.8))
    side = [(-1) ** i for i in range(legs)]
    side[data.draw(st.integers(0, legs - 1))] *= data.draw(st.sampled_from([1, -1]))
    stance = (f'{{x: "{a:.3f}*cos(theta + {c:.3f}*phi)", y: "{b:.3f}*sin(theta + {c:.3f}*phi)", '
              f'theta: "side*{turn:.3f}*cos(phi)", phi: 1}}')
    folder = tmp_path_factory.mktemp("walker")
    robot = _walker(folder, [f"L{i}" for i in range(legs)], side, stance, legs - 1, "order: 2\n")
    goal = {"x": data.draw(st.floats(0.2, 1)) * data.draw(st.sampled_from([1, -1])), "y": data.draw(st.floats(-0.6, 0.6)),
            "theta": data.draw(st.floats(-0.6, 0.6))}
    started = time.perf_counter()
    try:
        result = plan(robot, goal=goal, time_limit=6)
    except PlanningError as exc:
        assert exc.message
        assume(False)
    assert time.perf_counter() - started < 6 + 15  # the limit, and a preparation floor of 10 s
    err = assert_replays(result, folder / "walker.yaml", goal=goal)
    if result.converged:
        assert err <= result.problem.tol * 1.01 + 1e-12
    else:
        assert result.stop and result.stop["reason"], result.stop


TURN_ROUND = {"theta": np.pi, "theta1": np.pi}


def test_the_time_limit_counts_the_symbolic_preparation(monkeypatch):
    """(stop 31) The walk started its own clock after the preparation, which had a deadline of its
    own: the car with two trailers at --order 7 (preparation 5.7 s cold) asked for 30 s ran 37 s, and
    a plan could take up to twice its limit. The limit now counts from the plan's start, and a stop at
    it says what the preparation took when that was a large share. On a steady clock (each reading
    1/400 s later) and a preparation that takes `prep` seconds of it: the walk has what is left."""
    import types

    import stratplan.planning.planner as planner
    from stratplan import replay
    from stratplan.planning import refinement

    now = [0.0]

    def perf_counter():
        now[0] += 1.0 / 400
        return now[0]

    real = planner.choose_extended_system
    prep = [0.0]

    def timed_preparation(*args, **kw):
        out = real(*args, **kw)
        now[0] += prep[0]  # as if it had taken that long
        return out

    monkeypatch.setattr(planner, "choose_extended_system", timed_preparation)
    clock = types.SimpleNamespace(perf_counter=perf_counter)
    monkeypatch.setattr(refinement, "time", clock)
    monkeypatch.setattr(planner, "time", clock)
    monkeypatch.setattr(replay, "time", types.SimpleNamespace(perf_counter=lambda: now[0]))  # read, not advanced
    path = TRAILER
    robot = load_robot(path)
    trials = {}
    far = {"x": 1.07, "y": 0.56, "theta": -2.65, "theta1": -3.31}  # 140 trial passes (turning round now takes 15)
    for prep[0] in (0.0, 0.3, 1.0):
        now[0] = time.perf_counter()  # the preparation's own deadline reads the real clock
        result = plan(robot, goal=far, time_limit=0.6)
        assert not result.converged and "time limit of 0.6 s ran out" in result.stop["reason"]
        assert ("the symbolic preparation took" in result.stop["hint"]) == (prep[0] > 0.25 * 0.6)
        trials[prep[0]] = result.trials
    assert trials[1.0] == 1 < trials[0.3] < trials[0.0]  # out of time before the first pass; half
    assert assert_replays(result, path, goal=far) == pytest.approx(result.error)


def test_a_field_that_overflows_nearby_ends_without_a_numpy_warning(tmp_path):
    """(stop 25) turn = exp(400 x) is 1e225 a little way off: a pass thrown far away printed numpy's
    "RuntimeWarning: overflow encountered in dot" on the user's terminal (the error's norm). And a
    generator's length floored by its typical length (1e225 over the sample points) made every flow
    of a pass that long; the floor is now never above the block's longest length where the pass starts.
    The plan ends honestly, as before the floor (not converged, replayed), with no warning."""
    import warnings

    text = """name: big
state: [x, y, theta]
inputs: [drive, turn]
strata:
  - {name: s, contacts: [], fields: {drive: {x: cos(theta), y: sin(theta)}, turn: {theta: exp(400*x)}}}
"""
    (tmp_path / "big.yaml").write_text(text)
    robot = build_robot(parse_spec(text, str(tmp_path / "big.yaml")))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result = plan(robot, goal={"y": 0.5})
    assert not result.converged and "no contraction" in result.stop["reason"]
    assert assert_replays(result, tmp_path / "big.yaml", goal={"y": 0.5}) == pytest.approx(result.error)


@pytest.mark.parametrize("robot,goal,most", [("quadruped", {"x": 1, "theta": 0.2}, 150), ("octopod", {"x": 1, "theta": 0.2}, 250),
                                             ("hexapod_wave", {"x": 1, "theta": 0.2}, 200),
                                             # with the flows in the planned order 300 moves (octopod: 720)
                                             ("quadruped", {"x": 1, "y": 0.3, "theta": -0.2}, 220)])
def test_a_walk_to_a_heading_on_its_bound_turns_the_body_to_the_inside_only(tmp_path, robot, goal, most):
    """(stop 30) A bound on the body's heading, |theta| <= 0.2, and a goal on it. The legs' stance
    swings both move theta, a left leg one way and a right leg the other, so the commutator of two
    of them went past the bound in either orientation (X, Y, -X, -Y and its mirror both visit +a and
    -a): every pass crossed it, 'no step helps' 1.1e-2 away (or 1e-2, 3e-3). Its cyclic turn
    -Y, X, Y, -X realises the same bracket with the body turned to the inside only (moves.word_for),
    and the flows along single generators run in an order that keeps theta inside
    (moves.order_flows): 60, 108, 84 and 111 moves."""
    path = ROBOTS / f"{robot}.yaml"
    limits = {"theta": (-0.2, 0.2)}
    result = plan(load_robot(path), goal=goal, tol=1e-9, limits=limits)
    assert result.converged and len(result.moves) < most, (result.stop, len(result.moves))
    write_outputs(result, tmp_path, plots=False)
    final, states = dense_replay(tmp_path, path, goal=goal)
    assert np.linalg.norm(final - requested(path, goal=goal)[1]) < 1e-9
    assert np.abs(states[:, load_robot(path).state.index("theta")]).max() <= 0.2 + 1e-9  # 16 instants a move


def test_an_aim_on_a_map_that_jumps_gives_up_at_the_first_rough_probe():
    """(stop 33) At a singular point of the fields the point a pass reaches can jump when its aim
    moves by 1e-6 (the inputs change branch). Differences there are no Jacobian: the correction gives
    up at the first probe that moved the reached point farther than the miss plus ROUGH h, instead
    of taking a Newton step on it."""
    import types

    from stratplan.planning import aiming

    target, calls = np.zeros(3), []

    def run(aim):
        calls.append(aim)
        x = 1.1 * aim + 0.1 + np.where(aim[1] > 0, 0.5, 0.0)  # a jump across aim[1] = 0
        return types.SimpleNamespace(final=x, error=float(np.linalg.norm(x - target)), failure=None)

    first = run(target.copy())
    assert aiming.correct_aim(run, target, 1.0, first, 1e-9) is None
    assert len(calls) == 1 + 2  # the first pass, the smooth probe of aim[0], the rough one of aim[1]
    calls.clear()
    off = np.array([0.0, 1.0, 0.0])  # the same map moved off its jump: Newton converges
    smooth = aiming.correct_aim(lambda a: run(a - off), target, 1.0, run(target - off), 1e-9)
    assert smooth is not None and smooth[0].error <= 1e-9


def test_a_goal_from_a_singular_start_converges():
    """(stop 33) tests/robots/singular_start.yaml: its brackets lose rank at the origin at degree 3
    and span at degree 5 there. From the origin its goal ended exit 1 after the 30 s, no pass kept:
    the aim correction took differences across a jump of the reached point (0.5 for an aim moved by
    5e-7), and its Newton step sent a pass near a pole of the fields, whose P. Hall coordinates the
    ODE fallback integrated until the time ran out. Now the aim gives up at the rough probe and the
    first pass (0.5 -> 0.14) is kept; the plan converges in a few passes and replays independently."""
    path = ROOT / "tests" / "robots" / "singular_start.yaml"
    result = plan(load_robot(path, cache=False), "shift", tol=1e-9, time_limit=15)
    assert result.converged and result.trials <= 20, (result.error, result.stop, result.trials)
    assert assert_replays(result, path, goal={"x": 0.5}) <= 1e-9


def test_a_plan_stopped_near_a_singular_start_says_so(tmp_path, monkeypatch):
    """(stop 33) From the singular start of tests/robots/singular_start.yaml most goals off the
    singular set stall: x = 2, y = 1, psi = 1 ends "at this pace" at 2.41 of 2.45 (measured: at
    order 5, at order 3 on the passes off the start, and going to a nearby regular point first),
    while the same goal from a start off it (u = 0.3, psi = 0.2) converges. The hint said only to try
    a higher order; a plan that stops less than half the way from such a start now names it. The
    best plan found is written and replays to no worse than the start."""
    path = ROOT / "tests" / "robots" / "singular_start.yaml"
    goal = {"y": 0.5, "psi": 0.3}
    result = plan(load_robot(path, cache=False), goal=goal, max_moves=1000)
    assert not result.converged
    assert result.stop["hint"].startswith("the start is a singular point of the fields (at order 3 they lose rank "
                                          "there"), result.stop
    write_outputs(result, tmp_path, plots=False)
    _, err, _ = replayed_error(tmp_path, path, goal=goal)
    assert err == pytest.approx(result.error, abs=1e-9) and err <= np.hypot(0.5, 0.3)
    from stratplan.planning import refinement

    # with its moves corrected (stop 37) this goal is reached in two passes of 237 moves: without,
    # its passes are short enough for the budget to stop it well past half the way
    monkeypatch.setattr(refinement, "SHOT_RATIO", 0.0)
    further = plan(load_robot(path, cache=False), goal={"x": 0.5, "psi": 0.5}, max_moves=900)
    assert not further.converged and further.error < 0.05  # stopped by the budget well past half the way
    assert "singular" not in further.stop["hint"], further.stop


def test_a_pass_whose_moves_outgrow_the_pass_it_corrects_is_not_replayed(monkeypatch):
    """(stop 34) The space arm (tests/robots/space_arm.yaml) with --switching rapid:3: the aim
    correction's probe of q2 by 1e-6, at the start where [joint1, joint2] vanishes, asked for a joint
    move of 3,771 rad, where the pass it probed had moves of 1.9. Its replay took 18 s (600 turns of
    cos(q2), halved to 256 pieces a move), only to be refused as rough. A pass of a correction whose
    largest move is over MOVE_GROWTH times that of the pass it corrects is now thrown away before
    its replay; the plan is the same and replays independently."""
    from stratplan.planning import refinement
    from stratplan.planning.passes import outgrown

    ref = [("s", "u", 1.5), ("s", "v", -0.5)]
    assert outgrown([("s", "u", -150.0)], ref) is None  # 100 times: replayed
    assert "over 100 times that of the pass whose aim it corrects (1.5)" in outgrown([("s", "v", -151.0)], ref)
    assert outgrown([("s", "u", 1e9)], None) is None and outgrown([("s", "u", 1e9)], []) is None
    assert outgrown([("s", "u", float("nan"))], ref) is None  # NaN: the replay's own checks say why

    replayed = []

    def spy(robot, x, moves, *args, **kwargs):
        replayed.append(max((abs(m.amplitude) for m in moves), default=0.0))
        return real(robot, x, moves, *args, **kwargs)

    real = refinement.replay_moves
    monkeypatch.setattr(refinement, "replay_moves", spy)
    monkeypatch.setattr(refinement, "SHOT_RATIO", 0.0)  # the aim correction's probes, not the moves' correction
    path = ROOT / "tests" / "robots" / "space_arm.yaml"
    result = plan(load_robot(path), "turn", switching="rapid:3", tol=1e-9)
    assert result.converged and len(replayed) >= 10
    assert max(replayed) < 10.0, sorted(replayed)[-3:]
    assert assert_replays(result, path, goal={"theta": 1}) <= 1e-9


def test_a_probe_with_no_pass_ends_the_aim_correction():
    """(stop 34) A probe whose pass could not be planned (a rank lost there, or moves outgrown) ends
    at the start state; its difference used to enter the Jacobian as a column of size miss / h."""
    import types

    from stratplan.planning import aiming

    target, calls = np.zeros(2), []

    def run(aim):
        calls.append(aim)
        if aim[0] != 0:
            return types.SimpleNamespace(final=np.zeros(2), error=np.inf, failure="planning: rank lost")
        x = 1.1 * aim + 0.1
        return types.SimpleNamespace(final=x, error=float(np.linalg.norm(x - target)), failure=None)

    assert aiming.correct_aim(run, target, 1.0, run(target.copy()), 1e-9) is None
    assert len(calls) == 2  # the first pass and the probe with no pass


def test_the_time_limit_holds_inside_a_long_replay(monkeypatch):
    """(stop 40) The walk read its time limit before each trial pass only, so a plan could run past
    it by one whole replay: the car with two trailers asked for 0.2 s took 0.31 s. The replay reads
    the limit before every move now, and a pass it cuts stops the plan (the reason says the time
    limit, the pass is not kept). Each drive move of the trailer is slowed by 30 ms here, so a pass
    (about 35 drive moves) replays in over 1 s: the plan asked for 0.3 s ends well before that."""
    robot = load_robot(TRAILER)
    plan(robot, goal={"y": 0.01})  # prepared: the limit is the walk's
    for stratum in robot.strata:
        for flow in stratum.flows:
            if flow is not None and not flow.straight:
                real = flow.flow

                def slow(*args, real=real):
                    time.sleep(0.03)
                    return real(*args)

                monkeypatch.setattr(flow, "flow", slow)
    started = time.perf_counter()
    result = plan(robot, goal=TURN_ROUND, time_limit=0.3)
    took = time.perf_counter() - started
    assert not result.converged and "time limit of 0.3 s ran out" in result.stop["reason"], result.stop
    assert took < 0.6, took
    assert not result.moves or assert_replays(result, TRAILER, goal=TURN_ROUND) == pytest.approx(result.error)
