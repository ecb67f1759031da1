"""Controllability (Eq. 9), decoupling, and the load-time contact check."""
import pytest
from stratplan import SpecError, check_controllability, check_decoupling, load_robot
from stratplan.model import build_robot
from stratplan.spec import parse_spec


def hexapod_variant(robots_dir, old, new):
    text = (robots_dir / "hexapod.yaml").read_text()
    assert old in text
    return build_robot(parse_spec(text.replace(old, new, 1), "variant.yaml"))


def test_hexapod_is_controllable(robots_dir):
    rep = check_controllability(load_robot(robots_dir / "hexapod.yaml"))
    assert rep.controllable and rep.rank == 7 and rep.missing == []
    ranks = {s.stratum: s.rank for s in rep.strata}
    assert ranks == {"S12": 4, "S1": 3, "S2": 3}  # ERRATA: the closure on S12 has rank 4, not 3


def test_hexapod_with_zero_lever_arm_is_not_controllable(robots_dir):
    rep = check_controllability(load_robot(robots_dir / "hexapod.yaml", {"l": 0}))
    assert not rep.controllable
    assert rep.rank == 5 and sorted(rep.missing) == ["theta", "y"]


def test_controllability_elsewhere_and_single_stratum(robots_dir):
    rep = check_controllability(load_robot(robots_dir / "unicycle.yaml"), at={"theta": 0.4})
    assert rep.controllable and [s.rank for s in rep.strata] == [3]
    # with foot A lifted only the strata without A are defined there
    rep = check_controllability(load_robot(robots_dir / "hexapod.yaml"), at={"h1": 0.2})
    assert [s.stratum for s in rep.strata] == ["S2"] and not rep.controllable


def test_hexapod_is_decoupled_after_the_merge(robots_dir):
    rep = check_decoupling(load_robot(robots_dir / "hexapod.yaml"))
    assert rep.decoupled
    assert rep.owners[("S1", "u1")] == ("S12", "u1") and rep.owners[("S2", "u2")] == ("S12", "u2")


def test_swing_field_depending_on_theta_is_not_decoupled(robots_dir):
    robot = hexapod_variant(robots_dir, "u2: {phi2: 1}", "u2: {phi2: cos(theta)}")
    rep = check_decoupling(robot)
    assert not rep.decoupled
    pairs = {(a, ia, b, ib) for a, ia, b, ib, _ in rep.couplings}
    assert ("S12", "u1", "S1", "u2") in pairs


def test_field_that_lifts_a_planted_foot_is_a_spec_error(robots_dir):
    with pytest.raises(SpecError) as exc:
        hexapod_variant(robots_dir, "u4: {h2: 1}", "u4: {h1: 1}")
    msg = str(exc.value)
    assert "variant.yaml:" in msg and "'u4'" in msg and "'S1'" in msg and "'A'" in msg


def test_the_missing_directions_of_many_vectors_need_no_square_matrix_of_them():
    """check-controllability of a 16-leg template gathered 76,104 bracket directions in R^35, and
    the missing directions came from a full SVD whose U was 76,104 x 76,104 (43 GB: MemoryError, an
    internal error). The complement now comes from the n x n factor R of a QR."""
    import numpy as np

    from stratplan.analysis import complement, rank

    rng = np.random.default_rng(3)
    basis = np.linalg.qr(rng.normal(size=(6, 6)))[0]
    vectors = rng.normal(size=(200_000, 4)) @ basis[:, :4].T  # spanning 4 of 6 directions
    missing = complement(vectors, 6)
    assert missing.shape == (2, 6) and rank(vectors, 6) == 4
    np.testing.assert_allclose(missing @ basis[:, :4], 0, atol=1e-9)
    assert np.linalg.matrix_rank(missing) == 2  # (in echelon form, for describing them)
    assert complement(vectors[:3], 6).shape == (3, 6)  # fewer vectors than the dimension: as before


@pytest.mark.parametrize("phi", [1.5, 1.57, 1.5707])
def test_a_unit_field_beside_huge_brackets_is_not_called_zero(phi):
    """The car with a trailer steered near pi/2: the steering field (length 1) was called zero next to
    brackets of length sec(phi)^8 ~ 1e25, and the check said 'NOT controllable: missing directions:
    phi', the very direction the steering field gives. Zero is now judged within a bracket degree."""
    spec = parse_spec("""
name: car_trailer
parameters: {L: 1, d: 1}
state: [x, y, theta, phi, theta1]
strata:
  - name: smooth
    fields:
      drive: [cos(theta), sin(theta), tan(phi)/L, 0, sin(theta - theta1)/d]
      steer: [0, 0, 0, 1, 0]
""", "car_trailer.yaml")
    rep = check_controllability(build_robot(spec, {}, cache=False), at={"phi": phi})
    assert rep.controllable and rep.rank == 5 and rep.margin > 0


def test_a_field_that_vanishes_only_by_rounding_is_still_zero():
    """The other side of the rule: at z = pi/2, cos(z) is 6e-17, not 0; a field that is zero there
    but for rounding must not add a direction beside one of length 1."""
    import math

    spec = parse_spec("""
name: vanishing
state: [x, y, z]
strata:
  - name: smooth
    fields:
      a: [1, 0, 0]
      b: [0, cos(z), 0]
""", "vanishing.yaml")
    robot = build_robot(spec, {}, cache=False)
    assert check_controllability(robot, at={"z": 0.0}).rank == 2
    assert check_controllability(robot, at={"z": math.pi / 2}).rank == 1


def test_a_point_where_the_brackets_vanish_longer_than_around_it_is_looked_at_deeper(tmp_path, capsys):
    """(stop 23) b = d/dy + x^3 d/dz: [a, b] and [a, [a, b]] vanish at x = 0 and not around it, and
    [a, [a, [a, b]]] = 6 d/dz. The closure stopped at degree 3 as 'complete' (nothing new at 0 nor at
    random points, which had full rank since degree 2), a false 'NOT controllable'. A point of lower
    rank than around it is now looked at deeper; cut by the depth, the CLI says to look deeper."""
    spec = parse_spec("name: cubic\nstate: [x, y, z]\nstrata:\n  - name: s\n    fields:\n"
                      "      a: [1, 0, 0]\n      b: [0, 1, x**3]\n", "cubic.yaml")
    robot = build_robot(spec, {}, cache=False)
    rep = check_controllability(robot, depth=4)
    assert rep.controllable and rep.strata[0].degree == 4 and rep.strata[0].complete
    cut = check_controllability(robot)  # the default depth is the dimension, 3
    assert not cut.controllable and cut.missing == ["z"] and not cut.strata[0].complete
    path = tmp_path / "cubic.yaml"
    path.write_text("name: cubic\nstate: [x, y, z]\nstrata:\n  - name: s\n    fields:\n"
                    "      a: [1, 0, 0]\n      b: [0, 1, x**3]\n")
    from stratplan.cli.main import main

    with pytest.raises(SystemExit) as exc:
        main(["check-controllability", str(path)])
    assert exc.value.code == 1
    assert capsys.readouterr().out.splitlines()[-1] == ("NOT controllable: missing directions: z (a closure was cut at depth 3: "
                                            "deeper brackets may add them; try --depth 6)")


def test_a_second_check_compiles_no_bracket_again(robots_dir, monkeypatch):
    """(stop 26) A failed plan's diagnosis checks controllability at up to four states; each check
    compiled every bracket of every stratum again (489 lambdify calls, most of a minute, for a
    broken octopod). The compiled brackets are kept per robot."""
    import stratplan.analysis as analysis

    robot = load_robot(robots_dir / "hexapod.yaml")
    first = check_controllability(robot)
    calls = []
    real = analysis.compile_vector
    monkeypatch.setattr(analysis, "compile_vector", lambda *a, **k: calls.append(1) or real(*a, **k))
    again = check_controllability(robot, at={"x": 0.3, "theta": 0.2})
    assert calls == [] and again.rank == first.rank == robot.n


def test_a_check_stops_at_its_deadline(robots_dir):
    """(stop 26) The failed plan's diagnosis runs check-controllability within the plan's time
    limit: a check past its deadline raises TimeoutError between bracket degrees (the planner then
    names the check to run), and one with time left gives the usual report."""
    import time

    robot = load_robot(robots_dir / "octopod.yaml")
    with pytest.raises(TimeoutError):
        check_controllability(robot, deadline=time.perf_counter() - 1.0)
    assert check_controllability(robot, deadline=time.perf_counter() + 600).controllable
