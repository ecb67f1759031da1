"""Robot files (spec.reader): errors that name file, line and column."""
import pytest
from stratplan import SpecError
from stratplan.model import build_robot
from stratplan.spec import parse_spec

GOOD = """name: toy
parameters: {k: 2}
state: [x, y, z]
strata:
  - name: smooth
    fields:
      u1: [1, 0, -y]
      u2: {y: 1, z: k*x}
"""


def err(text):
    with pytest.raises(SpecError) as exc:
        build_robot(parse_spec(text, "robot.yaml"))
    return str(exc.value)


def test_good_file_loads_with_both_field_forms():
    robot = build_robot(parse_spec(GOOD, "robot.yaml"))
    x, y, z = robot.x
    assert list(robot.strata[0].fields[1]) == [0, 1, 2 * x]
    assert robot.inputs == ("u1", "u2")


@pytest.mark.parametrize("old, new, message, where", [
    ("u1: [1, 0, -y]", "u1: [1, 0]", "has 2 components but the state has 3", "robot.yaml:7:11"),
    ("z: k*x", "z: k*w", "unknown name 'w'", "robot.yaml:8:21"),
    ("z: k*x", "q: k*x", "'q', which is not a state coordinate", "robot.yaml:8:18"),
    ("name: toy", "nam: toy", "did you mean 'name'", "robot.yaml:1:1"),
    ("{k: 2}", "{k: two}", "parameter 'k': unknown name 'two'", "robot.yaml:2:17"),
    ("{k: 2}", "{k: [2]}", "parameter 'k' must be a number or a constant expression", "robot.yaml:2:17"),
    ("state: [x, y, z]", "state: [x, y, x]", "listed twice", "robot.yaml:3:15"),
    ("state: [x, y, z]", "state: [x, y, 'z-1']", "invalid state name", "robot.yaml:3:15"),
    ("state: [x, y, z]", "state: [x, y, lambda]", "Python keyword", "robot.yaml:3:15"),
    ("u1: [1, 0, -y]", "u1: [1, 0, -y]\n      u1: [0, 0, 1]", "duplicate key 'u1'", "robot.yaml:8:7"),
    ("u1: [1, 0, -y]", "u1: [1, 0, 'x.__class__']", "Attribute is not allowed", "robot.yaml:7:18"),
    ("    fields:", "    contacts: [A]\n    fields:", "unknown contact 'A'", "robot.yaml:6:16"),
    ("strata:", "strata: [\n", "YAML syntax error", "robot.yaml:"),
])
def test_errors_name_file_line_and_column(old, new, message, where):
    assert old in GOOD
    text = err(GOOD.replace(old, new, 1))
    assert message in text and text.startswith(where), text


@pytest.mark.parametrize("old, new, message, where, quoted_reads", [
    ("u1: [1, 0, -y]", "u1: [1, 0, atan2(y, x)]", "has 4 components but the state has 3 (x, y, z); some components' "
     "parentheses do not balance", "robot.yaml:7:11", True),
    ("u1: [1, 0, -y]", "u1: [1, atan2(y, x)]", "component y: syntax error", "robot.yaml:7:15", False),
    ("u2: {y: 1, z: k*x}", "u2: {z: atan2(y, x), y: 1}", "component z: syntax error", "robot.yaml:8:15", True),
])
def test_a_comma_inside_a_call_in_a_yaml_list_says_to_quote(old, new, message, where, quoted_reads):
    """(stop 34) In [0, atan2(y, x)] YAML ends an item at the comma inside the call. The error said
    only "4 components" or "syntax error in 'atan2(y'", and a user reads the file without seeing why.
    It now names the split and the fix; the quoted form reads as meant."""
    text = err(GOOD.replace(old, new, 1))
    assert message in text and text.startswith(where), text
    assert 'quote the expression that holds it: "atan2(y, x)"' in text
    quoted = GOOD.replace(old, new.replace("atan2(y, x)", '"atan2(y, x)"'), 1)
    if quoted_reads:
        build_robot(parse_spec(quoted, "robot.yaml"), cache=False)
    else:
        assert "has 2 components" in err(quoted)
    balanced = err(GOOD.replace("-y]", "'sin(y) +']", 1))
    assert "syntax error" in balanced and "parentheses" not in balanced


def test_pythons_and_numpys_names_of_the_functions_are_the_same_functions():
    """(stop 34) 'abs(x)' was refused ("call of 'abs' is not allowed ... Abs"): a researcher writes
    Python's or numpy's names. They now build the same sympy objects as Abs, asin, ... ."""
    import sympy

    def field(text):
        robot = build_robot(parse_spec(GOOD.replace("-y]", f"'{text}']"), "robot.yaml"), cache=False)
        return robot.strata[0].fields[0][2]

    for alias, name in [("abs", "Abs"), ("arcsin", "asin"), ("arccos", "acos"), ("arctan", "atan")]:
        assert field(f"{alias}(y/3)") == field(f"{name}(y/3)")
    assert field("arctan2(y, x)") == field("atan2(y, x)") == sympy.atan2(*sympy.symbols("y x", real=True))


def test_not_a_mapping_and_empty():
    assert "must be a mapping" in err("- a\n- b\n")
    assert "empty" in err("")
    assert "give either 'strata'" in err("name: a\nstate: [x]\n")


def test_alias_bomb_is_refused():
    bomb = "a: &a [1,1,1,1,1,1,1,1,1]\n" + "".join(
        f"{chr(98 + i)}: &{chr(98 + i)} [*{chr(97 + i)},*{chr(97 + i)},*{chr(97 + i)},*{chr(97 + i)},*{chr(97 + i)},*{chr(97 + i)},*{chr(97 + i)},*{chr(97 + i)},*{chr(97 + i)}]\n"
        for i in range(8))
    assert "alias bomb" in err(bomb)


@pytest.mark.parametrize("written, value", [("1e-3", "1/1000"), ("-2E+2", "-200"), ("'0.25'", "1/4"), ("5.", "5")])
def test_a_parameter_in_exponent_notation_is_a_number(written, value):
    """(stop 23) YAML 1.1 reads 1e-3 (no dot) as text, and 'parameters: {k: 1e-3}' was refused with
    "parameter 'k' must be a number, got str '1e-3'". A decimal written as text is now the number."""
    import sympy

    robot = build_robot(parse_spec(GOOD.replace("{k: 2}", f"{{k: {written}}}"), "robot.yaml"), cache=False)
    assert robot.parameters["k"] == sympy.Rational(value)
    assert "parameter 'k'" in err(GOOD.replace("{k: 2}", "{k: '1e-3x'}"))
    assert "must be finite" in err(GOOD.replace("{k: 2}", "{k: 1e400}"))


@pytest.mark.parametrize("written, value", [("2*pi", lambda s: 2 * s.pi), ("sqrt(2)/2", lambda s: s.sqrt(2) / 2),
                                            ("-pi/8", lambda s: -s.pi / 8), ("3", lambda s: s.Integer(3))])
def test_a_parameter_may_be_a_constant_expression(written, value):
    """(stop 24) 'parameters: {L: 2*pi}' was refused ("must be a number, got str '2*pi'") although
    --param L=2*pi was accepted. A file's value is now parsed by the same whitelist, exactly."""
    import sympy

    robot = build_robot(parse_spec(GOOD.replace("{k: 2}", f"{{k: '{written}'}}"), "robot.yaml"), cache=False)
    assert robot.parameters["k"] == value(sympy)
    override = build_robot(parse_spec(GOOD, "robot.yaml"), {"k": written}, cache=False)
    assert override.parameters["k"] == robot.parameters["k"]


@pytest.mark.parametrize("written, message", [
    ("k*2", "unknown name 'k'"), ("x", "only the parameters listed before it, not the state"), ("1/0", "division by zero"),
    ("sqrt(-1)", "not a real number"), ("true", "got bool True"), ("null", "got nothing"),
    ("'__import__(\"os\")'", "parameter 'k'")])
def test_a_parameter_expression_names_nothing_and_is_real(written, message):
    text = err(GOOD.replace("{k: 2}", f"{{k: {written}}}"))
    assert message in text and text.startswith("robot.yaml:2:"), text


def test_per_leg_parameters_may_be_constant_expressions():
    from pathlib import Path

    here = Path(__file__).resolve().parents[1] / "robots" / "quadruped.yaml"
    text = here.read_text()
    assert "side: [1, -1, 1, -1]" in text
    robot = build_robot(parse_spec(text.replace("side: [1, -1, 1, -1]", "side: [cos(0), -1, 1, '-sqrt(1)']"),
                                   str(here)), cache=False)
    assert [robot.parameters[f"side_{leg}"] for leg in ("LF", "RF", "LH", "RH")] == [1, -1, 1, -1]
    with pytest.raises(SpecError, match="leg parameter 'side'.*unknown name 'w'"):
        build_robot(parse_spec(text.replace("side: [1, -1, 1, -1]", "side: [w, -1, 1, -1]"), str(here)))


def test_a_parameter_may_use_the_parameters_before_it():
    """(stop 24) 'half: L/2' is the rule of a derived parameter: it follows an override of L
    (--param L=8 gives half = 4) unless it is given itself; it may use only the parameters listed
    before it (no cycles, no state), and a rule that is not real with the values given is refused."""
    import sympy

    text = GOOD.replace("{k: 2}", "{L: 2, half: L/2, k: sqrt(half)*pi}")
    spec = parse_spec(text, "robot.yaml")
    assert build_robot(spec, cache=False).parameters == {"L": 2, "half": 1, "k": sympy.pi}
    assert build_robot(spec, {"L": 8}, cache=False).parameters["k"] == 2 * sympy.pi
    assert build_robot(spec, {"L": 8, "half": "9"}, cache=False).parameters["k"] == 3 * sympy.pi
    from stratplan import UsageError

    with pytest.raises(UsageError, match=r"parameter 'k' = pi\*sqrt\(half\) is not a real number with half = -4"):
        build_robot(spec, {"L": -8}, cache=False)
    for bad, needle in [("{L: half, half: 1}", "unknown name 'half'"), ("{L: 2, k: L*x}", "not the state"),
                        ("{L: 0, k: 1/L}", "parameter 'k' = 1/L is undefined")]:
        message = err(GOOD.replace("{k: 2}", bad).replace("k*x", "x"))
        assert needle in message and message.startswith("robot.yaml:2:"), message


def located_tree(value):
    """A loaded document with every position, for comparing two parsers."""
    from stratplan.spec.yaml_nodes import LocatedList, LocatedMap

    if isinstance(value, LocatedMap):
        return ("map", value.mark, [(k, value.key_marks[k], value.value_marks[k], located_tree(v)) for k, v in value.items()])
    if isinstance(value, LocatedList):
        return ("list", value.mark, list(value.marks), [located_tree(v) for v in value])
    return (type(value).__name__, repr(value))


def test_libyamls_events_give_the_pure_python_parsers_values_and_positions(monkeypatch):
    """The loader composes libyaml's events (5 to 20 times faster than PyYAML's own scanner): every YAML
    file of the repository, and positions after non-ASCII text, must load to the same values at the
    same lines and columns as with PyYAML's pure-Python SafeLoader alone. A text libyaml refuses is
    read by the pure-Python parser, so what it accepted before is still accepted (goal:{x: 1}), and
    what both refuse keeps its message."""
    from pathlib import Path

    from stratplan.spec import yaml_nodes

    root = Path(__file__).resolve().parents[1]
    texts = [p.read_text() for p in sorted(root.glob("**/*.yaml")) if ".venv" not in p.parts]
    texts += ["é: [x, 1.5e-3]\nñ: {a: 'ü', b: ~}\n", "a: é\nb: [1, 2\n", "x: 'é' \n  y: 1\n", "a: &x [1]\nb: *x\n",
              "tasks:\n  park: {goal:{x3: 0.5}}\n", "parameters: {side:[1, -1]}\n", "a: b: c\n"]
    assert len(texts) > 20 and len(yaml_nodes.LOADERS) == 2  # PyYAML's wheels bundle libyaml

    def load(text):
        try:
            return located_tree(yaml_nodes.load_located(text, "f"))
        except SpecError as exc:
            return str(exc)
    faster = [load(t) for t in texts]
    assert yaml_nodes.load_located(texts[-3], "f") == {"tasks": {"park": {"goal": {"x3": 0.5}}}}  # libyaml refuses it
    assert "mapping values are not allowed here" in faster[-1]  # the pure-Python parser's words
    monkeypatch.setattr(yaml_nodes, "LOADERS", yaml_nodes.LOADERS[1:])
    assert faster == [load(t) for t in texts]


def test_a_text_with_a_lone_surrogate_is_an_input_error():
    """libyaml takes UTF-8: a text given to the API with a lone surrogate was a UnicodeEncodeError."""
    assert err(GOOD.replace("u1: [1, 0, -y]", "u1: [1, 0, -y\udcff]")).startswith("robot.yaml:7:20: unacceptable character #xdcff")


def test_the_robot_files_start_is_where_plans_and_checks_begin():
    """(stop 34) robots/fingers.yaml put its spread grasp in each task's start, so `plan --goal psi=1`
    began with every finger at one point of the rim (a degenerate grasp), ran the 30 s out at order
    4 and wrote no move. A robot file may now give `start:` (over its parameters): plans begin
    there unless a task's start or --start says otherwise, and check-controllability looks there
    unless --at says otherwise."""
    from stratplan import check_controllability
    from stratplan.planning.problem import resolve_problem

    text = GOOD.replace("strata:", "start: {x: k/4, z: -1}\nstrata:") + \
        "tasks:\n  t: {start: {z: 2}, goal: {y: 1}}\n"
    robot = build_robot(parse_spec(text, "robot.yaml"), cache=False)
    assert list(resolve_problem(robot, goal={"y": 1}).start) == [0.5, 0.0, -1.0]
    assert list(resolve_problem(robot, "t").start) == [0.5, 0.0, 2.0]  # the task's start over the file's
    assert list(resolve_problem(robot, "t", start={"x": 3}).start) == [3.0, 0.0, 2.0]  # and --start over both
    other = build_robot(parse_spec(text, "robot.yaml"), {"k": 8}, cache=False)
    assert list(resolve_problem(other, goal={"y": 1}).start) == [2.0, 0.0, -1.0]  # with the override's value
    assert check_controllability(robot).point == {"x": 0.5, "y": 0.0, "z": -1.0}
    assert check_controllability(robot, at={"z": 0}).point == {"x": 0.5, "y": 0.0, "z": 0.0}
    text = err(GOOD.replace("strata:", "start: {w: 1}\nstrata:"))
    assert text.startswith("robot.yaml:4:9: start: 'w' is not a state coordinate"), text
    with pytest.raises(SpecError, match="start of x: .* not a finite real number"):
        resolve_problem(build_robot(parse_spec(GOOD.replace("strata:", "start: {x: 1/k}\nstrata:"), "robot.yaml"),
                                    {"k": 0}, cache=False), goal={"y": 1})
