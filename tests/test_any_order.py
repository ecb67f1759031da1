"""Exact steering at any nilpotent order (issue 3), judged by independent replay."""
import itertools
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings, strategies as st

from conftest import assert_replays, replayed_error
from stratplan import PlanningError, load_robot, plan, write_outputs
from stratplan.lie_algebra import free_nilpotent_algebra
from stratplan.model import build_robot
from stratplan.spec import parse_spec

ROOT = Path(__file__).resolve().parents[1]


def replay_plan(tmp_path, robot_path, **kw):
    robot = load_robot(robot_path)
    result = plan(robot, **kw)
    write_outputs(result, tmp_path, plots=False)
    _, err, _ = replayed_error(tmp_path, robot_path)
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
    result, err = replay_plan(tmp_path, ROOT / robot, task=task, order=order, iterations=1, segments=1)
    assert err < 1e-10 and result.iterations == 1


def test_free_step_three_reference(tmp_path):
    """METHOD-NOTES: 0 -> (1, .5, -.3, .2, .4) in 23 moves to about 2e-15."""
    result, err = replay_plan(tmp_path, ROOT / "robots/free_step3.yaml", task="reference", iterations=1)
    assert result.error < 1e-13 and len(result.moves) <= 23  # DOP853 replay at 1e-12 tolerances
    assert err < 1e-12


def test_esig_log_signature_equals_bch_product_of_moves():
    """Chen: a piecewise-linear input path's log-signature is the log of its product of moves."""
    import esig  # the independent implementation (RoughPy underneath), a test dependency
    rng = np.random.default_rng(5)
    for m, k in [(2, 4), (3, 3), (2, 5)]:
        L = free_nilpotent_algebra(m, k)
        moves = [(int(rng.integers(m)), float(rng.normal())) for _ in range(7)]
        path = np.zeros((len(moves) + 1, m))
        for j, (g, a) in enumerate(moves):
            path[j + 1] = path[j]
            path[j + 1, g] += a
        np.testing.assert_allclose(esig.stream2logsig(path, k), L.first_kind(L.moves_to_group(moves)), atol=1e-10)


def test_higher_order_lowers_the_one_pass_error():
    for name, goal in [("hexapod", {"x": 0.5, "y": 0.5}), ("unicycle", {"y": 0.5}), ("unicycle", {"y": 1})]:
        robot = load_robot(ROOT / "robots" / f"{name}.yaml")
        path = ROOT / "robots" / f"{name}.yaml"
        errors = [assert_replays(plan(robot, goal=goal, iterations=1, order=k), path) for k in (2, 3, 4, 5)]
        assert all(b < a for a, b in zip(errors, errors[1:])), (name, goal, errors)


@pytest.mark.parametrize("order", [2, 3, 4])
def test_iteration_converges_at_every_order(tmp_path, order):
    result, err = replay_plan(tmp_path, ROOT / "robots/unicycle.yaml", goal={"y": 1}, order=order, tol=1e-9)
    assert result.converged and err < 1e-9


def test_car_iteration_matches_method_notes(tmp_path):
    result, err = replay_plan(tmp_path, ROOT / "robots/car.yaml", task="sideways", iterations=4, tol=1e-12)
    np.testing.assert_allclose([p.error for p in result.passes], [0.255, 8.3e-3, 6.5e-5, 2.3e-8], rtol=0.1)


def test_auto_order_and_refusal():
    robot = load_robot(ROOT / "robots/chained5.yaml")
    result = plan(robot, task="reach", order="auto", iterations=1)
    assert result.orders == {"smooth": 4} and assert_replays(result, ROOT / "robots/chained5.yaml") < 1e-12
    with pytest.raises(PlanningError) as exc:
        plan(robot, task="reach", order=3)
    msg = str(exc.value)
    assert "missing directions: x5" in msg and "smallest order that spans along the path is 4" in msg


def test_cli_refuses_too_low_an_order_and_unicycle_reaches_tol(tmp_path):
    cmd = [sys.executable, "-m", "stratplan.cli.main", "plan"]
    p = subprocess.run(cmd + ["robots/chained4.yaml", "--task", "park", "--order", "2", "--out", tmp_path / "a"],
                       capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 2 and "x4" in p.stderr and "--order 3" in p.stderr and "Traceback" not in p.stderr
    p = subprocess.run(cmd + ["robots/unicycle.yaml", "--task", "parallel_park", "--tol", "1e-9", "--order", "3",
                              "--out", tmp_path / "b"], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    _, err, _ = replayed_error(tmp_path / "b", ROOT / "robots/unicycle.yaml")
    assert err < 1e-9


# ---- random nilpotent systems: weighted-homogeneous triangular polynomial fields ---------------

def monomials(weights, target):
    """Exponent tuples over the coordinates whose weighted degree is ``target``."""
    out = []
    ranges = [range(target // w + 1) for w in weights]
    for exps in itertools.product(*ranges):
        if sum(e * w for e, w in zip(exps, weights)) == target:
            out.append(exps)
    return out


def random_system_text(weights, m, coeffs, stratified):
    """Generator i moves x_i at unit speed; coordinate j of weight w_j gets a polynomial of weighted
    degree w_j - 1 in the lighter coordinates. Each bracket of length r has weighted degree -r, so
    the system is nilpotent of order max(weights)."""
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
        fields.append(comps)
    state = names + (["s", "h"] if stratified else [])
    pad = (["0", "0"] if stratified else [])
    lines = [f"name: random", f"state: [{', '.join(state)}]", f"order: {max(weights)}"]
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
def test_random_nilpotent_systems_one_pass_exact(tmp_path_factory, shape, coeffs, stratified, goal):
    weights, m = shape
    text, state = random_system_text(weights, m, coeffs, stratified)
    folder = tmp_path_factory.mktemp("nil")
    (folder / "robot.yaml").write_text(text)
    robot = build_robot(parse_spec(text, str(folder / "robot.yaml")))
    target = dict(zip(state[: len(weights)], goal))
    if stratified:
        target["s"] = goal[-1]
    try:
        result = plan(robot, goal=target, iterations=1, tol=1e-14)
    except PlanningError:
        assume(False)  # this draw is not controllable along the path
    write_outputs(result, folder / "out", plots=False)
    _, err, _ = replayed_error(folder / "out", folder / "robot.yaml")
    assert err < 1e-10, text
