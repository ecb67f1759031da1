"""The stratified extended system (planning.extended): which fields are merged, and which are not; the
graded fictitious inputs."""
from pathlib import Path

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from stratplan import load_robot, plan
from stratplan.model import build_robot
from stratplan.planning.selection import extended_system
from stratplan.spec import parse_spec

TWO_FEET = """name: feet
state: [x, y, z, h]
contacts: {A: h}
strata:
  - name: down
    contacts: [A]
    fields:
      u1: [1, 0, 0, 0]
      u2: [0, 1, x, 0]
  - name: up
    fields:
      u1: [1, NEAR, 0, 0]
      u3: [0, 0, 0, 1]
"""


def columns(text):
    robot = build_robot(parse_spec(text, "feet.yaml"))
    strata = robot.strata_around(robot.stratum("down"))
    return [c.label for c in extended_system(robot, strata, {s.name: 2 for s in strata}).columns]


def test_equal_fields_merge_into_the_stratum_with_more_contacts():
    labels = columns(TWO_FEET.replace("NEAR", "0"))
    assert "down:u1" in labels and "up:u1" not in labels  # the same field: owned by the lower stratum


def test_fields_that_differ_slightly_stay_apart():
    for near in ("0.01", "0.001*x", "1e-6"):
        labels = columns(TWO_FEET.replace("NEAR", near))
        assert "down:u1" in labels and "up:u1" in labels, near


def test_a_stratum_whose_fields_are_all_zero_has_no_column():
    """(stop 33) A stratum with only zero fields (feet planted, nothing moves) gave an extended system
    with no column, whose construction raised numpy's zero-size ValueError; it now spans nothing, so
    the strata around it are chosen (the plan: test_cli_attacks.test_strata_whose_fields_are_all_zero)."""
    from stratplan.planning.paths import StraightPath

    text = TWO_FEET.replace("u1: [1, 0, 0, 0]\n      u2: [0, 1, x, 0]", "u0: [0, 0, 0, 0]").replace("NEAR", "0")
    robot = build_robot(parse_spec(text, "feet.yaml"))
    ext = extended_system(robot, [robot.stratum("down")], {"down": 2})
    assert ext.columns == [] and ext.max_degree == 0
    assert ext.rank_failure(StraightPath([0.0] * 4, [1.0, 0, 0, 0])) is not None


def test_a_rank_lost_to_the_size_of_the_fields_is_called_so():
    """Started at phi = 1.57 the trailer's brackets reach 1e13 and its steering field (length 1)
    counts as zero beside them: the message said 'missing directions: phi', the steering field's own
    direction. It now says the rank is lost to scale, which fields drowned, and where to go instead."""
    from stratplan.errors import StratplanError

    robot = load_robot(Path(__file__).resolve().parent / "robots" / "car_trailer_plain.yaml")
    with pytest.raises(StratplanError) as err:
        plan(robot, start={"phi": 1.57}, goal={"y": 0.3})
    text = str(err.value)
    assert "loses rank numerically" in text and "smooth:steer count as zero beside" in text, text
    assert "missing directions: phi" not in text and "farther from the pole" in text


def test_a_rank_lost_to_the_states_units_is_called_so():
    """Found at stop 27: the hexapod with l = 1e30 (its brackets move y 2e30 times as fast as x) was
    refused with 'missing directions: x; phi1; ...', then 'check-controllability at that state:
    controllable there. Choose another path': a contradiction, and a hint that cannot help. Each
    row scaled to 1 spans, so the rank is lost to the state's units, and the message says so."""
    from stratplan.errors import StratplanError

    robot = load_robot(Path(__file__).resolve().parents[1] / "robots" / "hexapod.yaml", params={"l": 1e30})
    with pytest.raises(StratplanError) as err:
        plan(robot, "straight")
    text = str(err.value)
    assert "loses rank numerically" in text and "the state's units" in text and "as fast as x, phi1" in text, text
    assert "missing directions" not in text and "Choose another path" not in text
    assert "controllable there" in text and "rank is lost in floating point" in text
    sane = load_robot(Path(__file__).resolve().parents[1] / "robots" / "hexapod.yaml")
    strata = sane.strata_around(sane.stratum("S12"))
    ext = extended_system(sane, strata, {s.name: 2 for s in strata})
    assert ext.scale_loss(ext.matrix([0.0] * 7)) is None


def _graded_problem(data):
    """A random extended matrix (n rows; columns of degrees 1, 2, 3, the deeper ones with parts along
    the shallower ones' span) of full row rank, and a target (in the span of the degree-1 and 2
    fields for some draws)."""
    import numpy as np

    n = data.draw(st.integers(3, 6))
    counts = [data.draw(st.integers(1, n - 1)), data.draw(st.integers(1, 3)), data.draw(st.integers(1, 4))]
    rng = np.random.default_rng(data.draw(st.integers(0, 2 ** 31)))
    E = rng.normal(size=(n, sum(counts)))
    degrees = np.repeat([1, 2, 3], counts)
    assume(np.linalg.matrix_rank(E) == n)
    xdot = rng.normal(size=n)
    if data.draw(st.booleans()):
        xdot = E[:, degrees <= 2] @ rng.normal(size=int((degrees <= 2).sum()))
    return E, xdot, degrees


@settings(max_examples=80, deadline=None)
@given(st.data())
def test_graded_inputs_solve_eq4_and_keep_the_deepest_degree_smallest(data):
    """(stop 30) extended.graded_inputs: E v = xdot to round-off, no input on a degree deeper than
    the lowest whose fields hold xdot, and otherwise the minimum norm itself."""
    import numpy as np
    from stratplan.planning.extended import graded_inputs

    E, xdot, degrees = _graded_problem(data)
    minimum = np.linalg.pinv(E) @ xdot
    S = np.linalg.svd(E, compute_uv=False)
    v = graded_inputs(E[None], xdot[None], degrees, minimum[None], S[:1])[0]
    assert np.abs(E @ v - xdot).max() <= 1e-9 * (1 + np.abs(xdot).max())
    def held(d):  # xdot in the span of the fields of degree <= d
        A = E[:, degrees <= d]
        return np.abs(A @ np.linalg.lstsq(A, xdot, rcond=None)[0] - xdot).max() <= 1e-9 * (1 + np.abs(xdot).max())

    holds = [d for d in (1, 2) if held(d)]
    tiny = 1e-11 * (1 + np.abs(v).max())  # the minimum norm's bits where the two agree to round-off
    if holds:
        assert np.abs(v[degrees > holds[0]]).max(initial=0.0) <= tiny
        assert np.allclose(v[degrees <= holds[0]], np.linalg.pinv(E[:, degrees <= holds[0]]) @ xdot)
    else:
        assert np.array_equal(v, minimum)
    # a target along the degree-1 fields alone is driven by them alone
    along = E[:, degrees == 1] @ np.ones(int((degrees == 1).sum()))
    w = graded_inputs(E[None], along[None], degrees, (np.linalg.pinv(E) @ along)[None], S[:1])[0]
    assert np.abs(w[degrees > 1]).max(initial=0.0) <= 1e-11 * (1 + np.abs(w).max())
    assert np.abs(E @ w - along).max() <= 1e-9 * (1 + np.abs(along).max())


def test_graded_inputs_give_a_direction_to_the_lowest_degree_that_has_it():
    """A degree-3 field along a degree-2 one: the minimum norm splits z between them (0.1 and 0.2),
    the graded inputs give it all to degree 2. Where only the deepest degree holds xdot: the minimum
    norm, its bits kept."""
    import numpy as np
    from stratplan.planning.extended import graded_inputs

    xdot = np.array([0.3, -0.2, 0.5])
    E = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0, 2.0]])
    minimum = np.linalg.pinv(E) @ xdot
    assert np.allclose(minimum, [0.3, -0.2, 0.1, 0.2])
    v = graded_inputs(E[None], xdot[None], np.array([1, 1, 2, 3]), minimum[None], np.array([2.3]))[0]
    assert np.allclose(v, [0.3, -0.2, 0.5, 0.0], atol=1e-15)
    v = graded_inputs(E[None], xdot[None], np.array([1, 2, 3, 3]), minimum[None], np.array([2.3]))[0]
    assert np.array_equal(v, minimum)


@pytest.mark.parametrize("task,before", [("forward", None), ("reverse", 43395)])
def test_the_two_trailer_car_drives_straight_by_one_move(tmp_path, task, before):
    """(stop 30) The car with two trailers at order 5 (tests/robots/car_two_trailers.yaml): at the start
    every degree-5 bracket has an x component, and the minimum-norm fictitious inputs drove it a
    third of the way by the drive and the rest by two degree-5 brackets, a pass's error shrinking
    like its step to the power 1.2: `forward` ended 'at this pace' (exit 1), `reverse` took 43,395
    moves. Graded inputs give the bracket directions only what the drive cannot do: one move."""
    import numpy as np
    from stratplan import write_outputs
    from test_planning_refinement import dense_replay, requested

    path = Path(__file__).resolve().parent / "robots" / "car_two_trailers.yaml"
    result = plan(load_robot(path), task=task, tol=1e-9)
    assert result.converged and len(result.moves) == 1
    write_outputs(result, tmp_path, plots=False)
    final, _ = dense_replay(tmp_path, path, task=task)
    assert np.linalg.norm(final - requested(path, task=task)[1]) < 1e-12

