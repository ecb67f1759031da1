"""Cascade flows of one field (model.flows) against DOP853, and the batched field evaluation."""
from pathlib import Path

import numpy as np
import pytest
import sympy
from scipy.integrate import solve_ivp
from stratplan import load_robot
from stratplan.model import compile_vector
from stratplan.model.flows import cascade_depth, cascade_flow

ROBOTS = Path(__file__).resolve().parents[1] / "robots"


LIBRARY = ["unicycle", "car", "chained5", "hexapod", "quadruped", "fingers", "biped", "free_step3",
           "coupled_walker"]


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


def test_batched_field_evaluation_broadcasts_constants():
    x, y = sympy.symbols("x y")
    f = compile_vector(sympy.Matrix([[1, x], [sympy.cos(y), 0]]), [x, y])
    X = np.array([[0.5, 0.0], [2.0, np.pi]])
    np.testing.assert_allclose(f.many(X), np.array([f(p) for p in X]))
