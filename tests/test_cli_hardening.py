"""Hardening (issue 5): hostile and malformed input gets one clean line, exit 2, no side effects."""
import json
import os
import time
import warnings
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from stratplan.cli.main import main

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ROOT / "robots"


def cli(capsys, *args):
    with warnings.catch_warnings(record=True) as caught, pytest.raises(SystemExit) as exc:
        warnings.simplefilter("always")
        main([str(a) for a in args])
    out, err = capsys.readouterr()
    # what a user's terminal shows: pytest records warnings instead (numpy's RuntimeWarning once leaked)
    err += "".join(f"{w.category.__name__}: {w.message}\n" for w in caught if issubclass(w.category, RuntimeWarning))
    return exc.value.code, out, err


def assert_clean_error(code, err, where):
    assert code == 2, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert err.startswith("stratplan: error: ") and where in err, err


SENTINEL = "hacked_sentinel"
HOSTILE_EXPRESSIONS = [
    f"__import__('os').system('touch {SENTINEL}')",
    f"open('{SENTINEL}', 'w')",
    "().__class__.__bases__[0].__subclasses__()",
    "x.__class__.__mro__",
    f"(lambda: open('{SENTINEL}', 'w'))()",
    f"[open('{SENTINEL}', 'w') for _ in 'a']",
    f"f'{{open(\"{SENTINEL}\", \"w\")}}'",
    "cos(x=1)",
    f"exec('open(\"{SENTINEL}\", \"w\")')",
    "eval('1')",
    "globals()",
    "x if x else y",
    "sin.__globals__",
    "1; import os",
    "import os",
    "x := 1",
    "*x",
    "'a' + 'b'",
    "b'bytes'",
    "cos(*[x])",
]


@pytest.mark.parametrize("expr", HOSTILE_EXPRESSIONS)
def test_hostile_expressions_in_a_robot_file_are_refused(tmp_path, capsys, expr):
    os.chdir(tmp_path)
    text = (ROBOTS / "unicycle.yaml").read_text().replace("drive: [cos(theta), sin(theta), 0]",
                                                          f"drive: [cos(theta), {json.dumps(expr)}, 0]")
    robot = tmp_path / "hostile.yaml"
    robot.write_text(text)
    code, _, err = cli(capsys, "plan", robot, "--goal", "y=1", "--out", tmp_path / "out")
    assert_clean_error(code, err, "hostile.yaml:")
    assert not (tmp_path / SENTINEL).exists() and not (tmp_path / "out").exists()


@pytest.mark.parametrize("name", ["os.system('ls')", "__class__", "lambda", "import", "print", "open", "eval",
                                  "numpy", "sin", "pi", "_x", "x-y", "1x", "a b", "t"])
def test_names_that_are_code_are_refused(tmp_path, capsys, name):
    text = (ROBOTS / "heisenberg.yaml").read_text().replace("state: [x1, x2, x3]", f"state: [x1, x2, {json.dumps(name)}]")
    text = text.replace("x3: 1", f"{json.dumps(name)}: 1")
    robot = tmp_path / "names.yaml"
    robot.write_text(text)
    code, _, err = cli(capsys, "check-controllability", robot)
    assert_clean_error(code, err, "names.yaml:")


@pytest.mark.parametrize("args, message", [
    (["--goal", "y=1", "--path", "x=t"], "either a goal or a path"),
    (["--path", "x=1/(t-0.5)"], "not defined"),
    (["--path", "q=t"], "'q' is not a state coordinate"),
    (["--start", "x=1e999"], "must be finite"),
    (["--goal", "y=1", "--tol", "0"], "--tol"),
    (["--goal", "y=1", "--iterations", "0"], "--iterations"),
    (["--goal", "y=1", "--order", "two"], "--order"),
    (["--goal", "y=1", "--order", "auto", "--switching", "rapid:0"], "--switching"),
    (["--goal", "y=1", "--param", "l=1"], "unknown parameter 'l'"),
])
def test_more_bad_arguments(tmp_path, capsys, args, message):
    code, _, err = cli(capsys, "plan", ROBOTS / "unicycle.yaml", "--out", tmp_path / "o", *args)
    assert_clean_error(code, err, message)


def test_unwritable_output_folder(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    code, _, err = cli(capsys, "plan", ROBOTS / "heisenberg.yaml", "--task", "lift", "--out", blocker / "sub")
    assert_clean_error(code, err, "cannot create the output folder")


def test_a_failed_run_leaves_earlier_outputs_intact(tmp_path, capsys):
    out = tmp_path / "out"
    code, _, _ = cli(capsys, "plan", ROBOTS / "heisenberg.yaml", "--task", "corner", "--out", out)
    assert code == 0
    before = {f.name: f.read_bytes() for f in out.iterdir()}
    code, _, err = cli(capsys, "plan", ROBOTS / "heisenberg.yaml", "--goal", "x3=1", "--order", "1", "--out", out)
    assert_clean_error(code, err, "loses rank")
    assert {f.name: f.read_bytes() for f in out.iterdir()} == before  # no temporary files left either


def test_singular_path_names_t_and_state(capsys, tmp_path):
    # the car's fields blow up at phi = pi/2 (tan): a path through it is refused, naming t and the state
    code, _, err = cli(capsys, "plan", ROBOTS / "car.yaml", "--path", "phi=pi*t,x=t", "--out", tmp_path / "o")
    assert code == 2 and "t=0.5" in err and "phi=1.571" in err and "another path" in err


def test_repeated_runs_are_byte_identical(tmp_path, capsys):
    files = ("controls.csv", "trajectory.csv", "path.png", "states.png", "gait.png", "convergence.png",
             "animation.gif")
    for k in range(2):
        code, _, _ = cli(capsys, "plan", ROBOTS / "hexapod.yaml", "--goal", "x=0.3,y=0.2", "--animate",
                         "--out", tmp_path / str(k))
        assert code == 0
    for f in files:
        assert (tmp_path / "0" / f).read_bytes() == (tmp_path / "1" / f).read_bytes(), f


# ---- fuzz: mutated robot files and hostile command lines give a plan or a clean exit 2 ------------
# CI runs a few dozen cases (derandomised); a campaign before a release runs thousands by hand:
#   FUZZ_EXAMPLES=1500 python -m pytest tests/test_cli_hardening.py -k fuzz -q

FUZZ_ROBOTS = sorted(p.name for p in ROBOTS.glob("*.yaml"))
GARBAGE = st.sampled_from(["", "x +", "cos(", "1/0", "y**y**y**y**y", "__x__", "[1, 2]", "l*l*l", "nan",
                           "theta", "2e308", "-0", "exp(1000)", "log(0)", "sqrt(-1)", "h1", "zz", "1e-300",
                           "asin(2)", "x**sqrt(-1)", "1e308*10", "exp(exp(exp(exp(exp(x)))))", "sign(x)",
                           "tan(theta)", "1/x", "log(theta)", "acos(theta + 1)", "((999999999999999**64)**64)**2",
                           ".inf", "1e-6", "<<", "²", "t_start", "x" * 3000])
#: a case may take at most this long, whatever it is given
CASE_SECONDS = 60


def _paths(obj, prefix=()):
    yield prefix
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _paths(v, prefix + (i,))


def _mutate(doc, path, how, garbage):
    if not path:
        return garbage if how == "type" else doc
    parent = doc
    for k in path[:-1]:
        parent = parent[k]
    key = path[-1]
    if how == "delete":
        del parent[key]
    elif how == "type":
        parent[key] = {"replace": [1, {"a": None}], "int": 7, "none": None, "bool": True}[garbage] \
            if garbage in ("replace", "int", "none", "bool") else [garbage]
    else:
        parent[key] = garbage
    return doc


def _judge(code, err, robot, folder, request, elapsed):
    """The rules every fuzz case obeys: an answer within a minute of CPU time; exit 0, 1 or 2, never a traceback
    or an internal error; exit 2 in one line naming the file; exit 0 only with a plan that the
    independent replay finds within tol of what was asked."""
    assert elapsed < CASE_SECONDS, elapsed
    assert code in (0, 1, 2), err
    assert "Traceback" not in err and "internal error" not in err and "DLASCL" not in err, err
    assert "Warning" not in err, err  # numpy's RuntimeWarnings (a drawing's log of a negative) once leaked
    if code == 2:
        assert len(err.strip().splitlines()) == 1 and err.startswith("stratplan: error:"), err
    if code == 0:
        import json
        from conftest import replayed_error

        summary = json.loads((folder / "out" / "summary.json").read_text())
        _, error, _ = replayed_error(folder / "out", robot, summary["parameters"], **request)
        # a field with sign() at a point where its argument is 0: the flow is not unique, and two
        # replays may part by round-off (biped.yaml with x: sign(x) ended 0.05 apart); the plan must say so
        ill_posed = any("use sign()" in note for note in summary["notes"])
        assert error <= summary["tol"] * 1.01 + 1e-9 or ill_posed, (error, summary["tol"])


@settings(max_examples=int(os.environ.get("FUZZ_EXAMPLES", 40)), deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(st.sampled_from(FUZZ_ROBOTS), st.data())
def test_fuzzed_robot_files(tmp_path_factory, capsys, name, data):
    text = (ROBOTS / name).read_text()
    doc = yaml.safe_load(text)
    first = doc["state"][0]
    how = data.draw(st.sampled_from(["delete", "type", "garbage", "truncate"]))
    if how == "truncate":
        mutated = text[: data.draw(st.integers(0, len(text)))]
    else:
        paths = list(_paths(doc))
        path = data.draw(st.sampled_from(paths))
        garbage = data.draw(st.sampled_from(["replace", "int", "none", "bool"]) if how == "type" else GARBAGE)
        mutated = yaml.safe_dump(_mutate(doc, path, how, garbage), sort_keys=False)
    folder = tmp_path_factory.mktemp("fuzz")
    robot = folder / "robot.yaml"
    robot.write_text(mutated)
    started = time.process_time()
    code, _, err = cli(capsys, "plan", robot, "--goal", f"{first}=0.2", "--iterations", "2",
                       "--no-plots", "--time-limit", "20", "--out", folder / "out")
    _judge(code, err, robot, folder, {"goal": {first: 0.2}}, time.process_time() - started)
    if code == 2:
        assert "robot.yaml" in err, err


HOSTILE_VALUES = ["0", "-1", "1e3", "x", "99999999999999999999", "²", "nan", "inf", "-inf", "1e-300", "", " ",
                  "1e308*10", "__import__('os')", "pi/2", "2", "0.5", "auto", "rapid:0", "rapid:3", "exact",
                  "theta=-1:1", "y=0:", "x=1:0", "q=1:2", "y=0.3", "x=cos(2*pi*t),y=t", "theta=t*1e300",
                  "smooth", "drive=0.5", "drive=1e-300", "1e5"]
OPTIONS = ["--segments", "--order", "--tol", "--iterations", "--switching", "--clearance", "--limit", "--tube",
           "--max-moves", "--time-limit", "--start", "--goal", "--path", "--param", "--fixed-segments",
           "--move-duration", "--rate", "--max-input", "--profile"]


@settings(max_examples=int(os.environ.get("FUZZ_EXAMPLES", 30)), deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(st.sampled_from(["unicycle.yaml", "hexapod.yaml", "car_trailer.yaml", "heisenberg.yaml"]),
       st.lists(st.tuples(st.sampled_from(OPTIONS), st.sampled_from(HOSTILE_VALUES)), min_size=1, max_size=4,
                unique_by=lambda o: o[0]))
def test_fuzzed_command_lines(tmp_path_factory, capsys, name, options):
    folder = tmp_path_factory.mktemp("cli")
    args, request = [], {}
    for option, value in options:
        if option == "--fixed-segments":
            args.append(option)
            continue
        args += [option, value]
        if option in ("--goal", "--start", "--path") and "=" in value and ":" not in value:
            key = option[2:]
            request[key] = dict(part.split("=", 1) for part in value.split(","))
    if "goal" not in request and "path" not in request:
        args += ["--goal", "y=0.3"] if not any(o in ("--goal", "--path") for o, _ in options) else []
        request.setdefault("goal", {"y": 0.3})
    if "path" in request:
        request.pop("goal", None)
    started = time.process_time()
    code, _, err = cli(capsys, "plan", ROBOTS / name, *args, "--no-plots", "--out", folder / "out")
    _judge(code, err, ROBOTS / name, folder, request, time.process_time() - started)


def test_an_order_whose_algebra_is_too_large_is_refused(tmp_path, capsys):
    text = (ROBOTS / "quadruped.yaml").read_text().replace("order: 2", "order: 7")
    robot = tmp_path / "q7.yaml"
    robot.write_text(text)
    code, _, err = cli(capsys, "plan", robot, "--goal", "x=0.2", "--no-plots", "--out", tmp_path / "out")
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "dimension 3304" in err and "lower the order" in err and "q7.yaml" in err
    code, _, err = cli(capsys, "plan", ROBOTS / "quadruped.yaml", "--goal", "x=0.2", "--order", "7", "--no-plots",
                       "--out", tmp_path / "out2")
    assert code == 2 and "lower the order" in err


# ---- fuzz: jobs files a user might write (an unquoted goal once lost its y without a word) --------
JOB_CELLS = ["", "x=0.2", "y=0.3", "x=0.2,y=0.1", '"x=0.2,y=0.1"', "theta=pi/8", "parallel_park", "nope", "2",
             "0", "-1", "auto", "9", "1e-9", "1e-300", "nan", "blocks", "rapid:2", "exact", "smooth", "effort",
             "x=cos(2*pi*t),y=t", "q=1", "x=1e200", "__import__('os')", "²", "a b", "../up", "results.csv",
             "unicycle.yaml", "x" * 400]
JOB_FIELDS = ["task", "start", "path", "segments", "order", "tol", "switching", "profile", "optimize", "goal", "colour"]


@settings(max_examples=int(os.environ.get("FUZZ_EXAMPLES", 15)), deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(st.lists(st.sampled_from(JOB_FIELDS), min_size=0, max_size=4), st.integers(1, 4), st.data())
def test_fuzzed_jobs_files(tmp_path_factory, capsys, columns, count, data):
    """A jobs CSV of random columns and cells (some unquoted, with commas) ends with results for
    every job or one line naming the jobs file; no internal error; every job reported ok replays
    to the goal its own summary states, within tol."""
    folder = tmp_path_factory.mktemp("jobs")
    (folder / "unicycle.yaml").write_text((ROBOTS / "unicycle.yaml").read_text())
    header = ["id", "robot", "goal"] + [c for c in columns if c not in ("id", "robot", "goal")]
    lines = [",".join(header)]
    for k in range(count):  # a goal, mostly one cell per column, sometimes one too few or too many
        width = len(header) - 3 + data.draw(st.sampled_from([0, 0, 0, 0, -1, 1]))
        goal = data.draw(st.sampled_from(["y=0.3", "x=0.2", '"x=0.2,y=0.1"', "theta=pi/8", "", "x=0.2,y=0.1"]))
        cells = data.draw(st.lists(st.sampled_from(JOB_CELLS), min_size=max(0, width), max_size=max(0, width)))
        lines.append(",".join([f"j{k}", "unicycle.yaml", goal] + cells))
    (folder / "jobs.csv").write_text("\n".join(lines) + "\n")
    started = time.perf_counter()
    code, out, err = cli(capsys, "batch", folder / "jobs.csv", "--out", folder / "out", "--no-plots", "--jobs", "1")
    assert time.perf_counter() - started < 4 * CASE_SECONDS
    assert code in (0, 1, 2), err
    assert "Traceback" not in err + out and "internal error" not in err + out and "Warning" not in err, err + out
    if code == 2:
        assert len(err.strip().splitlines()) == 1 and "jobs.csv" in err, err
        return
    import csv
    from conftest import replayed_error

    with open(folder / "out" / "results.csv", newline="") as f:
        results = list(csv.DictReader(f))
    assert [r["id"] for r in results] == [f"j{k}" for k in range(count)]
    for r in results:
        assert r["status"] in ("ok", "not-converged", "failed") and "internal error" not in r["message"], r
        if r["status"] == "ok":
            summary = json.loads((folder / "out" / r["id"] / "summary.json").read_text())
            _, error, _ = replayed_error(folder / "out" / r["id"], folder / "unicycle.yaml", summary["parameters"],
                                         start=summary["start"], **({"path": summary["path"]} if summary["path"]
                                                                     else {"goal": summary["goal"]}))
            assert error <= summary["tol"] * 1.01 + 1e-9, (r, error)
