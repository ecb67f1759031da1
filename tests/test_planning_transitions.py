"""Beyond the paper's assumptions: coupled strata and the switching schemes, start and goal on
different strata, clearance (planning.transitions). Every plan is replayed independently."""
import csv
import io
from pathlib import Path

import numpy as np
import pytest
from stratplan import load_robot, plan, write_outputs

from conftest import assert_moves_start_touching, assert_replays, replayed_error, request_of, requested
from independent_replay import replay_controls

ROOT = Path(__file__).resolve().parents[1]


ROBOTS = ROOT / "robots"


def run_and_check(tmp_path, robot_path, **kw):
    robot = load_robot(robot_path)
    result = plan(robot, **kw)
    write_outputs(result, tmp_path, plots=False)
    final, err, summary = replayed_error(tmp_path, robot_path, **request_of(kw))
    np.testing.assert_allclose(final, result.final, atol=1e-9)  # the replay ends where the planner says
    assert abs(err - result.error) <= 1e-9
    assert_moves_start_touching(tmp_path, robot_path, **request_of(kw))
    return result, err, summary


def test_coupled_robot_default_is_exact_and_one_pass_exact(tmp_path):
    result, err, summary = run_and_check(tmp_path, ROBOTS / "coupled_walker.yaml", task="reach", iterations=1, fixed_segments=True)
    assert summary["switching"] == "exact" and err < 1e-13
    strata_used = {m.stratum for m in result.moves}
    assert strata_used == {"S12", "S1", "S2"}


def test_switching_schemes_compared_on_the_coupled_robot(tmp_path):
    robot = load_robot(ROBOTS / "coupled_walker.yaml")
    walker = ROBOTS / "coupled_walker.yaml"
    blocks = assert_replays(plan(robot, "reach", switching="blocks", iterations=1, fixed_segments=True), walker,
                            task="reach")
    rapid = [assert_replays(plan(robot, "reach", switching=f"rapid:{k}", iterations=1, fixed_segments=True), walker,
                            task="reach") for k in (2, 4)]
    assert blocks == pytest.approx(0.25, rel=1e-6)  # the coupling [S12.u1, S1.u2] = d/dz, not cancelled
    assert rapid[0] == pytest.approx(blocks / 2, rel=1e-6) and rapid[1] == pytest.approx(blocks / 4, rel=1e-6)
    for sw in ("blocks", "rapid:3", "exact"):
        _, err, _ = run_and_check(tmp_path / sw.replace(":", "_"), ROBOTS / "coupled_walker.yaml", task="reach",
                                  switching=sw)
        assert err < 1e-6


def test_decoupled_hexapod_keeps_the_block_structure(tmp_path):
    _, err, summary = run_and_check(tmp_path, ROBOTS / "hexapod.yaml", goal={"x": 1, "y": 1}, iterations=1, fixed_segments=True,
                                    clearance=0)
    assert summary["switching"] == "blocks"
    strata = [r["stratum"] for r in csv.DictReader(io.StringIO((tmp_path / "controls.csv").read_text()))]
    assert strata == ["S12"] * 5 + ["S1", "S2"]  # one block per stratum, as in the paper
    assert err == pytest.approx(2.75e-2, rel=0.03)


def test_start_with_a_lifted_foot_reaches_the_bottom_goal(tmp_path):
    result, err, summary = run_and_check(tmp_path, ROBOTS / "hexapod.yaml", start={"h2": 0.2},
                                         goal={"x": 1, "y": 1, "h2": 0})
    assert result.converged and err < 1e-6
    first = next(csv.DictReader(io.StringIO((tmp_path / "controls.csv").read_text())))
    assert first["stratum"] == "S1" and float(first["u4"]) == pytest.approx(-0.2)  # lower foot B first


def test_goal_on_a_higher_stratum(tmp_path):
    result, err, summary = run_and_check(tmp_path, ROBOTS / "biped.yaml", start={"h1": 0.1},
                                         goal={"x": 0.5, "h2": 0.05, "h1": 0})
    assert err < 1e-6 and result.final[6] == pytest.approx(0.05) and summary["bottom_stratum"] == "S12"


def test_clearance_lifts_feet_without_changing_the_body(tmp_path):
    robot = load_robot(ROBOTS / "hexapod.yaml")
    lifted = plan(robot, goal={"x": 1, "y": 1}, iterations=1, fixed_segments=True, clearance=0.08)
    flat = plan(robot, goal={"x": 1, "y": 1}, iterations=1, fixed_segments=True, clearance=0)
    hexapod = ROBOTS / "hexapod.yaml"
    asked = {"goal": {"x": 1, "y": 1}}
    assert assert_replays(lifted, hexapod, **asked) == pytest.approx(assert_replays(flat, hexapod, **asked))
    np.testing.assert_allclose(lifted.final, flat.final, atol=1e-12)
    write_outputs(lifted, tmp_path, plots=False)
    # the foot's height along the independent replay, 8 samples per move
    controls = (tmp_path / "controls.csv").read_text()
    strata = [r["stratum"] for r in csv.DictReader(io.StringIO(controls))]
    dense = []
    final, _ = replay_controls(controls, hexapod.read_text(), requested(hexapod, **asked)[0], samples=8, dense=dense)
    h2 = np.array(dense)[:, 6].reshape(len(strata), 9)
    h2_on_s1 = h2[[s == "S1" for s in strata]]
    assert h2_on_s1.max() == pytest.approx(0.08) and abs(final[6]) < 1e-12
    assert_moves_start_touching(tmp_path, ROBOTS / "hexapod.yaml", **asked)


def test_coupled_strata_fall_back_to_rapid_switching_above_the_exact_limit(monkeypatch):
    """Exact switching while the merged free algebra has at most MAX_EXACT_DIM elements, else
    rapid:4 with a note (the octopod's 80 merged fields would need 3240)."""
    import stratplan.planning.selection as selection

    walker = ROBOTS / "coupled_walker.yaml"
    assert plan(load_robot(walker), "reach").switching == "exact"
    monkeypatch.setattr(selection, "MAX_EXACT_DIM", 2)
    result = plan(load_robot(walker), "reach")
    assert result.switching == "rapid:4" and any("rapid:4 is used" in n for n in result.notes)
    assert assert_replays(result, walker, task="reach") < 1e-6


def test_a_lift_field_that_does_not_move_its_contact_at_the_swing_start(tmp_path):
    """Found by the fuzz: lift2 = {h2: tan(theta)} is 0 at theta = 0, and the clearance amplitude
    clearance / rate divided by zero (an internal error). Now that swing goes without clearance, a
    note says why, and the plan still replays to its goal."""
    text = (ROOT / "robots" / "biped.yaml").read_text().replace("lift2: {h2: 1}", "lift2: {h2: tan(theta)}", 1)
    assert "tan(theta)" in text
    path = tmp_path / "biped_tan.yaml"
    path.write_text(text)
    robot = load_robot(path, cache=False)
    result = plan(robot, goal={"x": 0.2}, iterations=2)
    assert result.converged
    assert any("no clearance for F2 on S1" in n and "does not move it" in n for n in result.notes)
    out = tmp_path / "o"
    write_outputs(result, out, plots=False)
    _, err, _ = replayed_error(out, path, goal={"x": 0.2})
    assert err < result.problem.tol


def test_a_hexapod_in_other_units_lifts_its_feet_the_same(tmp_path):
    """(stop 26) The hexapod with every field times k = 1e-20 (inputs in other units): the lift
    fields' rate (1e-20 h per unit of input) was below an absolute 1e-9, so clearance was skipped
    ("no clearance for A on S2: its lift field u3 does not move it") and the plan had 56 moves
    instead of 88. Judged against the rate's typical size, the plan is the same, inputs / k."""
    import re

    src = (ROBOTS / "hexapod.yaml").read_text().replace("parameters: {l: 0.5}", "parameters: {l: 0.5, k: 1e-20}")
    src = re.sub(r"(      u\d: )\[(.*)\]", lambda m: m.group(1) + "[" + ", ".join(
        c if c.strip() == "0" else f"k*({c.strip()})" for c in m.group(2).split(",")) + "]", src)
    src = re.sub(r"(      u\d: )\{(.*)\}", lambda m: m.group(1) + "{" + ", ".join(
        f"{a}: k*({b.strip()})" for a, b in (i.split(":", 1) for i in m.group(2).split(", "))) + "}", src)
    (tmp_path / "hexapod.yaml").write_text(src)
    scaled = plan(load_robot(tmp_path / "hexapod.yaml"), task="straight")
    ref = plan(load_robot(ROBOTS / "hexapod.yaml"), task="straight")
    assert scaled.notes == []
    assert [(m.stratum, m.input) for m in scaled.moves] == [(m.stratum, m.input) for m in ref.moves]
    assert np.allclose([m.amplitude * 1e-20 for m in scaled.moves], [m.amplitude for m in ref.moves], atol=1e-13)
    assert assert_replays(scaled, tmp_path / "hexapod.yaml", task="straight") <= scaled.problem.tol


def test_the_clearance_fits_under_a_limit_on_the_lifted_coordinate(tmp_path):
    """Found at stop 27: `--limit h1=0:0.04` on the hexapod, whose default clearance lifts h1 to 0.05,
    ended 'no step helps ... h1 reaches 0.05 (bound 0.04); widen it'. The default clearance is now
    lowered to half the limit (with a note), and a clearance given above it is an input error."""
    from stratplan.errors import UsageError

    path = ROBOTS / "hexapod.yaml"
    robot = load_robot(path)
    goal = {"x": 1, "y": 1}
    result = plan(robot, goal=goal, tol=1e-9, limits={"h1": (0.0, 0.04)})
    assert result.converged and result.clearance == pytest.approx(0.02)
    assert any("clearance lowered from the default 0.05 to 0.02" in n for n in result.notes)
    write_outputs(result, tmp_path, plots=False)
    states = []
    final, _ = replay_controls((tmp_path / "controls.csv").read_text(), path.read_text(), requested(path, goal=goal)[0],
                               samples=16, dense=states)
    assert np.linalg.norm(final - requested(path, goal=goal)[1]) < 1e-9
    h1 = np.array(states)[:, 5]
    assert h1.max() == pytest.approx(0.02, abs=1e-9) and h1.min() >= -1e-9  # lifted, and not past the limit
    with pytest.raises(UsageError, match="--clearance 0.05 lifts contact A above its limit h1 <= 0.04"):
        plan(robot, goal=goal, limits={"h1": (0.0, 0.04)}, clearance=0.05)
