"""Leg templates (spec.templates): lazily built strata, explicit allowed sets, and `stratplan expand`.

Every plan is replayed independently."""
import subprocess
import sys
from pathlib import Path

from stratplan import load_robot, plan, write_outputs
from stratplan.model import build_robot
from stratplan.spec import load_spec, parse_spec
from stratplan.spec.expand import expand_spec

from conftest import assert_replays

ROOT = Path(__file__).resolve().parents[1]


ROBOTS = ROOT / "robots"


def test_expand_loads_and_plans_like_the_template(tmp_path):
    spec = load_spec(ROBOTS / "quadruped.yaml")
    text = expand_spec(spec)
    explicit = tmp_path / "quadruped_explicit.yaml"
    explicit.write_text(text)
    a = build_robot(spec)
    b = load_robot(explicit)
    assert [s.name for s in b.strata] == ["down_all", "up_LF", "up_RF", "up_LH", "up_RH"]
    assert b.inputs == a.inputs and b.state == a.state
    ra, rb = plan(a, "turn"), plan(b, "turn")
    assert assert_replays(ra, ROBOTS / "quadruped.yaml", task="turn") < 1e-6
    assert assert_replays(rb, explicit, task="turn") < 1e-6
    write_outputs(ra, tmp_path / "a", plots=False)
    write_outputs(rb, tmp_path / "b", plots=False)
    assert (tmp_path / "a" / "controls.csv").read_bytes() == (tmp_path / "b" / "controls.csv").read_bytes()
    p = subprocess.run([sys.executable, "-m", "stratplan.cli.main", "expand", ROBOTS / "quadruped.yaml"],
                       capture_output=True, text=True)
    assert p.returncode == 0 and p.stdout == text


def test_templates_build_strata_lazily():
    robot = load_robot(ROBOTS / "octopod.yaml")
    assert robot.stratum_count() == 1 + 8 + 28 and len(robot._built) == 0
    result = plan(robot, "forward")
    assert result.converged and len(robot._built) == 9  # never the 28 with two legs lifted
    assert assert_replays(result, ROBOTS / "octopod.yaml", task="forward") < 1e-6
    assert set(result.strata) == {"down_all"} | {f"up_{g}" for g in ["L1", "L2", "L3", "L4", "R1", "R2", "R3", "R4"]}


def test_explicit_allowed_sets_template():
    text = (ROBOTS / "quadruped.yaml").read_text().replace(
        "allowed: {min_down: 3}", "allowed: [[RF, LH, RH], [LF, LH, RH], [LF, RF, RH], [LF, RF, LH], [LF, RH]]")
    robot = build_robot(parse_spec(text, "q.yaml"))
    assert robot.stratum_count() == 6 and "up_RF_LH" in [s.name for s in robot.strata]


def test_expand_keeps_limits_timing_drawing_and_task_keys():
    text = """name: two
state: [x, y]
parameters: {w: 0.5}
limits: {x: [-2, w]}
input_limits: {swing_A: 0.25, lift_B: 1}
move_duration: 0.5
legs:
  names: [A, B]
  coordinates: [phi, h]
  contact: h
  inputs:
    swing:
      stance: {x: 1, phi: 1}
      air: {phi: 1}
    lift:
      air: {h: 1}
  allowed: {min_down: 1}
drawing: {foot: [x + phi, y]}
tasks:
  go: {goal: {x: 0.1}, profile: smooth, tol: 1e-8}
"""
    spec = parse_spec(text, "two.yaml")
    again = parse_spec(expand_spec(spec), "two_explicit.yaml")
    assert again.limits == spec.limits and again.input_limits == spec.input_limits
    assert again.move_duration == 0.5 and again.drawing == spec.drawing
    assert again.tasks["go"].profile == "smooth" and again.tasks["go"].tol == spec.tasks["go"].tol


def test_expand_writes_parameters_as_the_file_can_read_them_back():
    """(stop 25) expand wrote every parameter as a float: ``half: L/2`` became 3.14159..., so the
    expanded file no longer followed ``--param L=...``, and ``1/3`` and ``2*pi`` were rounded (a
    different symbolic model). Now a rule is written as its expression, an exact decimal as a number
    and any other value as its exact text."""
    text = """name: p
parameters: {L: 2*pi, r: 1/3, half: L/2, f: 0.1, n: 3}
state: [x, y]
inputs: [u1, u2]
strata:
  - {name: s, contacts: [], fields: {u1: {x: half}, u2: {y: r*x + f*n}}}
"""
    spec = parse_spec(text, "p.yaml")
    again = parse_spec(expand_spec(spec), "p_explicit.yaml")
    assert again.parameters == spec.parameters and again.parameter_rules == spec.parameter_rules
    assert "f: 0.1" in expand_spec(spec) and "n: 3" in expand_spec(spec)
    assert build_robot(again, {"L": 4}).parameters["half"] == 2
