"""Moves (planning.moves): commutator words, sign rules, exact synthesis in the free group, and exact
steering at any nilpotent order, judged by independent replay."""
import itertools
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from stratplan import PlanningError, load_robot, plan, write_outputs
from stratplan.lie.algebra import free_nilpotent_algebra
from stratplan.model import build_robot
from stratplan.planning.moves import merge_moves, synthesize_moves, word_for
from stratplan.spec import parse_spec

from conftest import replayed, replayed_error, request_of, requested


def flow(f, x, a):
    return solve_ivp(lambda t, y: a * f(y), (0, 1), x, method="LSODA", rtol=1e-12, atol=1e-14).y[:, -1]


def unicycle_x(x):
    return np.array([np.cos(x[2]), np.sin(x[2]), 0.0])


def unicycle_y(x):
    return np.array([0.0, 0.0, 1.0])


def test_four_move_commutator_displaces_by_plus_e2_bracket():
    """X, Y, -X, -Y of amplitude e displaces by +e^2 [X, Y] + O(e^3) (ERRATA conventions)."""
    x0 = np.array([0.2, -0.1, 0.7])
    bracket = np.array([np.sin(x0[2]), -np.cos(x0[2]), 0.0])  # [g_drive, g_turn] = (dg_turn/dx) g_drive - ...
    errs = []
    for e in [0.1, 0.05, 0.025]:
        x = x0
        for f, a in [(unicycle_x, e), (unicycle_y, e), (unicycle_x, -e), (unicycle_y, -e)]:
            x = flow(f, x, a)
        errs.append(np.linalg.norm((x - x0) / e ** 2 - bracket))
    assert errs[0] < 0.2 and errs[1] < errs[0] / 1.8 and errs[2] < errs[1] / 1.8  # O(e) remainder


def test_word_sign_rules():
    L = free_nilpotent_algebra(2, 2)
    assert word_for(L, 2, 0.25) == [(0, 0.5), (1, 0.5), (0, -0.5), (1, -0.5)]
    assert word_for(L, 2, -0.25) == [(1, 0.5), (0, 0.5), (1, -0.5), (0, -0.5)]
    L3 = free_nilpotent_algebra(2, 3)
    w = word_for(L3, 3, -0.008)  # odd degree: the cube root keeps the sign
    assert abs(L3.first_kind(L3.moves_to_group(w))[3] + 0.008) < 1e-12


def test_merge_moves():
    assert merge_moves([(0, 1.0), (0, 2.0), (1, 1.0), (1, -1.0), (0, 1.0)]) == [(0, 4.0)]


@settings(max_examples=30, deadline=None)
@given(st.sampled_from([(2, 2), (2, 3), (3, 2), (2, 4), (3, 3)]), st.lists(st.floats(-2, 2), min_size=14, max_size=14))
def test_synthesis_is_exact_in_the_free_group(mk, values):
    L = free_nilpotent_algebra(*mk)
    h = np.array(values[:L.dim])
    moves = synthesize_moves(L, h)
    got = L.moves_to_group([(m.generator, m.amplitude) for m in moves])
    want = L.from_backward(h)
    assert np.abs(got - want).max() < 1e-10
    assert all(a.generator != b.generator for a, b in zip(moves, moves[1:]))  # merged


@settings(max_examples=40, deadline=None)
@given(st.sampled_from([(2, 2), (2, 3), (3, 2), (2, 4), (3, 3)]), st.lists(st.floats(-2, 2), min_size=14, max_size=14),
       st.lists(st.sampled_from([0.0, 1.0, -1.0, 0.5, -3.0]), min_size=3, max_size=3))
def test_words_turned_from_a_bound_are_exact_and_go_no_nearer_to_it(mk, values, rates):
    """(stop 27) A guarded quantity (excursions): each commutator takes, of itself and its mirror
    image, the orientation whose first-order excursion toward the bound is smaller. Each oriented
    word is still the bracket to leading order, the synthesis still exact in the free group, and no
    word goes further toward the bound than the unguarded one."""
    from stratplan.planning.moves import excursion

    L = free_nilpotent_algebra(*mk)
    weights, room = rates[:mk[0]], (0.2, 0.1)
    for i in range(L.dim):
        c = values[i] or 0.5
        plain, turned = word_for(L, i, c), word_for(L, i, c, weights=weights, room=room)
        assert excursion(turned, weights, room) <= excursion(plain, weights, room)
        d = L.basis[i].degree
        lead = [j for j in L.elements_of_degree(d)]
        got = L.first_kind(L.moves_to_group(turned), degree=d)[lead]
        want = L.first_kind(L.moves_to_group(plain), degree=d)[lead]
        assert np.abs(got - want).max() < 1e-9 * max(1.0, abs(c))
    h = np.array(values[:L.dim])
    moves = synthesize_moves(L, h, weights=weights, room=room)
    got = L.moves_to_group([(m.generator, m.amplitude) for m in moves])
    # exact up to round-off, which grows with the words' amplitudes (a squeezed word's widened leaves)
    size = max([1.0] + [abs(m.amplitude) for m in moves]) ** mk[1]
    assert np.abs(got - L.from_backward(h)).max() < 1e-10 + 1e3 * np.finfo(float).eps * size


def test_a_bracket_turned_from_a_bound_keeps_its_excursion_on_the_inside():
    """[X, Y] = X, Y, -X, -Y goes +a along Y first for either sign of its coefficient (the inverse
    word Y, X, -Y, -X too); guarding a quantity that Y raises turns it to -a first."""
    from stratplan.planning.moves import excursion

    L = free_nilpotent_algebra(2, 2)
    room = (np.inf, 0.3)  # 0.3 below the bound: +0.5 along Y would cross it
    for c in (0.25, -0.25):
        assert excursion(word_for(L, 2, c), [0.0, 1.0], room) == pytest.approx(0.5 / 0.3)
        turned = word_for(L, 2, c, weights=[0.0, 1.0], room=room)
        assert excursion(turned, [0.0, 1.0], room) == 0.0 and min(np.cumsum([a for g, a in turned if g == 1])) < 0
        assert L.first_kind(L.moves_to_group(turned))[2] == pytest.approx(c, abs=1e-12)
        assert word_for(L, 2, c, weights=[0.0, 1.0], room=(np.inf, 0.6)) == word_for(L, 2, c)  # it does not cross


def _leaves(basis, i):
    e = basis[i]
    return [e.generator] if e.is_generator else _leaves(basis, e.left) + _leaves(basis, e.right)


@settings(max_examples=60, deadline=None)
@given(st.sampled_from([(2, 2), (2, 3), (3, 3), (2, 4)]), st.floats(0.01, 3), st.sampled_from([1, -1]),
       st.floats(1e-4, 0.5), st.sampled_from([0, 1]))
def test_a_commutator_that_crosses_a_bound_either_way_is_squeezed_inside(mk, size, sign, up, moving):
    """(stop 35) Mirrored or turned, a commutator along a field that alone moves the guarded quantity
    still crosses a bound closer than its amplitude. moves.squeeze divides that field's amplitudes
    by k and multiplies the others' by k^(m / (d - m)) (m of the Hall element's d leaves move it):
    the excursion falls inside the room (to SQUEEZE_TO of it; k at most SQUEEZE_MAX), each
    generator's amplitudes still sum to zero, and the degree-d part of the log, c B, is unchanged."""
    from stratplan.planning.moves import CLOSE, SQUEEZE_MAX, WIDEN_MAX, excursion

    L = free_nilpotent_algebra(*mk)
    weights = [0.0] * mk[0]
    weights[moving] = 1.0
    room = (up, up)
    for i in range(mk[0], L.dim):
        c = sign * size
        plain, squeezed = word_for(L, i, c), word_for(L, i, c, weights=weights, room=room)
        d = L.basis[i].degree
        leaves = [g for g, _ in plain]
        if moving not in leaves or all(g == moving for g in leaves):
            assert excursion(squeezed, weights, room) <= excursion(plain, weights, room)
            continue
        used, before = excursion(squeezed, weights, room), excursion(plain, weights, room)
        m = _leaves(L.basis, i).count(moving)
        assert used <= max(CLOSE, before / min(SQUEEZE_MAX, WIDEN_MAX ** ((d - m) / m))) * (1 + 1e-9)
        assert used <= before * (1 + 1e-12)
        for g in range(mk[0]):
            assert abs(sum(a for h, a in squeezed if h == g)) < 1e-9 * max(1.0, size)
        lead = L.elements_of_degree(d)
        got = L.first_kind(L.moves_to_group(squeezed), degree=d)[lead]
        want = L.first_kind(L.moves_to_group(plain), degree=d)[lead]
        scale = max(1.0, max(abs(a) for _, a in squeezed)) ** d  # the log's terms cancel at this size
        assert np.abs(got - want).max() < 1e-12 * scale


def test_squeeze_by_hand():
    """X, Y, -X, -Y of amplitude 1 with Y guarded and 0.1 of room: k = (1 / 0.1) / SQUEEZE_TO = 20,
    so Y's amplitude is 0.05 (half the room) and X's 20; a room of 1e-6 would need k = 2e6, capped
    where X would grow more than WIDEN_MAX times. A word that fits, or whose leaves all move the
    quantity, is left alone."""
    from stratplan.planning.moves import WIDEN_MAX, excursion, squeeze

    word = [(0, 1.0), (1, 1.0), (0, -1.0), (1, -1.0)]
    got = squeeze(word, [0.0, 1.0], (np.inf, 0.1))
    assert [g for g, _ in got] == [0, 1, 0, 1]
    assert [a for _, a in got] == pytest.approx([20.0, 0.05, -20.0, -0.05])
    assert excursion(got, [0.0, 1.0], (np.inf, 0.1)) == pytest.approx(0.5)
    capped = squeeze(word, [0.0, 1.0], (np.inf, 1e-6))
    assert capped[1][1] == pytest.approx(1 / WIDEN_MAX) and capped[0][1] == pytest.approx(WIDEN_MAX)
    assert squeeze(word, [0.0, 1.0], (np.inf, 2.0)) == word
    assert squeeze(word, [1.0, 1.0], (np.inf, 0.1), m=2, d=2) == word
    # [X, [X, Y]]: Y is one of 3 leaves, so X's amplitude grows by k^(1/2)
    deep = squeeze([(0, 1.0), (1, 1.0)], [0.0, 1.0], (np.inf, 0.1), m=1, d=3)
    assert [a for _, a in deep] == pytest.approx([20.0 ** 0.5, 0.05])


def test_a_commutator_of_two_fields_that_both_move_the_quantity_is_turned_to_one_side():
    """(stop 30) X lowers a guarded quantity and Y raises it (a right and a left leg turning the
    body). X, Y, -X, -Y visits -a and +a, and so do its mirror image and both inverses, so at a
    bound no orientation keeps inside. A cyclic turn by whole parts is a conjugate, the same bracket
    to leading order: -Y, X, Y, -X goes down only, and Y, -X, -Y, X up only."""
    from stratplan.planning.moves import excursion

    L = free_nilpotent_algebra(2, 2)
    weights = [-1.0, 1.0]
    for c in (0.25, -0.25):
        plain = word_for(L, 2, c)
        for room, side in (((np.inf, 0.1), -1), ((0.1, np.inf), 1)):
            assert excursion(plain, weights, room) == pytest.approx(0.5 / 0.1)
            turned = word_for(L, 2, c, weights=weights, room=room)
            assert excursion(turned, weights, room) == 0.0
            sums = np.cumsum([weights[g] * a for g, a in turned])
            assert np.all(side * sums >= -1e-15) and np.abs(sums).max() == pytest.approx(1.0)
            assert L.first_kind(L.moves_to_group(turned))[2] == pytest.approx(c, abs=1e-12)
            assert any(turned == plain[k:] + plain[:k] for k in range(4))  # a cyclic turn of the word


def test_flows_along_single_generators_are_ordered_to_stay_inside():
    """(stop 30) moves.order_flows: the degree-1 flows of a pass run in the planned order unless it
    crosses the room; then each step takes the flow that leaves the quantity furthest inside."""
    from stratplan.planning.moves import excursion, order_flows

    flows = [(0, 0.5), (1, 0.5), (2, 0.3)]
    weights = [1.0, -1.0, 0.0]
    assert order_flows(flows, weights, (np.inf, 1.0)) == flows  # +0.5 fits under 1
    turned = order_flows(flows, weights, (np.inf, 0.1))
    assert turned == [(1, 0.5), (0, 0.5), (2, 0.3)] and excursion(turned, weights, (np.inf, 0.1)) == 0.0
    assert order_flows(flows, weights, (0.1, np.inf)) == flows  # at the lower bound the planned order is best
    # the room below counts too: -0.8, then +0.3 before -0.9 (down to -1.4 at the end, no lower on the way)
    assert order_flows([(0, 0.8), (1, -0.9), (2, -0.3)], [-1.0, 1.0, -1.0], (0.8, 0.3)) == [(0, 0.8), (2, -0.3), (1, -0.9)]
    # in a pass: the flows of a degree-1 target ordered, the bracket their order adds undone
    L = free_nilpotent_algebra(2, 2)
    h = np.array([0.5, 0.5, 0.0])
    for room in ((np.inf, 0.1), (0.1, np.inf)):
        word = [(m.generator, m.amplitude) for m in synthesize_moves(L, h, weights=[1.0, -1.0], room=room)]
        assert excursion(word, [1.0, -1.0], room) <= 1.0
        assert np.abs(L.moves_to_group(word) - L.from_backward(h)).max() < 1e-12


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 3), st.floats(-2, 2)), max_size=6),
       st.lists(st.sampled_from([0.0, 1.0, -1.0, 0.5, -3.0]), min_size=4, max_size=4),
       st.tuples(st.floats(1e-3, 3), st.floats(1e-3, 3)))
def test_ordered_flows_are_a_permutation_that_goes_no_nearer_to_a_bound(flows, weights, room):
    from stratplan.planning.moves import CLOSE, excursion, order_flows

    out = order_flows(flows, weights, room)
    assert sorted(out) == sorted(flows)
    assert excursion(out, weights, room) <= excursion(flows, weights, room)
    if excursion(flows, weights, room) <= CLOSE:
        assert out == flows


def test_blocks_are_ordered_to_keep_every_guarded_quantity_inside():
    """(stop 28) excursions.order_blocks: the hexapod's leg 1 at 0.15 below a bound of 0.2; its
    stance (S1) raises it by 0.1 and its swing in the air (S2) lowers it by 0.1. Air first keeps it
    inside; the planned order is kept when no order is better; when two guards want opposite
    orders, the order that goes least beyond any bound wins."""
    from stratplan.planning.excursions import Guard, order_blocks

    robot = load_robot(Path(__file__).resolve().parents[1] / "robots/hexapod.yaml")
    x = np.zeros(robot.n)
    x[robot.state.index("phi1")] = 0.15
    stance, air = [("S1", "u1", 0.1)], [("S2", "u1", -0.1)]
    leg1 = Guard("phi1", -0.2, 0.2)
    assert order_blocks(robot, x, [leg1], [stance, air]) == (1, 0)
    assert order_blocks(robot, x, [leg1], [air, stance]) == (0, 1)
    assert order_blocks(robot, x, [Guard("phi1", -1, 1)], [stance, air]) == (0, 1)  # nothing crosses
    assert order_blocks(robot, x, [Guard("phi2", -0.2, 0.2)], [stance, air]) == (0, 1)  # moves not phi2
    # leg 2 at 0.15, 0.05 below its bound too: its swing in S1 lowers it, its stance in S2 raises it
    x[robot.state.index("phi2")] = 0.15
    leg2 = Guard("phi2", -0.2, 0.2)
    blocks = [[*stance, ("S1", "u2", -0.08)], [*air, ("S2", "u2", 0.08)]]
    assert order_blocks(robot, x, [leg2], blocks) == (0, 1)
    assert order_blocks(robot, x, [leg1, leg2], blocks) == (1, 0)  # leg 2 0.03 beyond, against leg 1's 0.05
    blocks = [[*stance, ("S1", "u2", -0.2)], [*air, ("S2", "u2", 0.2)]]
    assert order_blocks(robot, x, [leg1, leg2], blocks) == (0, 1)  # now leg 2 would go 0.15 beyond


def test_free_step_three_move_count():
    """METHOD-NOTES: the free step-3 two-input system is steered exactly in about 23 moves."""
    L = free_nilpotent_algebra(2, 3)
    h = np.array([1, 0.5, -0.3, 0.2, 0.4])
    assert len(synthesize_moves(L, h)) <= 23


def test_order_two_recipe_is_the_papers():
    """Order 2: commutator for h3, then h2 along Y, then h1 along X (B_s first)."""
    L = free_nilpotent_algebra(2, 2)
    h = np.array([0.5, 0.5, 0.75])
    moves = synthesize_moves(L, h)
    e = np.sqrt(0.75)
    assert [m.generator for m in moves] == [0, 1, 0, 1, 0]
    assert [m.amplitude for m in moves] == pytest.approx([e, e, -e, -e + 0.5, 0.5])


ROOT = Path(__file__).resolve().parents[1]


def replay_plan(tmp_path, robot_path, **kw):
    robot = load_robot(robot_path)
    result = plan(robot, **kw)
    write_outputs(result, tmp_path, plots=False)
    _, err, _ = replayed_error(tmp_path, robot_path, **request_of(kw))
    return result, err


@pytest.mark.parametrize("robot, task, order", [
    ("robots/chained4.yaml", "reach", 3), ("robots/chained4.yaml", "park", 3),
    ("robots/chained5.yaml", "reach", 4), ("robots/free_step3.yaml", "reference", 3),
    ("tests/robots/free_step2_three_inputs.yaml", "far", 3),
    ("tests/robots/stratified_step3.yaml", "reach", 3),
    ("tests/robots/stratified_step3.yaml", "reach", 4),
    ("robots/chained4.yaml", "reach", 4),
])
def test_one_pass_one_segment_exact(tmp_path, robot, task, order):
    result, err = replay_plan(tmp_path, ROOT / robot, task=task, order=order, iterations=1, fixed_segments=True, segments=1)
    assert err < 1e-13 and result.iterations == 1


def test_free_step_three_reference(tmp_path):
    """METHOD-NOTES: 0 -> (1, .5, -.3, .2, .4) in 23 moves to about 2e-15."""
    result, err = replay_plan(tmp_path, ROOT / "robots/free_step3.yaml", task="reference", iterations=1, fixed_segments=True)
    assert result.error < 1e-13 and len(result.moves) <= 23  # DOP853 replay at 1e-12 tolerances
    assert err < 1e-12


def monomials(weights, target):
    """Exponent tuples over the coordinates whose weighted degree is ``target``."""
    out = []
    ranges = [range(target // w + 1) for w in weights]
    for exps in itertools.product(*ranges):
        if sum(e * w for e, w in zip(exps, weights)) == target:
            out.append(exps)
    return out


def random_system_text(weights, m, coeffs, stratified, scales=None):
    """Generator i moves x_i at unit speed; coordinate j of weight w_j gets a polynomial of weighted
    degree w_j - 1 in the lighter coordinates. Each bracket of length r has weighted degree -r, so
    the system is nilpotent of order max(weights). ``scales``: field i multiplied by scales[i] (the
    same system in other input units)."""
    n = len(weights)
    names = [f"x{j + 1}" for j in range(n)]
    c = iter(coeffs)
    fields = []
    for i in range(m):
        comps = []
        for j in range(n):
            if j < m:
                comps.append("1" if j == i else "0")
                continue
            lighter = [k for k in range(n) if weights[k] < weights[j]]
            terms = []
            for exps in monomials([weights[k] for k in lighter], weights[j] - 1):
                a = next(c)
                if a:
                    mono = "*".join(f"{names[k]}**{e}" for k, e in zip(lighter, exps) if e) or "1"
                    terms.append(f"({a})*{mono}")
            comps.append(" + ".join(terms) or "0")
        if scales is not None:
            comps = [v if v == "0" else f"{scales[i]!r}*({v})" for v in comps]
        fields.append(comps)
    state = names + (["s", "h"] if stratified else [])
    pad = (["0", "0"] if stratified else [])
    lines = ["name: random", f"state: [{', '.join(state)}]", f"order: {max(weights)}"]
    if stratified:
        lines += ["contacts: {A: h}", "strata:", "  - name: down", "    contacts: [A]", "    fields:"]
    else:
        lines += ["strata:", "  - name: smooth", "    fields:"]
    for i, comps in enumerate(fields):
        lines.append(f"      u{i + 1}: [{', '.join(repr(v) for v in comps + pad)}]")
    if stratified:  # the foot swings and lifts in the air, decoupled from the body
        lines += ["  - name: air", "    contacts: []", "    fields:", "      swing: {s: 1}", "      lift: {h: 1}"]
    return "\n".join(lines) + "\n", state


SHAPES = [((1, 1, 2, 3), 2), ((1, 1, 2, 3, 3), 2), ((1, 1, 2, 3, 4), 2), ((1, 1, 1, 2, 2, 3), 3)]


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.sampled_from(SHAPES), st.lists(st.integers(-2, 2), min_size=60, max_size=60), st.booleans(),
       st.lists(st.floats(-0.8, 0.8), min_size=8, max_size=8))
@example(shape=SHAPES[2], stratified=True,  # (stop 33) its moves pass through x5 = 265: round-off 1.5e-12
         coeffs=[-1, 1, -1, 1, -1, 0, 2, 0, 0, 0, -1, 1, -1, -2, 1, 2, -1, -2, -1, 0, -2, -2, 0, 0, 1, 2] + [0] * 34,
         goal=[0.0, -0.4745461440588883, 0.8, 0.0, 0.0, 0.0, 0.3288860081883116, -0.3886544853098367])
def test_random_nilpotent_systems_one_pass_exact(tmp_path_factory, shape, coeffs, stratified, goal):
    weights, m = shape
    text, state = random_system_text(weights, m, coeffs, stratified)
    target = dict(zip(state[: len(weights)], goal))
    if stratified:
        target["s"] = goal[-1]
    error, size = one_pass_error(tmp_path_factory, text, target, with_size=True)
    assert error < 1e-12 * size, text


def one_pass_error(tmp_path_factory, text, target, with_size: bool = False):
    """The independently replayed error of one pass on one segment to ``target`` (a draw that is not
    controllable along the path is skipped). ``with_size``: also the largest coordinate (at least 1)
    where the replayed moves begin, the scale of the round-off. (A draw whose moves pass through
    x5 = 265 ended 1.5e-12 from its goal in the replay at rtol 1e-13, and 1.5e-13 in the planner's.)"""
    folder = tmp_path_factory.mktemp("nil")
    (folder / "robot.yaml").write_text(text)
    robot = build_robot(parse_spec(text, str(folder / "robot.yaml")))
    try:
        result = plan(robot, goal=target, iterations=1, fixed_segments=True, tol=1e-14)
    except PlanningError:
        assume(False)  # this draw is not controllable along the path
    write_outputs(result, folder / "out", plots=False)
    error = replayed_error(folder / "out", folder / "robot.yaml", goal=target)[1]
    if not with_size:
        return error
    x0, _ = requested(folder / "robot.yaml", goal=target)
    _, starts = replayed((folder / "out" / "controls.csv").read_text(), text, x0)
    return error, max([1.0] + [float(np.abs(x).max()) for _, x in starts])


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.sampled_from(SHAPES), st.lists(st.integers(-2, 2), min_size=60, max_size=60),
       st.lists(st.integers(-4, 4), min_size=3, max_size=3), st.lists(st.floats(-0.8, 0.8), min_size=8, max_size=8))
def test_random_nilpotent_systems_in_other_input_units_stay_exact(tmp_path_factory, shape, coeffs, powers, goal):
    """(stop 25) The moves' amplitudes are balanced by the fields' lengths (a field k times longer
    gets 1/k of the input, so every flow moves the state alike). The graded correction realises what
    the moves really produce, so the plan must stay exact at round-off for any scales. With fields
    1e-4 long a bracket of three is 1e-12, which the symbolic zero test (then absolute at 1e-10)
    called zero, and the relations between fields dropped coefficients below 1e-12: both inexact."""
    weights, m = shape
    scales = [10.0 ** p for p in powers]
    text, state = random_system_text(weights, m, coeffs, False, scales)
    spread = max(scales) / min(scales)  # the inputs' rounding grows with it
    assert one_pass_error(tmp_path_factory, text, dict(zip(state, goal))) < 1e-12 * spread, text


@pytest.mark.parametrize("k", [1e-4, 1e4])
def test_a_robot_whose_inputs_all_share_other_units_gets_the_same_plan(tmp_path, k):
    """(stop 26) Every field k times longer is the same robot with its inputs in other units: the
    same moves, each amplitude / k, and an exact plan. When the fields all had one length the
    planner skipped the balancing, so the minimum-norm solve ran on columns 1e4, 1e8 and 1e12 long:
    its rounding (1e-9 in the state) passed the resolution test, which was absolute in the inputs'
    units, and the one-pass error was 1.2e-7 where round-off was due (0.65 in another draw, where
    the thresholds of the moves were also in the inputs' units)."""
    coeffs = [1, -1, -2, -1, 0, 0, -1, 1, 1, 0, 1, -1, 1, 1, 1, 2, -2, 2, 1, 0] + [0] * 40
    goal = dict(zip(["x1", "x2", "x3", "x4", "x5"], [-0.423, -0.735, 0.025, -0.496, 0.006]))
    plans = {}
    for scale in (1.0, k):
        text, _ = random_system_text((1, 1, 2, 3, 3), 2, coeffs, False, [scale, scale])
        (tmp_path / f"{scale}.yaml").write_text(text)
        robot = build_robot(parse_spec(text, str(tmp_path / f"{scale}.yaml")))
        plans[scale] = plan(robot, goal=goal, iterations=1, fixed_segments=True, tol=1e-14)
        write_outputs(plans[scale], tmp_path / f"out{scale}", plots=False)
        assert replayed_error(tmp_path / f"out{scale}", tmp_path / f"{scale}.yaml", goal=goal)[1] < 1e-12
    ref = np.array([m.amplitude for m in plans[1.0].moves])
    got = np.array([m.amplitude for m in plans[k].moves]) * k
    assert got.shape == ref.shape and np.allclose(got, ref, rtol=1e-9, atol=1e-12)


def test_a_retreat_moves_the_limited_legs_in_by_the_bracket_moves_size():
    """(stop 38) excursions.retreat: the margin it leaves at a bound is twice the overshoot plus
    sqrt(e0), the size of the degree-2 bracket moves that a correction of e0 asks; with only e0 the
    last approach's commutators cross the bound again. The retreat's two passes (the legs in, then
    the target with them in) are kept only when both contract; the feet's heights (a contact: lifting
    a foot leaves the stratum) and ranges narrower than four margins are left alone."""
    from types import SimpleNamespace

    from stratplan.planning.excursions import retreat

    robot = load_robot(Path(__file__).resolve().parents[1] / "robots/hexapod.yaml")
    k, h = robot.state.index("phi1"), robot.state.index("h1")
    limits = {"phi1": (-0.5, 0.5), "h1": (0.0, 0.3), "phi2": (0.49, 0.51)}

    def walk_landing(error):
        asked, kept = [], []

        def attempt(start, gamma, goal, *rest):
            asked.append(goal.copy())
            return SimpleNamespace(limit=None, failure=None, error=error * np.linalg.norm(goal - start),
                                   final=goal.copy())

        walk = SimpleNamespace(robot=robot, opt=SimpleNamespace(limits=limits), attempt=attempt,
                               keep=lambda att, goal, *rest: kept.append(goal.copy()),
                               reject=lambda *rest: None)
        return walk, asked, kept

    x, target = np.zeros(robot.n), np.zeros(robot.n)
    x[k], target[k], target[0] = 0.499, 0.5, 1e-3
    x[robot.state.index("phi2")] = target[robot.state.index("phi2")] = 0.5
    e0, over = 1e-4, 1e-3
    walk, asked, kept = walk_landing(0.0)
    reached = retreat(walk, x, target, e0, over, 0, 0, 0.1, 0.5)
    margin = 2 * over + np.sqrt(e0)
    inner, landing = asked
    assert inner[k] == pytest.approx(0.5 - margin) and landing[k] == pytest.approx(0.5 - margin)
    np.testing.assert_array_equal(np.delete(inner, k), np.delete(x, k))  # only the leg moves in
    np.testing.assert_array_equal(np.delete(landing, k), np.delete(target, k))
    assert inner[h] == 0.0 and inner[robot.state.index("phi2")] == 0.5
    assert [list(g) for g in kept] == [list(inner), list(landing)] and np.array_equal(reached, landing)
    assert walk.retreated == e0
    # a pass that does not contract: neither is kept, and the walk goes on from where it was
    walk, asked, kept = walk_landing(0.9)
    assert retreat(walk, x, target, e0, over, 0, 0, 0.1, 0.5) is None and kept == [] and len(asked) == 1
    # nothing near a bound: no retreat
    x[k], target[k] = 0.3, 0.3
    walk, asked, kept = walk_landing(0.0)
    assert retreat(walk, x, target, e0, over, 0, 0, 0.1, 0.5) is None and asked == []
