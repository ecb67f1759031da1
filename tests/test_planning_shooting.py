"""Newton's method on the amplitudes of a pass's moves (stratplan.planning.shooting): the end-point
map's Jacobian against differences of the true replay, corrections that end within what they were
asked or give up, and plans that reach goals the P. Hall iteration alone did not, each replayed by
the independent replay (tests/independent_replay.py)."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_replays
from hypothesis import example, given, settings
from hypothesis import strategies as st
from independent_replay import replay_pieces

from stratplan import load_robot, plan
from stratplan.planning.planner import PlannedMove
from stratplan.planning.shooting import _free_moves, correct_amplitudes, end_point_jacobian
from stratplan.replay import replay_moves

ROOT = Path(__file__).resolve().parents[1]
TRAILER = ROOT / "tests" / "robots" / "car_trailer_plain.yaml"
TWO_TRAILERS = ROOT / "tests" / "robots" / "car_two_trailers.yaml"


@pytest.fixture(scope="module")
def trailer():
    return load_robot(TRAILER)


def _moves(amplitudes, inputs=("drive", "steer")):
    """Moves alternating along the inputs, of unit duration."""
    return [PlannedMove(1, 1, "smooth", inputs[k % len(inputs)], float(a)) for k, a in enumerate(amplitudes)]


def _renamed(moves, amplitudes):
    return [replace(m, amplitude=float(a)) for m, a in zip(moves, amplitudes)]


def _independent_end(path, x0, moves, contact=False):
    """The independent replay's end of the moves (and the largest |contact| of a move's stratum
    where it begins)."""
    pieces = [(m.stratum, m.duration, {m.input: m.amplitude}, {m.input: m.amplitude}) for m in moves]
    end, worst = replay_pieces(Path(path).read_text(), x0, pieces)
    return (end, worst) if contact else end


@given(st.lists(st.floats(-1.5, 1.5), min_size=3, max_size=8), st.floats(-0.5, 0.5))
@settings(max_examples=8, deadline=None)
@example(amplitudes=[0.0, 1.5, 0.625, 0.0, -0.625], phi=0.0)  # CI at stop 40: forward differences, 1.5e-3 off
def test_the_end_point_jacobian_matches_differences_of_the_replay(trailer, amplitudes, phi):
    """d x_M / d a_k (RK4 variational equations, differenced) against central differences of the true
    replay, column by column: a few digits, which is what the Newton steps need. The example steers
    to 1.5 rad, where tan'' is 5,600: forward differences of the variational equations were 1.5e-3
    off there (found by a random seed of CI); they are central now."""
    x0 = np.array([0.1, -0.2, 0.3, phi, -0.1])
    moves = _moves(amplitudes)
    states = replay_moves(trailer, x0, moves).states
    free = list(range(len(moves)))
    J = end_point_jacobian(trailer, states, moves, free)
    h = 1e-6
    for k in free:
        up, down = (np.array(amplitudes, float) for _ in range(2))
        up[k] += h
        down[k] -= h
        column = (replay_moves(trailer, x0, _renamed(moves, up)).final
                  - replay_moves(trailer, x0, _renamed(moves, down)).final) / (2 * h)
        assert np.linalg.norm(J[:, k] - column) <= 1e-4 * (1 + np.linalg.norm(column)), k


@given(st.lists(st.floats(-1.2, 1.2), min_size=6, max_size=10), st.lists(st.floats(-0.2, 0.2), min_size=5, max_size=5))
@settings(max_examples=10, deadline=None)
def test_a_correction_lands_within_what_it_was_asked_or_gives_up(trailer, amplitudes, offset):
    """Moves aimed at a point moved off their end: the correction either gives up (None) or returns
    moves, the same in number, inputs and order, whose independent replay ends within ``want``."""
    x0 = np.zeros(5)
    moves = _moves(amplitudes)
    target = replay_moves(trailer, x0, moves).final + np.array(offset)
    want = 1e-9
    replays = []
    out = correct_amplitudes(trailer, x0, moves, target, want, _renamed, lambda: replays.append(1))
    if out is None:
        return
    assert [(m.stratum, m.input) for m in out] == [(m.stratum, m.input) for m in moves]
    assert np.linalg.norm(_independent_end(TRAILER, x0, out) - target) <= want + 1e-11
    assert len(replays) <= 20  # SHOT_REPLAYS, or SHOT_REPLAYS_CONVERGING while it converges


@pytest.mark.parametrize("ratio, replays, found", [(0.7, 12, False), (0.2, 18, True)])
def test_a_correction_goes_past_its_budget_only_while_it_converges(trailer, monkeypatch, ratio, replays, found):
    """(stop 40) The budget of replays: 12 for a correction whose kept steps cut the miss less than 4
    times (here 0.7 a step: it gives up at the 12th), up to 20 while the last one kept cut it 4 times
    (0.2 a step reaches 1e-12 of a miss of 1 at the 18th). The replay is replaced by one whose miss
    shrinks by ``ratio`` at each step, whatever the amplitudes: only the budget's rule is measured."""
    from stratplan.planning import shooting

    x0 = np.zeros(5)
    moves = _moves([0.7, -0.4, 0.9, 0.3, -0.6, 0.5])
    states = replay_moves(trailer, x0, moves).states
    direction = np.ones(5) / np.sqrt(5)
    target = states[-1] - direction  # a miss of 1
    misses = [1.0]

    def fake_replay(robot, x, trial_moves):
        misses.append(misses[-1] * ratio)
        out = states.copy()
        out[-1] = target + misses[-1] * direction
        return out

    monkeypatch.setattr(shooting, "_replayed", fake_replay)
    calls = []
    out = correct_amplitudes(trailer, x0, moves, target, 1e-12, _renamed, lambda: calls.append(1), states)
    assert (out is not None) == found and len(calls) == replays, (len(calls), misses[-1])


def test_a_correction_of_moves_that_reach_their_target_changes_nothing(trailer):
    moves = _moves([0.7, -0.4, 0.9, 0.3])
    end = replay_moves(trailer, np.zeros(5), moves).final
    assert correct_amplitudes(trailer, np.zeros(5), moves, end, 1e-12, _renamed) == moves


def test_moves_that_lift_or_lower_a_foot_keep_their_amplitudes():
    """On the hexapod the moves that change a contact's value are not corrected: a foot must land
    where the pass put it down (the moves on a stratum keep its contacts; the others are fixed)."""
    path = ROOT / "robots" / "hexapod.yaml"
    robot = load_robot(path)
    result = plan(robot, goal={"x": 0.3}, tol=1e-9)
    moves = result.moves
    states = replay_moves(robot, result.problem.start, moves).states
    free = _free_moves(robot, states, moves)
    changing = [k for k in range(len(moves)) if k not in free]
    assert changing and free
    for k in changing:  # each of them moves a contact
        before, after = (np.array(list(robot.contact_values(states[i]).values())) for i in (k, k + 1))
        assert np.abs(after - before).max() > 1e-9
    target = states[-1] + 0.01 * np.eye(robot.n)[robot.state.index("y")]
    out = correct_amplitudes(robot, result.problem.start, moves, target, 1e-9, _renamed)
    assert out is not None
    assert all(out[k].amplitude == moves[k].amplitude for k in changing)
    end, contact = _independent_end(path, result.problem.start, out, contact=True)
    assert np.linalg.norm(end - target) <= 1e-9 and contact <= 1e-9  # every move begins with its feet down


def test_the_car_with_two_trailers_reaches_a_goal_it_did_not():
    """tests/robots/car_two_trailers.yaml: theta2 = 0.2 ended "at this pace" (a pass's error shrinks
    like its step to the power 1.2 at order 5, 3,340 moves in 17 s, 0.196 away). A pass whose moves are
    corrected lands on its target: converged, replayed independently."""
    robot = load_robot(TWO_TRAILERS)
    goal = {"theta2": 0.2}
    result = plan(robot, goal=goal, tol=1e-8)
    assert result.converged and any(p.shot for p in result.passes)
    assert assert_replays(result, TWO_TRAILERS, goal=goal) <= 1e-8


def test_after_a_corrected_pass_the_walk_lengthens_its_steps_past_those_rejected_before():
    """(stop 38) Two trailers to y = 0.05: every pass misses by 10 to 30 times its step, so with the
    gate at SHOT_RATIO alone the walk was pinned at the steps that miss by just under 10 (0.0047, 12
    passes, 2,664 moves). Once a corrected pass is kept the gate is SHOT_RATIO_AFTER and the steps
    rejected before are forgotten: the steps double to 0.025, past the 0.0063 and 0.0125 rejected
    before (5 passes, 1,075 moves), and the plan replays independently to its goal."""
    robot = load_robot(TWO_TRAILERS)
    goal = {"y": 0.05}
    result = plan(robot, goal=goal, tol=1e-8)
    assert result.converged and all(p.shot for p in result.passes), [p.shot for p in result.passes]
    early = [p.step for p in result.rejected if p.reason.startswith("no contraction")]
    assert max(p.step for p in result.passes) > 1.5 * min(early), (early, [p.step for p in result.passes])
    assert len(result.moves) < 2000, len(result.moves)
    assert assert_replays(result, TWO_TRAILERS, goal=goal) <= 1e-8


def test_the_jacobian_stops_at_the_plans_deadline(trailer):
    """The variational equations read the deadline of the plan's integrations (a pass of thousands
    of moves on a fast field takes thousands of RK4 steps): past it, no Jacobian, so the walk's next
    trial stops the plan at its time limit."""
    import time

    from stratplan.replay import integration_deadline

    moves = _moves([2.5, 0.5, 2.5])
    states = replay_moves(trailer, np.zeros(5), moves).states
    assert end_point_jacobian(trailer, states, moves, [0, 1, 2]) is not None
    with integration_deadline(time.perf_counter() - 1.0):
        assert end_point_jacobian(trailer, states, moves, [0, 1, 2]) is None
        assert correct_amplitudes(trailer, np.zeros(5), moves, states[-1] + 0.1, 1e-9, _renamed) is None


@given(st.integers(-6, 6), st.sampled_from(["drive", "steer"]),
       st.lists(st.floats(-0.05, 0.05), min_size=6, max_size=6))
@example(3, "drive", [0.05, -0.03, 0.04, 0.02, -0.05, 0.03])
@settings(max_examples=8, deadline=None)
def test_the_moves_correction_takes_the_same_steps_whatever_the_inputs_units(trailer, tmp_path_factory, power,
                                                                               scaled_input, change):
    """(stop 39) Steps are taken in the moves' distances (amplitude times its input's field's
    length where the first move along it starts), not in amplitudes: with one input's field
    10^power times longer (its input in units 10^power times smaller), the correction returns the
    same moves, that input's amplitudes 10^power times smaller. In amplitudes the least-norm step leaned on the input whose amplitudes
    are small and the trust radius read 10^power times wider."""
    x0 = np.zeros(5)
    amplitudes = [0.9, 0.5, -0.7, -0.45, 0.3, 0.2]
    moves = _moves(amplitudes)
    target = replay_moves(trailer, x0, _moves(np.add(amplitudes, change))).final
    out = correct_amplitudes(trailer, x0, moves, target, 1e-10, _renamed)
    k = 10.0 ** power
    fields = {"drive": "drive: [cos(theta), sin(theta), tan(phi)/L, 0, sin(theta - theta1)/d]",
              "steer": "steer: [0, 0, 0, 1, 0]"}
    longer = {"drive": f"drive: [{k!r}*cos(theta), {k!r}*sin(theta), {k!r}*tan(phi)/L, 0, {k!r}*sin(theta - theta1)/d]",
              "steer": f"steer: [0, 0, 0, {k!r}, 0]"}
    text = TRAILER.read_text()
    assert fields[scaled_input] in text
    written = tmp_path_factory.mktemp("units") / "longer.yaml"
    written.write_text(text.replace(fields[scaled_input], longer[scaled_input]))
    fast = load_robot(written)
    factor = {name: (1 / k if name == scaled_input else 1.0) for name in fields}
    scaled = [replace(m, amplitude=m.amplitude * factor[m.input]) for m in moves]
    out_fast = correct_amplitudes(fast, x0, scaled, target, 1e-10, _renamed)
    assert (out is None) == (out_fast is None)
    if out is None:
        return
    back = [m.amplitude / factor[m.input] for m in out_fast]
    assert np.allclose(back, [m.amplitude for m in out], rtol=1e-7, atol=1e-12)
    assert np.linalg.norm(_independent_end(TRAILER, x0, out) - target) <= 1e-10 + 1e-11


def test_the_last_pass_of_a_plan_with_no_aim_known_has_its_moves_corrected_first():
    """(stop 39) The unicycle parallel parking lands 0.49 from its goal a distance 1 away. An aim
    correction from no Jacobian takes a pass per coordinate and then six Newton steps (10 trial
    passes); no later pass reuses those differences, so the moves are corrected first: the pass is
    kept shot, not aimed, in at most 5 trial passes, and replays independently to 1e-12."""
    path = ROOT / "robots" / "unicycle.yaml"
    result = plan(load_robot(path), "parallel_park", tol=1e-12)
    assert result.converged and [(p.shot, p.aimed) for p in result.passes] == [(True, False)]
    assert result.trials <= 5, result.trials
    assert assert_replays(result, path, task="parallel_park") <= 1e-12



def test_the_last_pass_is_corrected_by_its_moves_even_with_an_aim_jacobian_known():
    """(stop 40) The car to x = -1.485, y = 0.9927, theta = -2.677 (a random goal of the campaign) aims
    its second pass, so an aim Jacobian is known (Broyden-updated) when the last pass lands off its
    target; its aim converged only linearly. The last pass's moves are corrected first whatever the
    aim knows: it is kept shot, in at most 32 trial passes (41 with the last pass aimed), and
    replays independently to within tol."""
    path = ROOT / "robots" / "car.yaml"
    goal = {"x": -1.485, "y": 0.9927, "theta": -2.677}
    result = plan(load_robot(path), goal=goal, tol=1e-9)
    kept = [p for p in result.passes if p.accepted]
    assert result.converged and any(p.aimed for p in kept[:-1])
    assert kept[-1].shot and not kept[-1].aimed
    assert result.trials <= 32, result.trials
    assert assert_replays(result, path, goal=goal) <= 1e-9


def test_a_correction_that_is_converging_is_not_cut_off():
    """(stop 40) Trailer turning round's first pass (the whole leg) lands 11 from the goal; its
    correction converged (..., 0.84, 0.33, 0.037) and was thrown away at its 12th replay, so the walk
    took 114 trial passes and 2,164 moves. It goes on while its last step cut the miss 4 times: the
    plan is that one pass, corrected, replayed independently to within tol."""
    goal = {"theta": "pi", "theta1": "pi"}
    result = plan(load_robot(TRAILER), goal=goal, tol=1e-9)
    kept = [p for p in result.passes if p.accepted]
    assert result.converged and len(kept) == 1 and kept[0].shot
    assert result.trials <= 20 and len(result.moves) <= 100, (result.trials, len(result.moves))
    assert assert_replays(result, TRAILER, goal=goal) <= 1e-9


def test_a_plan_in_segments_still_corrects_its_aim_and_carries_it():
    """Only the plan's last pass is corrected by its moves first: the unicycle to y = 10 in 20
    segments aims its passes and carries the aim and its Jacobian from segment to segment (about
    1.3 trial passes a segment; shooting each segment first took 80), and replays to its goal."""
    path = ROOT / "robots" / "unicycle.yaml"
    result = plan(load_robot(path), "sideways_far")
    assert result.converged and any(p.aimed for p in result.passes)
    assert not any(p.shot for p in result.passes if p.segment < 20)
    assert result.trials <= 40, result.trials
    assert assert_replays(result, path, task="sideways_far") <= result.problem.tol


def test_a_failed_correction_of_the_moves_first_is_not_followed_by_an_aim_from_cold(monkeypatch):
    """(stop 39) When the moves of a plan's last pass could not be corrected, its aim is not
    corrected either: on the library's tasks and the benchmark's far goals no such aim landed (18
    of 18 failed, 6 to 10 trial passes each). The unicycle to y = 50 has such passes; the walk halves
    the step instead, converges, and replays independently."""
    from stratplan.planning import refinement

    events = []
    first, shoot, aim = refinement.Refinement._shoot_first, refinement.Refinement.shoot, refinement.Refinement.aim

    def spy_first(self, *args):
        answer = first(self, *args)
        events.append("first" if answer else "not first")
        return answer

    def spy_shoot(self, *args):
        out = shoot(self, *args)
        events.append("shot" if out is not None else "unshot")
        return out

    def spy_aim(self, *args, **kw):
        events.append("aim")
        return aim(self, *args, **kw)

    monkeypatch.setattr(refinement.Refinement, "_shoot_first", spy_first)
    monkeypatch.setattr(refinement.Refinement, "shoot", spy_shoot)
    monkeypatch.setattr(refinement.Refinement, "aim", spy_aim)
    path = ROOT / "robots" / "unicycle.yaml"
    goal = {"y": 50}
    result = plan(load_robot(path), goal=goal, tol=1e-9)
    failed = [k for k in range(len(events) - 1) if events[k:k + 2] == ["first", "unshot"]]
    assert failed, events
    assert all(events[k + 2:k + 3] != ["aim"] for k in failed), events
    assert result.converged and assert_replays(result, path, goal=goal) <= 1e-9
