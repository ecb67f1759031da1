"""The fast paths: spectral quadrature, batched rates, spectral P. Hall coordinates and cascade flows,
each checked against the slow reference it replaces (DOP853, the per-point M(h) solve)."""
from pathlib import Path

import numpy as np
import pytest
import sympy
from hypothesis import given, settings, strategies as st
from scipy.integrate import solve_ivp

from conftest import assert_replays
from stratplan import chebyshev, load_robot, plan
from stratplan.flows import cascade_depth, cascade_flow
from stratplan.lie_algebra import free_nilpotent_algebra
from stratplan.model import compile_vector
from stratplan.paths import ExpressionPath, PathPiece, StraightPath
from stratplan.planner import backward_coordinates, extended_system
from stratplan.replay import replay_moves

ROBOTS = Path(__file__).resolve().parents[1] / "robots"
LIBRARY = ["unicycle", "car", "chained5", "hexapod", "quadruped", "fingers", "biped", "free_step3",
           "coupled_walker"]


@pytest.mark.parametrize("N", chebyshev.NODE_COUNTS[:3])
def test_cumulative_integral_exact_on_polynomials_and_spectral_on_analytic(N):
    t = chebyshev.nodes(N)
    assert t[0] == 0.0 and t[-1] == pytest.approx(1.0) and np.all(np.diff(t) > 0)
    for p in range(N - 1):
        np.testing.assert_allclose(chebyshev.cumulative_integral(t**p), t ** (p + 1) / (p + 1), atol=1e-14)
    np.testing.assert_allclose(chebyshev.cumulative_integral(np.exp(3 * t)), (np.exp(3 * t) - 1) / 3, atol=1e-13)
    s = np.linspace(0, 1, 7)
    np.testing.assert_allclose(chebyshev.interpolate(np.cos(2 * t), s), np.cos(2 * s), atol=1e-14)


def test_resolution_check_tells_resolved_from_not():
    t = chebyshev.nodes(17)
    assert chebyshev.resolved(np.column_stack([np.sin(t), t**3]))
    assert not chebyshev.resolved(1 / (1 + 100 * (t - 0.5) ** 2))  # a narrow bump needs more nodes
    assert chebyshev.resolved(1 / (1 + 100 * (chebyshev.nodes(257) - 0.5) ** 2))
    assert not chebyshev.resolved(np.where(t > 0.5, 1.0, 0.0))
    assert not chebyshev.resolved(np.full(17, np.nan))


@settings(max_examples=25, deadline=None)
@given(m=st.integers(2, 4), k=st.integers(1, 4), seed=st.integers(0, 10**6))
def test_batched_rates_equal_the_M_solve(m, k, seed):
    alg = free_nilpotent_algebra(m, k)
    rng = np.random.default_rng(seed)
    H, V = rng.normal(size=(5, alg.dim)), rng.normal(size=(5, alg.dim))
    ref = np.array([alg.backward_rates(h, v) for h, v in zip(H, V)])
    np.testing.assert_allclose(alg.backward_rates_many(H, V), ref, atol=1e-12)


def _extended(name):
    robot = load_robot(ROBOTS / f"{name}.yaml")
    task = next(iter(robot.tasks))
    result = plan(robot, task)
    assert assert_replays(result, ROBOTS / f"{name}.yaml") <= result.problem.tol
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
    monkeypatch.setattr("stratplan.planner.NODE_COUNTS", (3,))
    for a, b in zip(backward_coordinates(ext, gamma, 2), slow):
        np.testing.assert_allclose(a, b, atol=1e-14)


def test_cascade_depths():
    x, y, th, phi = sympy.symbols("x y theta phi")
    X = [x, y, th, phi]
    assert cascade_depth(sympy.Matrix([sympy.cos(th), sympy.sin(th), 0, 0]), X) == 0
    assert cascade_depth(sympy.Matrix([sympy.cos(th), sympy.sin(th), sympy.tan(phi), 0]), X) == 1
    assert cascade_depth(sympy.Matrix([1, x, y, th]), X) == 3
    assert cascade_depth(sympy.Matrix([-y, x, 0, 0]), X) is None  # a rotation: x and y drive each other
    assert cascade_depth(sympy.Matrix([x, 0, 0, 0]), X) is None  # x' = x: a cycle of length one


@pytest.mark.parametrize("name", LIBRARY)
def test_cascade_flows_match_dop853(name):
    robot = load_robot(ROBOTS / f"{name}.yaml")
    rng = np.random.default_rng(abs(hash(name)) % 2**32)
    s = np.array([0.25, 0.5, 1.0])
    for stratum in robot.strata[:4]:
        for j, depth in enumerate(stratum.cascade):
            if depth is None:
                continue
            for _ in range(3):
                x0, u, T = rng.uniform(-1, 1, robot.n), rng.uniform(-1.5, 1.5), rng.uniform(0.2, 2.0)
                got = cascade_flow(stratum._field_fns[j].many, depth, x0, u, T, s * T)
                ref = solve_ivp(lambda _t, z: u * stratum.field_vector(j, z), (0, T), x0, method="DOP853",
                                rtol=1e-13, atol=1e-14, t_eval=s * T).y.T
                np.testing.assert_allclose(got, ref, atol=1e-12)


def test_replay_of_a_field_that_is_no_cascade_uses_the_integrator():
    from stratplan.model import build_robot
    from stratplan.spec import parse_spec

    text = ("name: rotor\nstate: [x, y, z]\nstrata:\n  - name: s\n    fields:\n"
            "      spin: [-y, x, 0]\n      lift: [0, 0, 1]\n")
    robot = build_robot(parse_spec(text, "rotor.yaml"))
    assert robot.stratum("s").cascade == [None, 0]

    class M:
        stratum, input, amplitude, duration = "s", "spin", np.pi / 2, 1.0

    np.testing.assert_allclose(replay_moves(robot, [1.0, 0.0, 0.0], [M()]).final, [0, 1, 0], atol=1e-11)


def test_batched_field_evaluation_broadcasts_constants():
    x, y = sympy.symbols("x y")
    f = compile_vector(sympy.Matrix([[1, x], [sympy.cos(y), 0]]), [x, y])
    X = np.array([[0.5, 0.0], [2.0, np.pi]])
    np.testing.assert_allclose(f.many(X), np.array([f(p) for p in X]))
