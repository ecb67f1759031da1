"""What an attack on the command found (issue 15), each as a test that fails if it comes back:
crashes that must be input errors, hangs, wrong verdicts, long messages, outputs that mix two runs,
and batches that do not resume. Plans that are written are replayed independently."""
import csv
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path

import pytest

from conftest import assert_replays, replayed_error
from stratplan.cli.main import main

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ROOT / "robots"
UNICYCLE = (ROBOTS / "unicycle.yaml").read_text()


def cli(capsys, *args):
    started = time.process_time()  # CPU time: a busy machine (a parallel run) does not make a case fail
    with warnings.catch_warnings(record=True) as caught, pytest.raises(SystemExit) as exc:
        warnings.simplefilter("always")
        main([str(a) for a in args])
    out, err = capsys.readouterr()
    # what a user's terminal shows: pytest records warnings instead (numpy's RuntimeWarning once leaked)
    err += "".join(f"{w.category.__name__}: {w.message}\n" for w in caught if issubclass(w.category, RuntimeWarning))
    assert time.process_time() - started < 60, args  # every case ends within a minute of work
    return exc.value.code, out, err


def one_line_error(code, err, *needles):
    assert code == 2, err
    assert err.startswith("stratplan: error: ") and len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err and "DLASCL" not in err and len(err) < 600, err
    for needle in needles:
        assert needle in err, (needle, err)


def robot(tmp_path, text, name="robot.yaml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def unicycle_with(tmp_path, drive):
    return robot(tmp_path, UNICYCLE.replace("drive: [cos(theta), sin(theta), 0]", f"drive: {drive}"))


# ---- crashes that are input errors ----------------------------------------------------------------
@pytest.mark.parametrize("component", ["x**sqrt(-1)", "((999999999999999**64)**64)**2", "1e308*10", "sqrt(-1)",
                                       "1 + asin(2)", "log(0)"])
def test_values_the_numerics_cannot_take_are_refused_with_their_line(tmp_path, capsys, component):
    path = unicycle_with(tmp_path, f'[cos(theta), "{component}", 0]')
    code, _, err = cli(capsys, "check-controllability", path)
    one_line_error(code, err, "robot.yaml:")
    assert ":" in err.split("robot.yaml", 1)[1][:3]  # a line number


def test_a_parameter_that_makes_a_field_undefined(tmp_path, capsys):
    path = robot(tmp_path, """\
        name: zz
        parameters: {l: 0}
        state: [x, y, z]
        strata:
          - name: s
            fields:
              a: [1, 0, 1/l]
              b: [0, 1, x]
        """)
    code, _, err = cli(capsys, "check-controllability", path)
    one_line_error(code, err, "robot.yaml:", "1/l", "l = 0")
    code, _, err = cli(capsys, "check-controllability", ROBOTS / "hexapod.yaml", "--param", "l=1e308")
    one_line_error(code, err, "larger than 1e300")


@pytest.mark.parametrize("args, needle", [
    (["--order", "²"], "--order"), (["--tol", "inf"], "--tol"), (["--tol", "nan"], "--tol"),
    (["--clearance", "nan"], "--clearance"), (["--clearance", "inf"], "--clearance"),
    (["--segments", "99999999999999999999"], "--segments"), (["--switching", "rapid:99999999999"], "--switching"),
    (["--time-limit", "inf"], "--time-limit"), (["--max-moves", "0"], "--max-moves"), (["--tube", "nan"], "--tube"),
    (["--limit", "theta=1:nan"], "--limit"), (["--start", "x=1e308*10"], "larger than 1e300"),
    # 1e-300 s made the inputs ~1e300 and |u|^2 an OverflowError (an internal error), not a refusal
    (["--move-duration", "1e-300"], "from 1e-06 to 1e+06 seconds"), (["--move-duration", "1e-7"], "--move-duration"),
])
def test_hostile_command_line_values(tmp_path, capsys, args, needle):
    code, _, err = cli(capsys, "plan", ROBOTS / "unicycle.yaml", "--goal", "y=1", "--out", tmp_path / "o", *args)
    one_line_error(code, err, needle)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("where, args, needle", [
    ("goal", ["--goal", "y=1e200"], "--goal y = 1e+200 is larger than 1e+10"),
    ("start", ["--start", "x=-2e10", "--goal", "y=1"], "--start x = -2e+10"),
    ("task", ["--task", "far"], "task 'far': goal x = 1e+200"),
    ("task tol", ["--task", "fine"], "the tol 1e-16 of task 'fine' is finer than float64 resolves at coordinates of 1"),
])
def test_coordinates_beyond_what_float64_plans_are_refused(tmp_path, capsys, where, args, needle):
    """A goal y = 1e200 planned: it said converged with numpy's overflow warnings (squares of the
    state overflow), and wrote Infinity into summary.json. Starts and goals are now at most 1e10 in
    size, as a path is; the file's own task is named."""
    path = robot(tmp_path, UNICYCLE.replace("tasks:", "tasks:\n  far: {goal: {x: 1e200}}\n  fine: {goal: {y: 1}, tol: 1e-16}", 1))
    code, _, err = cli(capsys, "plan", path, *args, "--out", tmp_path / "o")
    one_line_error(code, err, "robot.yaml", needle, "larger units")
    assert not (tmp_path / "o").exists()
    # at 1e10 float64 steps by 2e-6: the default tol 1e-6 was "met" by the planner's replay and missed
    # (3.8e-6) by the independent one; such a tol is refused, and a tol float64 resolves there is met
    code, _, err = cli(capsys, "plan", path, "--goal", "x=1e10", "--out", tmp_path / "o")
    one_line_error(code, err, "the default tol 1e-06 is finer than float64 resolves", "at least 2.2e-05")
    code, _, err = cli(capsys, "plan", path, "--goal", "x=1e10", "--tol", "1e-4", "--out", tmp_path / "o", "--no-plots")
    assert code == 0 and not err, err
    _, error, summary = replayed_error(tmp_path / "o", path, goal={"x": 1e10})
    assert summary["converged"] and error <= summary["tol"], error


@pytest.mark.parametrize("path, needle", [
    ("x=t,y=t**0.5", "not defined (its velocity) (infinite, or a pole) near t=0;"),  # was "for some t in [0, 1]"
    ("x=t,y=1/(t-0.5)", "near t=0.5"),
    ("x=t,y=log(t)", "path y at t=0 is undefined or not real"),  # was "is not a number: zoo" (sympy's word)
])
def test_a_path_undefined_somewhere_names_where(tmp_path, capsys, path, needle):
    code, _, err = cli(capsys, "plan", ROBOTS / "unicycle.yaml", "--path", path, "--out", tmp_path / "o")
    one_line_error(code, err, needle)
    assert "zoo" not in err


def test_out_of_range_api_values_say_what_to_give():
    """segments=2.0 from a notebook was "out of range", not what range."""
    import stratplan

    robot = stratplan.load_robot(ROBOTS / "unicycle.yaml")
    for kw, needle in [({"segments": 2.0}, "give an integer from 1 to 100000"), ({"tol": "1e-3"}, "give a number above 0"),
                       ({"order": 9}, "an integer from 1 to 8, or auto"), ({"iterations": 0}, "from 1 to 1000"),
                       ({"time_limit": 0}, "seconds above 0"), ({"max_moves": 0.5}, "an integer from 1 to 1e8")]:
        with pytest.raises(stratplan.UsageError, match=needle):
            stratplan.plan(robot, goal={"y": 1}, **kw)


def test_api_values_of_the_wrong_kind_say_what_to_give():
    """(stop 23) a notebook's limits="x=0:1", input_limits="drive=1", path="y=t", params="L=2" and
    limits={"x": "a"} raised AttributeError or ValueError from deep inside, clearance="a" a
    ValueError; each is now a UsageError that names the argument and the form it takes."""
    import stratplan

    robot = stratplan.load_robot(ROBOTS / "unicycle.yaml")
    for kw, needle in [({"limits": "x=0:1"}, "--limit: give a mapping"), ({"limits": [("x", (0, 1))]}, "not list"),
                       ({"limits": {"x": "a"}}, r"--limit x: give \(low, high\)"), ({"limits": {"x": 3}}, "not 3"),
                       ({"input_limits": "drive=1"}, "--max-input: give a mapping"),
                       ({"clearance": "a"}, "--clearance must be"), ({"clearance": True}, "--clearance must be")]:
        with pytest.raises(stratplan.UsageError, match=needle):
            stratplan.plan(robot, goal={"y": 1}, **kw)
    with pytest.raises(stratplan.UsageError, match="--path: give"):
        stratplan.plan(robot, path="y=t")
    with pytest.raises(stratplan.UsageError, match="parameters: give a mapping"):
        stratplan.load_robot(ROBOTS / "car_trailer.yaml", "L=2")
    bounded = stratplan.plan(robot, goal={"y": 1}, limits={"x": [None, 5]})  # a list is a pair too
    assert bounded.converged and assert_replays(bounded, ROBOTS / "unicycle.yaml", goal={"y": 1}) <= bounded.problem.tol


@pytest.mark.parametrize("bound", ["-inf", ".inf", "-.inf", "'-infinity'"])
def test_an_open_limit_written_as_infinity_says_how_to_write_it(tmp_path, capsys, bound):
    """limits: {theta: [-inf, 1]} said "unknown name 'inf'" (and YAML's .inf "must be finite")."""
    path = robot(tmp_path, UNICYCLE.replace("tasks:", f"limits: {{theta: [{bound}, 1]}}\ntasks:", 1))
    code, _, err = cli(capsys, "check-controllability", path)
    one_line_error(code, err, "robot.yaml:", "an open side is null ([null, 1.2])")
    code, _, err = cli(capsys, "plan", ROBOTS / "unicycle.yaml", "--goal", "y=1", "--limit", "theta=-inf:1",
                       "--out", tmp_path / "o")
    one_line_error(code, err, "an open side is left empty (theta=:1.2)")
    code, _, err = cli(capsys, "plan", ROBOTS / "unicycle.yaml", "--goal", "y=1", "--limit", ":",
                       "--out", tmp_path / "o")  # the example was x=1,y=0.5, which is no limit
    one_line_error(code, err, "is not of the form name=value (e.g. --limit phi=-1.2:1.2,h1=0:)")


def test_an_error_naming_a_path_with_a_newline_stays_one_line(tmp_path, capsys):
    """A folder or robot file named with a newline split the one-line error in two (a script that
    reads the last line of stderr then read half a message); control characters are escaped."""
    folder = tmp_path / "we\nird"
    folder.mkdir()
    (folder / "foreign.txt").write_text("x")
    code, _, err = cli(capsys, "plan", ROBOTS / "car.yaml", "--goal", "y=1", "--out", folder, "--no-plots")
    one_line_error(code, err, "we\\nird holds files stratplan did not write")
    broken = robot(tmp_path, "name: [\n", "ca\tr\n.yaml")
    code, _, err = cli(capsys, "check-controllability", broken)
    one_line_error(code, err, "ca\\tr\\n.yaml:")


def test_the_python_api_checks_what_the_command_line_checks(tmp_path):
    """From a notebook: write_outputs(rate=-1) wrote an inputs.csv, rate=nan raised ValueError and
    rate="10" TypeError (only the CLI checked --rate); check_decoupling(strata=["smooth"]) raised
    AttributeError (it took only Stratum objects); replay_moves from a NaN start blamed the field."""
    import numpy as np

    import stratplan

    robot = stratplan.load_robot(ROBOTS / "unicycle.yaml")
    result = stratplan.plan(robot, "parallel_park")
    for rate in (-1, float("nan"), "10", float("inf"), True):
        with pytest.raises(stratplan.UsageError, match="--rate must be a positive number"):
            stratplan.write_outputs(result, tmp_path / "o", rate=rate, plots=False)
    assert not (tmp_path / "o").exists()
    assert "inputs.csv" in stratplan.write_outputs(result, tmp_path / "o", rate=10, plots=False)
    assert stratplan.check_decoupling(robot, strata=["smooth"]).decoupled
    with pytest.raises(stratplan.UsageError, match="unknown stratum 'nope'"):
        stratplan.check_decoupling(robot, strata=["nope"])
    with pytest.raises(stratplan.UsageError, match="the start is not finite: x=nan"):
        stratplan.replay_moves(robot, [np.nan, 0, 0], result.moves)


def test_summary_json_is_strict_json_when_a_number_is_not_finite(tmp_path):
    """Python's json writes inf as Infinity, which JSON readers refuse (JavaScript, jq, most tools):
    every number that is not finite is written as null."""
    from stratplan.files import json_text

    text = json_text({"effort": float("inf"), "passes": [{"error": float("nan")}, {"error": 1.5}],
                      "limits": {"x": (float("-inf"), 2.0)}, "moves": 3, "ok": True})
    strict = json.loads(text, parse_constant=lambda name: pytest.fail(f"{name} in {text}"))
    assert strict == {"effort": None, "passes": [{"error": None}, {"error": 1.5}], "limits": {"x": [None, 2.0]},
                      "moves": 3, "ok": True}


def test_a_rate_that_would_fill_the_disk_is_refused(tmp_path, capsys):
    """--rate 100000 on the hexapod's 88 s wrote 390 MB of inputs.csv with 1.2 GB of memory (a long
    plan would have filled the disk): the samples are capped, the rate to give is named, and nothing
    is written."""
    code, _, err = cli(capsys, "plan", ROBOTS / "hexapod.yaml", "--task", "straight", "--no-plots",
                       "--out", tmp_path / "o", "--rate", "100000")
    one_line_error(code, err, "--rate 100000 Hz", "samples", "give --rate 1.13e+04 or less")
    assert not (tmp_path / "o").exists()


def test_a_drawing_undefined_along_the_way_draws_quietly(tmp_path, capsys):
    """A foot drawn at log(x - 0.5) is undefined for part of the walk: that foot is left out of those
    frames; numpy's RuntimeWarning (two lines of generated code) went to stderr."""
    text = (ROBOTS / "hexapod.yaml").read_text().replace(
        "A: [x - 0.3*sin(theta) + 0.1*cos(theta + phi1)", "A: [log(x - 0.5)", 1)
    assert "log(x - 0.5)" in text
    robot = tmp_path / "drawn.yaml"
    robot.write_text(text)
    code, _, err = cli(capsys, "plan", robot, "--task", "straight", "--plots", "path", "--animate", "--quiet",
                       "--out", tmp_path / "o")
    assert code == 0 and err == "", err
    assert (tmp_path / "o" / "animation.gif").read_bytes()[:6] == b"GIF89a"


def test_at_values_are_checked(capsys):
    code, _, err = cli(capsys, "check-controllability", ROBOTS / "unicycle.yaml", "--at", "x=1e308*10")
    one_line_error(code, err, "--at x")


def test_a_stratum_with_one_input_and_the_sign_function_plan(tmp_path, capsys):
    one = robot(tmp_path, "name: one\nstate: [x]\nstrata:\n  - name: s\n    fields:\n      u1: [1]\n")
    code, _, err = cli(capsys, "plan", one, "--goal", "x=0.5", "--out", tmp_path / "a", "--no-plots")
    assert code == 0, err
    assert replayed_error(tmp_path / "a", one, goal={"x": 0.5})[1] < 1e-12
    signed = robot(tmp_path, "name: sig\nstate: [x, y, z]\nstrata:\n  - name: s\n    fields:\n"
                   "      a: [1, 0, sign(y)]\n      b: [0, 1, x]\n", "sig.yaml")
    # from y = 0, where sign jumps, a replay goes where round-off sends it (the note says so): the
    # independent replay agreed with this machine's BLAS kernels and ended 0.89 away with others
    # (OPENBLAS_CORETYPE=Prescott, stop 29), so only the plan itself is asked for there
    code, _, err = cli(capsys, "plan", signed, "--goal", "x=0.2,y=0.1,z=0.3", "--out", tmp_path / "b", "--no-plots")
    assert code == 0, err
    # away from the jump the field is smooth, and the independent replay must agree
    start, goal = {"y": 0.5}, {"x": 0.2, "y": 0.6, "z": 0.3}
    code, _, err = cli(capsys, "plan", signed, "--start", "y=0.5", "--goal", "x=0.2,y=0.6,z=0.3", "--out",
                       tmp_path / "d", "--no-plots")
    assert code == 0, err
    assert replayed_error(tmp_path / "d", signed, start=start, goal=goal)[1] < 1e-9
    code, _, err = cli(capsys, "plan", ROBOTS / "unicycle.yaml", "--path", "x=sign(t-0.5)*t,y=t", "--out", tmp_path / "c",
                       "--no-plots")
    assert code in (0, 1) and "Traceback" not in err and "internal" not in err, err
    assert json.loads((tmp_path / "b" / "summary.json").read_text())["notes"] == [
        "the fields s.a use sign(), which jumps where its argument is 0: the method assumes smooth fields, and a "
        "move that starts there goes where round-off sends it (another replay may end elsewhere); a smooth field, "
        "tanh(x/eps) say, is safer"]


def test_brackets_undefined_at_the_start_say_so_quietly(tmp_path, capsys):
    """(the fuzz) biped.yaml with x moved by acos(theta + 1): its derivative is undefined at theta = 0,
    numpy's divide-by-zero warning reached the terminal, and the message said "Try --order 4" (which
    ran into the time limit). Now one quiet line that names the undefined bracket.

    (stop 34) Order 2 switches exactly (its merged algebra is small), and its brackets across strata
    differentiate acos at theta = 0; order 4 switches rapidly between blocks, whose brackets stay
    within a stratum and are defined. Each order searched is now built with its own switching, so
    the message names order 4. That plan met theta = 0.0015, where acos(theta + 1) is NaN, at the
    start of a move, and DOP853 ran 200,000 evaluations of NaN a pass until the 30 s were out; a
    replay that starts where its field is NaN now says so at once, and the plan ends naming it."""
    import yaml

    doc = yaml.safe_load((ROBOTS / "biped.yaml").read_text())
    doc["strata"][1]["fields"]["u1"]["x"] = "acos(theta + 1)"
    path = robot(tmp_path, yaml.safe_dump(doc, sort_keys=False))
    code, _, err = cli(capsys, "plan", path, "--goal", "x=0.2", "--iterations", "2", "--no-plots", "--out", tmp_path / "o")
    one_line_error(code, err, "the extended system is not defined at t=0", "use --order 4")
    assert "Warning" not in err
    started = time.perf_counter()
    code, out, err = cli(capsys, "plan", path, "--goal", "x=0.2", "--iterations", "2", "--order", "4", "--no-plots",
                         "--out", tmp_path / "o4")
    assert code == 1 and "meets a state where the field is not defined" in out and "Warning" not in err, out + err
    assert "time limit" not in out and time.perf_counter() - started < 25


def test_a_plan_through_a_jump_of_sign_says_another_replay_may_part_from_it(tmp_path, capsys):
    """(the fuzz) biped.yaml with S2's u2 moving x by sign(x): a move starting at x = 0 keeps x at 0 in
    the planner's replay and runs to -0.05 in the independent one, whose x was -7e-18 (the flow of a
    field that jumps is not unique there). Nothing said so: now a note does."""
    import yaml

    doc = yaml.safe_load((ROBOTS / "biped.yaml").read_text())
    doc["strata"][2]["fields"]["u2"]["x"] = "sign(x)"
    path = robot(tmp_path, yaml.safe_dump(doc, sort_keys=False))
    code, out, err = cli(capsys, "plan", path, "--goal", "x=0.2", "--iterations", "2", "--no-plots", "--out",
                         tmp_path / "o")
    assert code in (0, 1) and "note: the fields S2.u2 use sign()" in out, out + err
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert any("another replay may end elsewhere" in note for note in summary["notes"])
    plain = cli(capsys, "plan", ROBOTS / "biped.yaml", "--goal", "x=0.2", "--no-plots", "--out", tmp_path / "p")[1]
    assert "sign()" not in plain


def test_yaml_merge_keys_work_and_tags_are_refused(tmp_path, capsys):
    merged = robot(tmp_path, """\
        name: merged
        state: [x, y, z]
        strata:
          - name: s
            fields:
              a: [1, 0, 0]
              b: [0, 1, x]
        tasks:
          go: &go {goal: {x: 0.3, z: 0.2}, segments: 2}
          other: {<<: *go, tol: 1e-9}
        """)
    code, _, err = cli(capsys, "plan", merged, "--task", "other", "--out", tmp_path / "m", "--no-plots")
    assert code == 0, err
    summary = json.loads((tmp_path / "m" / "summary.json").read_text())
    assert summary["segments"] == 2 and summary["tol"] == 1e-9  # the merged keys and the task's own
    assert replayed_error(tmp_path / "m", merged, goal={"x": 0.3, "z": 0.2})[1] < 1e-9
    for bad, where in [("name: !!python/object:os.system u\nstate: [x]\n", "robot.yaml:1:"),
                       ("name: u\nstate: [x]\n? !!python/name:os.system x\n: 1\n", "robot.yaml:3:"),
                       ("name: u\nstate: !custom [x]\n", "robot.yaml:2:")]:
        code, _, err = cli(capsys, "check-controllability", robot(tmp_path, bad))
        one_line_error(code, err, where)


def test_sizes_are_capped_before_parsing(tmp_path, capsys):
    code, _, err = cli(capsys, "check-controllability", "/dev/zero")
    one_line_error(code, err, "not a regular file")
    flat = tmp_path / "flat.yaml"
    flat.write_text("name: flat\nstate: [" + ",".join(["1"] * 2_300_000) + "]\n")  # 4.6 MB, under the byte cap
    started = time.process_time()
    code, _, err = cli(capsys, "check-controllability", flat)
    one_line_error(code, err, "the document has more than 200000 values")  # while composing, not after
    # linear in the file: 10 s of CPU at stop 21, 20 s on a machine twice as slow (stop 24, where a cap
    # of 20 s failed), 3 s since the loader composes libyaml's events (stop 32); anything quadratic in
    # 2.3 million values would take hours
    assert time.process_time() - started < 60
    big = tmp_path / "big.yaml"
    big.write_text("x" * 6_000_000)
    code, _, err = cli(capsys, "check-controllability", big)
    one_line_error(code, err, "larger than 5 MB")


def test_fields_undefined_along_the_way_end_in_one_line(tmp_path, capsys):
    """NaN reaching the linear algebra once hung or spoke LAPACK: log at 0, acos and asin out of their
    domain, a path through a pole, a field singular on a line the path crosses."""
    cases = [
        (ROBOTS / "quadruped.yaml", "stance: {x: cos(theta)/2", "stance: {x: log(theta)/2", ["--task", "forward"]),
        (ROBOTS / "fingers.yaml", 'x: "-k*sin(psi + s)"', 'x: "-k*asin(psi + s + 2)"', ["--task", "reorient"]),
        (ROBOTS / "octopod.yaml", "y: sin(theta)/8", "y: acos(theta + 5)/8", ["--task", "forward"]),
    ]
    for source, old, new, args in cases:
        text = source.read_text()
        assert old in text, (source, old)
        path = robot(tmp_path, text.replace(old, new, 1), source.name)
        code, _, err = cli(capsys, "plan", path, *args, "--out", tmp_path / "o", "--no-plots")
        one_line_error(code, err, source.name, "not defined")
    code, _, err = cli(capsys, "plan", ROBOTS / "unicycle.yaml", "--path", "x=tan(2*pi*t),y=t", "--out", tmp_path / "p")
    one_line_error(code, err, "pole", "t=0.25")
    singular = robot(tmp_path, "name: sing\nstate: [x, y]\nstrata:\n  - name: s\n    fields:\n"
                     "      a: [1, 0]\n      b: [0, 1/x]\n", "sing.yaml")
    code, _, err = cli(capsys, "plan", singular, "--start", "x=-1", "--goal", "x=1,y=1", "--out", tmp_path / "q")
    one_line_error(code, err, "sing.yaml", "not defined", "x=0")
    code, _, err = cli(capsys, "check-controllability", singular)
    one_line_error(code, err, "field b", "pole")


def test_rank_verdicts_do_not_depend_on_the_scale(tmp_path, capsys):
    code, out, _ = cli(capsys, "check-controllability", ROBOTS / "car_trailer.yaml", "--at", "phi=1.55")
    assert code == 0 and "controllable" in out and "margin" in out and "NOT" not in out
    scaled = robot(tmp_path, "name: k\nparameters: {k: 1}\nstate: [x, y, z]\nstrata:\n  - name: s\n    fields:\n"
                   "      a: [1, 0, 0]\n      b: [0, 1, x]\n      c: [0, 0, k]\n")
    for k in ("1", "1e9", "1e-9"):
        code, out, _ = cli(capsys, "check-controllability", scaled, "--param", f"k={k}")
        assert code == 0 and "NOT" not in out, (k, out)
    code, _, err = cli(capsys, "check-controllability", ROBOTS / "car.yaml", "--at", "phi=pi/2")
    one_line_error(code, err, "pole")


@pytest.mark.parametrize("old, new, needle", [
    ("names: [LF, RF, LH, RH]", "names: [start, RF, LH, RH]", "'t_start' is also an output column"),
    ("names: [LF, RF, LH, RH]", "names: [LF, RF, LH, x]", "is also"),
])
def test_names_that_clash_in_a_leg_template(tmp_path, capsys, old, new, needle):
    text = (ROBOTS / "quadruped.yaml").read_text().replace(old, new)
    if "start" in new:
        text = text.replace("    swing:", "    t:")
    code, _, err = cli(capsys, "check-controllability", robot(tmp_path, text))
    one_line_error(code, err, needle)


@pytest.mark.parametrize("text, needle", [
    ("name: q\nstate: [x, y]\ncontacts: {x: y}\nstrata:\n  - name: s\n    contacts: [x]\n    fields: {u: [1, 0]}\n",
     "contact name 'x' is also a state coordinate"),
    ("name: q\nstate: [x, y]\nstrata:\n  - name: u\n    fields: {u: [1, 0], v: [0, 1]}\n", "is also a stratum"),
    ("name: q\nstate: [x, y]\nstrata:\n  - name: s\n    fields: {x: [1, 0], v: [0, 1]}\n", "clashes"),
])
def test_names_that_clash(tmp_path, capsys, text, needle):
    code, _, err = cli(capsys, "check-controllability", robot(tmp_path, text))
    one_line_error(code, err, needle)


def test_numbers_yaml_reads_as_text_are_numbers(tmp_path, capsys):
    text = UNICYCLE.replace("tasks:", "tasks:\n  tight: {goal: {y: 0.3}, tol: 1e-6}\n  tighter: {goal: {y: 0.3}, tol: 1e-9}", 1)
    path = robot(tmp_path, text)
    code, _, err = cli(capsys, "plan", path, "--task", "tight", "--out", tmp_path / "o", "--no-plots")
    assert code == 0, err
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["tol"] == 1e-6
    code, _, err = cli(capsys, "plan", robot(tmp_path, text.replace("tol: 1e-6", "tol: .inf"), "inf.yaml"),
                       "--task", "tight", "--out", tmp_path / "p", "--no-plots")
    one_line_error(code, err, "finite")


def test_messages_quote_short_excerpts(tmp_path, capsys):
    long = tmp_path / "long.yaml"
    long.write_text("word " * 800_000)  # 4 MB of text that is no robot
    code, _, err = cli(capsys, "check-controllability", long)
    one_line_error(code, err, "long.yaml")
    jobs = tmp_path / "jobs.csv"
    (tmp_path / "secret.yaml").write_text("root:x:0:0:root:/root:/bin/bash\n" * 40)
    jobs.write_text("id,robot,goal\na,secret.yaml,x=1\n")
    code, out, _ = cli(capsys, "batch", jobs, "--out", tmp_path / "b", "--no-plots", "--jobs", "1")
    assert code == 1
    row = next(csv.DictReader(open(tmp_path / "b" / "results.csv")))
    assert row["status"] == "failed" and len(row["message"]) <= 304 and "\n" not in row["message"]
    assert len(out) < 2000


# ---- an output folder is one whole run ------------------------------------------------------------
def test_a_folder_under_a_run_files_name_is_never_removed(tmp_path, capsys):
    """A folder named summary.json passed the names-only check, and the swap then removed the old
    run as a tree: the user's files inside it went with it."""
    from stratplan.outputs.folder import _remove_run

    out = tmp_path / "o"
    (out / "summary.json").mkdir(parents=True)
    (out / "summary.json" / "thesis.tex").write_text("precious")
    code, _, err = cli(capsys, "plan", ROBOTS / "unicycle.yaml", "--task", "parallel_park", "--no-plots",
                       "--out", out)
    one_line_error(code, err, "summary.json/", "give a new or empty folder")
    assert (out / "summary.json" / "thesis.tex").read_text() == "precious"
    # a staging folder a killed run seems to have left, holding a folder under a run file's name
    stale = tmp_path / ".p.stratplan-x"
    (stale / "controls.csv").mkdir(parents=True)
    (stale / "controls.csv" / "notes.txt").write_text("mine")
    assert cli(capsys, "plan", ROBOTS / "unicycle.yaml", "--task", "parallel_park", "--no-plots",
               "--out", tmp_path / "p")[0] == 0
    assert (stale / "controls.csv" / "notes.txt").read_text() == "mine"
    # a previous run is removed file by file: what appeared there since the check stays
    run = tmp_path / "run"
    run.mkdir()
    for name in ("controls.csv", "summary.json"):
        (run / name).write_text("x")
    (run / "arrived-meanwhile.txt").write_text("keep")
    _remove_run(run)
    assert sorted(q.name for q in run.iterdir()) == ["arrived-meanwhile.txt"]


def test_an_output_folder_that_is_a_link_is_refused_and_its_target_untouched(tmp_path, capsys):
    """--out naming a symbolic link to a folder: a run replaces its folder whole, so it would replace
    the link; it is refused, saying it is a link (it said 'is not a folder'), and the folder it
    points to keeps its files. A run file that is a link is replaced, its target untouched."""
    target = tmp_path / "theirs"
    target.mkdir()
    (target / "notes.txt").write_text("keep")
    (tmp_path / "link").symlink_to(target)
    code, _, err = cli(capsys, "plan", ROBOTS / "car.yaml", "--goal", "y=1", "--out", tmp_path / "link", "--no-plots")
    one_line_error(code, err, "error: --out: the output folder", "is a symbolic link (to ", "give the folder itself")
    assert "car.yaml" not in err  # the error is about --out, not the robot file
    assert sorted(p.name for p in target.iterdir()) == ["notes.txt"] and (tmp_path / "link").is_symlink()
    run = tmp_path / "run"
    assert cli(capsys, "plan", ROBOTS / "car.yaml", "--goal", "y=1", "--out", run, "--no-plots")[0] == 0
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    (run / "controls.csv").unlink()
    (run / "controls.csv").symlink_to(victim)
    assert cli(capsys, "plan", ROBOTS / "car.yaml", "--goal", "y=1", "--out", run, "--no-plots")[0] == 0
    assert victim.read_text() == "precious" and not (run / "controls.csv").is_symlink()


def test_a_rerun_without_plots_leaves_no_old_plots_and_the_umask_applies(tmp_path, capsys):
    out = tmp_path / "o"
    old = os.umask(0o022)
    try:
        assert cli(capsys, "plan", ROBOTS / "heisenberg.yaml", "--task", "corner", "--out", out)[0] == 0
        assert (out / "path.png").exists()
        assert cli(capsys, "plan", ROBOTS / "heisenberg.yaml", "--task", "lift", "--out", out, "--no-plots")[0] == 0
    finally:
        os.umask(old)
    assert sorted(p.name for p in out.iterdir()) == ["controls.csv", "summary.json", "trajectory.csv"]
    assert all((p.stat().st_mode & 0o777) == 0o644 for p in out.iterdir())
    assert json.loads((out / "summary.json").read_text())["task"] == "lift"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no staging folder left
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep me")
    code, _, err = cli(capsys, "plan", ROBOTS / "heisenberg.yaml", "--task", "lift", "--out", tmp_path / "mine")
    one_line_error(code, err, "stratplan did not write")
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep me"


def test_a_full_disk_midway_keeps_the_previous_run_whole(tmp_path, capsys, monkeypatch):
    out = tmp_path / "o"
    assert cli(capsys, "plan", ROBOTS / "heisenberg.yaml", "--task", "corner", "--out", out, "--no-plots")[0] == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    real_fdopen, written = os.fdopen, []

    def full(fd, *a, **kw):
        f = real_fdopen(fd, *a, **kw)
        written.append(fd)
        if len(written) == 2:  # the second file of the run: the disk is full
            f.close()
            raise OSError(28, "No space left on device")
        return f

    monkeypatch.setattr(os, "fdopen", full)
    code, _, err = cli(capsys, "plan", ROBOTS / "heisenberg.yaml", "--task", "lift", "--out", out, "--no-plots")
    monkeypatch.undo()
    one_line_error(code, err, "No space left", "previous outputs are kept")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_another_run_swapping_the_folder_meanwhile_is_named(tmp_path, capsys, monkeypatch):
    """Eight plans into one folder at once: a loser of the race was told to free some space."""
    import errno

    from stratplan.outputs import folder

    out = tmp_path / "o"
    assert cli(capsys, "plan", ROBOTS / "heisenberg.yaml", "--task", "corner", "--out", out, "--no-plots")[0] == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def raced(a, b):
        raise OSError(errno.ENOENT, "No such file or directory", str(b))

    monkeypatch.setattr(folder, "_exchange", raced)
    code, _, err = cli(capsys, "plan", ROBOTS / "heisenberg.yaml", "--task", "lift", "--out", out, "--no-plots")
    one_line_error(code, err, "changed while this run wrote it", "another run")
    assert "free some space" not in err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_a_run_killed_while_writing_leaves_the_previous_run(tmp_path):
    out = tmp_path / "o"
    run = [sys.executable, "-m", "stratplan.cli.main", "plan", str(ROBOTS / "heisenberg.yaml"), "--out", str(out)]
    assert subprocess.run(run + ["--task", "corner", "--no-plots"], cwd=ROOT, capture_output=True).returncode == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    # the same command, stopped for good in the middle of writing its files
    slow = ("import os, sys, time\nreal = os.fsync\n"
            "def fsync(fd):\n    real(fd)\n    open(sys.argv[1], 'w').close()\n    time.sleep(60)\n"
            "os.fsync = fsync\nfrom stratplan.cli.main import main\nmain(sys.argv[2:])\n")
    flag = tmp_path / "writing"
    p = subprocess.Popen([sys.executable, "-c", slow, str(flag), "plan", str(ROBOTS / "heisenberg.yaml"), "--task",
                          "lift", "--out", str(out), "--no-plots"], cwd=ROOT)
    for _ in range(600):
        if flag.exists():
            break
        time.sleep(0.1)
    assert flag.exists()
    p.send_signal(signal.SIGKILL)
    p.wait()
    assert {q.name: q.read_bytes() for q in out.iterdir()} == before  # the old run, whole
    assert [q for q in tmp_path.iterdir() if q.name.startswith(".o.stratplan-")]  # the killed run's staging
    assert subprocess.run(run + ["--task", "lift", "--no-plots"], cwd=ROOT, capture_output=True).returncode == 0
    assert json.loads((out / "summary.json").read_text())["task"] == "lift"
    assert not [q for q in tmp_path.iterdir() if q.name.startswith(".")]  # cleaned by the next run


# ---- batch ------------------------------------------------------------------------------------------
def batch_jobs(tmp_path, count, extra=""):
    (tmp_path / "robots").mkdir(exist_ok=True)
    (tmp_path / "robots" / "unicycle.yaml").write_text(UNICYCLE)
    lines = ["id,robot,goal"] + [f"j{k},robots/unicycle.yaml,\"x=0.{k + 1},y=0.{k + 2}\"" for k in range(count)]
    path = tmp_path / "jobs.csv"
    path.write_text(extra + "\n".join(lines) + "\n")
    return path


def test_a_killed_batch_resumes_where_it_stopped(tmp_path):
    jobs = batch_jobs(tmp_path, 8)
    out = tmp_path / "out"
    slow = ("import sys, time\nimport stratplan.batch.run as b\nreal = b.run_job\n"
            "def run_job(job, out, plots=True):\n    row = real(job, out, plots)\n    time.sleep(0.6)\n    return row\n"
            "b.run_job = run_job\nfrom stratplan.cli.main import main\nmain(sys.argv[1:])\n")
    cmd = ["batch", str(jobs), "--out", str(out), "--jobs", "1", "--no-plots"]
    p = subprocess.Popen([sys.executable, "-c", slow, *cmd], cwd=ROOT, stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL)
    for _ in range(600):
        done = [d for d in out.glob("j*") if (d / "job.json").exists()] if out.exists() else []
        if len(done) >= 3:
            break
        time.sleep(0.1)
    p.send_signal(signal.SIGKILL)
    p.wait()
    done = {d.name for d in out.glob("j*") if (d / "job.json").exists()}
    assert 3 <= len(done) < 8
    recorded = {r["id"] for r in csv.DictReader(open(out / "results.csv"))}
    assert recorded  # results.csv holds the jobs finished so far, not only at the end
    again = subprocess.run([sys.executable, "-m", "stratplan.cli.main", *cmd], cwd=ROOT, capture_output=True, text=True)
    assert again.returncode == 0, again.stdout + again.stderr
    assert f"skipped {len(done)} up-to-date job(s)" in again.stdout
    rows = list(csv.DictReader(open(out / "results.csv")))
    assert [r["id"] for r in rows] == [f"j{k}" for k in range(8)] and all(r["status"] == "ok" for r in rows)
    _, err, _ = replayed_error(out / "j7", tmp_path / "robots" / "unicycle.yaml", goal={"x": 0.8, "y": 0.9})
    assert err < 1e-6


def test_jobs_files_a_user_writes(tmp_path, capsys):
    jobs = batch_jobs(tmp_path, 1, extra="\ufeff")  # a byte-order mark, as spreadsheets save it
    code, out, _ = cli(capsys, "batch", jobs, "--out", tmp_path / "a", "--no-plots", "--jobs", "1")
    assert code == 0, out
    jobs.write_text("id,robot,goal,segments\nsup,robots/unicycle.yaml,y=0.2,²\n")
    code, out, _ = cli(capsys, "batch", jobs, "--out", tmp_path / "b", "--no-plots", "--jobs", "1")
    row = next(csv.DictReader(open(tmp_path / "b" / "results.csv")))
    assert code == 1 and row["status"] == "failed" and "segments must be a positive integer" in row["message"]
    assert "internal" not in row["message"]
    for bad, needle in [("id,robot,goal\nresults.csv,robots/unicycle.yaml,y=1\n", "name of a file the batch writes"),
                        ("id,robot,goal\nup,../../etc/robot.yaml,y=1\n", "outside the jobs file's folder"),
                        ("id,robot,goal\nabs,/etc/passwd,y=1\n", "outside the jobs file's folder")]:
        jobs.write_text(bad)
        code, _, err = cli(capsys, "batch", jobs, "--out", tmp_path / "c", "--no-plots")
        one_line_error(code, err, needle)
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text("robot: robots/unicycle.yaml\njobs:\n  - id: s\n    sweep: {param.a: "
                     + str(list(range(1000))) + ", param.b: " + str(list(range(1000))) + ", goal: "
                     + str([f"y={k}" for k in range(1000)]) + "}\n")
    started = time.process_time()
    code, _, err = cli(capsys, "batch", sweep, "--out", tmp_path / "d")
    one_line_error(code, err, "more than 10000 jobs")
    assert time.process_time() - started < 20
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    jobs = outside / "jobs.csv"
    jobs.write_text(f"id,robot,goal\nfar,{tmp_path / 'robots' / 'unicycle.yaml'},y=0.2\n")
    code, out, _ = cli(capsys, "batch", jobs, "--out", tmp_path / "e", "--no-plots", "--allow-any-path", "--jobs", "1")
    assert code == 0, out


def test_a_closed_or_full_standard_output():
    """`stratplan info robot | head -1` exited 1 (our "no") when head closed the pipe, and output to a
    full disk was an internal error: now 141 without a word (as a tool killed by SIGPIPE), and exit 2
    with one line."""
    cmd = [sys.executable, "-m", "stratplan.cli.main", "info", str(ROOT / "robots" / "hexapod.yaml")]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.close()
    assert p.wait(timeout=120) == 141 and p.stderr.read() == b""
    p.stderr.close()
    if os.path.exists("/dev/full"):
        with open("/dev/full", "w") as full:
            p = subprocess.run(cmd, stdout=full, stderr=subprocess.PIPE, text=True, timeout=120)
        assert p.returncode == 2
        assert p.stderr == "stratplan: error: cannot write to standard output: No space left on device\n"


@pytest.mark.parametrize("size", ["1e300", "1e200"])
def test_fields_too_large_to_compute_with_are_named(tmp_path, capsys, size):
    """(stop 23) the unicycle's turn field written as [0, 0, 1e300]: its brackets hold 10^600, an exact
    integer that Python cannot multiply by a float, and the plan ended "internal error: OverflowError";
    check-controllability said "NOT controllable: missing x; y; theta" (the norms overflowed to inf).
    At 1e200 the squares overflow the same way. Now both name the field and ask to rescale."""
    path = robot(tmp_path, UNICYCLE.replace("turn: [0, 0, 1]", f"turn: [0, 0, {size}]"))
    code, _, err = cli(capsys, "plan", path, "--task", "parallel_park", "--no-plots", "--out", tmp_path / "o")
    one_line_error(code, err, "the field turn of stratum 'smooth' is not defined at the start", "rescale")
    code, _, err = cli(capsys, "check-controllability", path)
    one_line_error(code, err, "stratum 'smooth' is not defined at this point", "rescale the robot's units")
    assert not (tmp_path / "o").exists()


def test_fields_that_span_only_by_a_hair_say_nearly_singular(tmp_path, capsys):
    """(stop 23) drive moving x by exp(exp(exp(exp(theta)))): the unit directions span with a margin
    of 3e-9, under the planner's 1e-8, and the message read "loses rank (rank 3 of 3 ...); missing
    directions: ;", which contradicts itself. Now it says how near to singular the system is."""
    path = robot(tmp_path, UNICYCLE.replace("drive: [cos(theta), sin(theta), 0]",
                                            "drive: [exp(exp(exp(exp(theta)))), sin(theta), 0]"))
    code, _, err = cli(capsys, "plan", path, "--task", "parallel_park", "--no-plots", "--out", tmp_path / "o")
    one_line_error(code, err, "the extended system is nearly singular at t=0", "of the largest, below the 1e-08")
    assert "missing directions: ;" not in err


def test_a_tube_without_a_path_is_an_input_error(tmp_path, capsys):
    """(stop 23) --tube with --goal was dropped without a word (summary.json: tube null), so even
    --tube 1e-300 'converged'. A tube bounds the distance from a path; a goal has none."""
    code, _, err = cli(capsys, "plan", ROBOTS / "unicycle.yaml", "--goal", "y=1", "--tube", "1e-3", "--no-plots",
                       "--out", tmp_path / "o")
    one_line_error(code, err, "--tube bounds the distance from a path", "give a --path")
    assert not (tmp_path / "o").exists()
    path = robot(tmp_path, UNICYCLE + "  tubed:\n    goal: {y: 1}\n    tube: 0.1\n")
    code, _, err = cli(capsys, "plan", path, "--task", "tubed", "--no-plots", "--out", tmp_path / "o")
    one_line_error(code, err, "the tube of task 'tubed' bounds the distance from a path")


SHUFFLER = """\
# (stop 33) a walker written by hand: with both feet planted nothing moves, a zero field says so
name: shuffler
state: [x, a1, a2, h1, h2]
contacts: {L: h1, R: h2}
strata:
  - name: both
    contacts: [L, R]
    fields:
      none: [0, 0, 0, 0, 0]
  - name: left_down
    contacts: [L]
    fields:
      pushL: [1, 1, 0, 0, 0]
      swingR: [0, 0, 1, 0, 0]
  - name: right_down
    contacts: [R]
    fields:
      pushR: [1, 0, 1, 0, 0]
      swingL: [0, 1, 0, 0, 0]
  - name: air
    contacts: []
    fields:
      liftL: [0, 0, 0, 1, 0]
      liftR: [0, 0, 0, 0, 1]
"""


def test_strata_whose_fields_are_all_zero(tmp_path, capsys):
    """(stop 33) A stratum whose only field is zero (both feet planted) has no column in the extended
    system: every plan of such a walker ended in "internal error: ValueError: zero-size array to
    reduction operation maximum", and so did a robot whose fields are all zero. The walker now plans
    on the strata around the planted one (replayed independently, exact); the robot that cannot move
    is a one-line input error naming its rank, as check-controllability says."""
    from stratplan import load_robot, plan

    robot = tmp_path / "shuffler.yaml"
    robot.write_text(SHUFFLER)
    code, out, err = cli(capsys, "plan", robot, "--goal", "x=1", "--no-plots", "--out", tmp_path / "out")
    assert code == 0, err
    _, error, _ = replayed_error(tmp_path / "out", robot, goal={"x": 1})
    assert error < 1e-12
    assert assert_replays(plan(load_robot(robot, cache=False), goal={"x": -0.5, "a1": 0.3}, tol=1e-12), robot,
                          goal={"x": -0.5, "a1": 0.3}) < 1e-12
    still = tmp_path / "still.yaml"
    still.write_text("name: still\nstate: [x, y]\nstrata:\n  - name: s\n    fields:\n      a: [0, 0]\n")
    for order in ("2", "auto"):
        code, out, err = cli(capsys, "plan", still, "--goal", "x=1", "--order", order, "--no-plots", "--out",
                             tmp_path / "still")
        one_line_error(code, err, "rank 0 of 2")
        assert "rank 0 of 2" in err and "missing directions: x; y" in err, err
