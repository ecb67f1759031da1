"""Flows of one field (model.flows): the structure (levels, quadratures, blocks), and the flows against
DOP853 at tight tolerances on every library robot, the trailer's cycle and a rotation."""
from pathlib import Path

import numpy as np
import pytest
import sympy
from scipy.integrate import solve_ivp

from stratplan import load_robot
from stratplan.model import build_robot, compile_vector
from stratplan.model.flows import flow_structure
from stratplan.spec import parse_spec

ROBOTS = Path(__file__).resolve().parents[1] / "robots"
LIBRARY = ["unicycle", "car", "car_trailer", "chained5", "hexapod", "quadruped", "fingers", "biped",
           "free_step3", "coupled_walker"]
ROTOR = ("name: rotor\nstate: [x, y, z, w]\nstrata:\n  - name: s\n    fields:\n"
         "      spin: [-y, x, 0, 0]\n      screw: [-y, x, 1, z*x]\n      lift: [0, 0, 1, 0]\n")


def test_flow_structures():
    x, y, th, phi, th1 = sympy.symbols("x y theta phi theta1")
    X = [x, y, th, phi, th1]
    levels = lambda g: flow_structure(sympy.Matrix(g), X).levels  # noqa: E731
    assert levels([sympy.cos(th), sympy.sin(th), 0, 0, 0]) == (((0, 1), ()),)  # a straight line
    assert levels([sympy.cos(th), sympy.sin(th), sympy.tan(phi), 0, 0]) == (((2,), ()), ((0, 1), ()))
    assert flow_structure(sympy.Matrix([1, x, y, th, 0]), X).depth == 3
    assert levels([-y, x, 0, 0, 0]) == (((), ((0, 1),)),)  # a rotation: one block of two
    assert levels([x, 0, 0, 0, 0]) == (((), ((0,),)),)  # x' = x: a cycle of length one
    trailer = [sympy.cos(th), sympy.sin(th), sympy.tan(phi), 0, sympy.sin(th - th1)]
    assert levels(trailer) == (((2,), ()), ((0, 1), ((4,),)))  # theta, then x, y and the block theta1
    assert flow_structure(sympy.Matrix([0] * 5), X).depth == 0
    big = [X[(i + 1) % 5] for i in range(5)]  # one cycle through all five: a block of 5 (allowed)
    assert flow_structure(sympy.Matrix(big), X).blocks == ((0, 1, 2, 3, 4),)


def _dop853(field, x0, u, T, ts):
    return solve_ivp(lambda _t, z: u * field(z).ravel(), (0, T), x0, method="DOP853", rtol=1e-13,
                     atol=1e-14, t_eval=ts).y.T


@pytest.mark.parametrize("name", LIBRARY + ["rotor"])
def test_flows_match_dop853(name):
    robot = build_robot(parse_spec(ROTOR, "rotor.yaml")) if name == "rotor" else load_robot(ROBOTS / f"{name}.yaml")
    rng = np.random.default_rng(abs(hash(name)) % 2**32)
    s = np.array([0.0, 0.25, 0.5, 1.0])
    checked = 0
    for stratum in robot.strata[:4]:
        for j, flow in enumerate(stratum.flows):
            assert flow is not None, (stratum.name, stratum.inputs[j])
            for _ in range(3):
                x0, u, T = rng.uniform(-1, 1, robot.n), rng.uniform(-1.5, 1.5), rng.uniform(0.2, 2.0)
                got = flow.flow(x0, u, T, s * T)
                ref = _dop853(stratum._field_fns[j], x0, u, T, s * T)
                np.testing.assert_allclose(got, ref, atol=1e-12)
                checked += 1
    assert checked >= 6


def test_long_moves_are_halved_and_the_rotation_is_exact():
    robot = build_robot(parse_spec(ROTOR, "rotor.yaml"))
    spin = robot.stratum("s").flows[0]
    ts = np.linspace(0, 1, 9) * 4 * np.pi  # two turns in one move: Picard alone would be slow
    got = spin.flow([1.0, 0.0, 0.3, 0.0], 1.0, 4 * np.pi, ts)
    np.testing.assert_allclose(got[:, :2], np.column_stack([np.cos(ts), np.sin(ts)]), atol=1e-12)


def test_a_flow_that_blows_up_is_declined():
    text = "name: blow\nstate: [x, y]\nstrata:\n  - name: s\n    fields:\n      up: [x**2, 0]\n      side: [0, 1]\n"
    robot = build_robot(parse_spec(text, "blow.yaml"))
    up = robot.stratum("s").flows[0]
    assert up.flow([1.0, 0.0], 1.0, 2.0, [2.0]) is None  # x(t) = 1 / (1 - t) is infinite at t = 1
    np.testing.assert_allclose(up.flow([1.0, 0.0], 1.0, 0.5, [0.5]), [[2.0, 0.0]], atol=1e-12)


def test_batched_field_evaluation_broadcasts_constants():
    x, y = sympy.symbols("x y")
    f = compile_vector(sympy.Matrix([[1, x], [sympy.cos(y), 0]]), [x, y])
    X = np.array([[0.5, 0.0], [2.0, np.pi]])
    np.testing.assert_allclose(f.many(X), np.array([f(p) for p in X]))


def _counting_rates(flow, block):
    """Wrap a block's compiled rates to count their evaluations; returns the counter (a list)."""
    used, rates = flow.block_rates[block]
    calls = [0]

    def counted(*rows):
        calls[0] += 1
        return rates(*rows)

    flow.block_rates[block] = (used, counted)
    return calls


def test_a_block_of_one_coordinate_is_solved_by_newton_in_a_few_evaluations(monkeypatch):
    """The trailer's theta1' = sin(theta - theta1) (a block of one): Newton's method with its linear
    steps solved by the integrating factor takes at most five evaluations of the rate per move (Picard
    took 8 to 17 on turning round's moves), and lands on the fixed point the Picard sweeps find."""
    from stratplan.model import flows

    robot = load_robot(ROBOTS / "car_trailer.yaml")
    drive = robot.strata[0].flows[robot.strata[0].inputs.index("drive")]
    assert drive.structure.blocks == ((4,),)
    calls, solves = _counting_rates(drive, (4,)), [0]
    solve = drive._scalar_block

    def counted_solve(*args):
        solves[0] += 1
        return solve(*args)

    monkeypatch.setattr(drive, "_scalar_block", counted_solve)
    rng = np.random.default_rng(7)
    starts = [(rng.uniform(-1, 1, 5), rng.uniform(-1.2, 1.2)) for _ in range(20)]
    newton = []
    for x0, u in starts:
        newton.append(drive.flow(x0, u, 1.0, [0.5, 1.0]))
    assert calls[0] <= 5 * solves[0], (calls, solves)  # per solve (a move not resolved on 17 nodes takes 33)
    monkeypatch.undo()
    monkeypatch.setattr(flows, "SCALAR_NEWTON_STEPS", 0)  # straight to the Picard sweeps
    calls[0] = 0
    for (x0, u), got in zip(starts, newton):
        np.testing.assert_allclose(got, drive.flow(x0, u, 1.0, [0.5, 1.0]), rtol=0, atol=1e-14)
    assert calls[0] >= 8 * len(starts)  # the sweeps ran, and took longer


def test_a_block_of_one_with_a_constant_derivative_and_one_that_is_declined():
    """y' = x - y with x' = 1 (the rate's derivative by y is the constant -1): the closed form,
    y(t) = x0 + t - 1 + (y0 - x0 + 1) e^-t; and x' = x^2 past its pole (Newton's residual grows, the
    Picard sweeps and the halvings fail too): declined, not a wrong state."""
    text = "name: lag\nstate: [x, y]\nstrata:\n  - name: s\n    fields:\n      f: [1, x - y]\n      g: [0, 1]\n"
    flow = build_robot(parse_spec(text, "lag.yaml")).stratum("s").flows[0]
    assert flow.structure.blocks == ((1,),)
    ts = np.linspace(0.0, 3.0, 7)
    got = flow.flow([0.3, -0.4], 1.0, 3.0, ts)
    np.testing.assert_allclose(got[:, 1], 0.3 + ts - 1 + (-0.4 - 0.3 + 1) * np.exp(-ts), rtol=0, atol=1e-13)
    text = "name: pole\nstate: [x, y]\nstrata:\n  - name: s\n    fields:\n      up: [x**2, 0]\n      side: [0, 1]\n"
    up = build_robot(parse_spec(text, "pole.yaml")).stratum("s").flows[0]
    assert up.structure.blocks == ((0,),)
    assert up.flow([1.0, 0.0], 1.0, 1.5, [1.5]) is None


def test_the_rolling_balls_block_of_two_angles_matches_dop853():
    """(stop 41) No library robot has a nonlinear block of more than one coordinate: the rolling ball
    (tests/robots/rolling_ball.yaml) couples alpha and beta through tan(beta) cos(alpha) and
    -sin(alpha), solved by Picard sweeps and then Newton's method on the collocation equations. 60
    random moves, starts up to 1.2 from the pole at beta = pi/2 and inputs up to 2 (some swing the
    Euler angles by about pi near it), against DOP853 at 1e-13: 200 such moves were at most 7.1e-13
    apart, where DOP853 at 1e-13 and at 3e-14 differ by 6.8e-13."""
    robot = load_robot(Path(__file__).parent / "robots" / "rolling_ball.yaml")
    stratum = robot.stratum("rolling")
    assert [len(b) for f in stratum.flows for b in f.structure.blocks] == [2, 2]
    rng = np.random.default_rng(41)
    s = np.array([0.0, 0.25, 0.5, 1.0])
    for k in range(60):
        j = k % 2
        x0 = np.concatenate([rng.uniform(-1, 1, 2), [rng.uniform(-3, 3), rng.uniform(-1.2, 1.2), rng.uniform(-3, 3)]])
        u = rng.uniform(-2, 2)
        got = stratum.flows[j].flow(x0, u, 1.0, s)
        assert got is not None, (x0, u)
        np.testing.assert_allclose(got, _dop853(stratum._field_fns[j], x0, u, 1.0, s), atol=2e-12)
