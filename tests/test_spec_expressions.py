"""Expressions (spec.expressions): parsed with a whitelist, hostile text refused."""
import pytest
import sympy
from stratplan import SpecError
from stratplan.spec.expressions import parse_expression


@pytest.mark.parametrize("text", [
    "__import__('os').system('echo hacked')", "().__class__.__bases__[0].__subclasses__()", "lambda: 1",
    "[c for c in ()]", "f'{1}'", "cos(x=1)", "exec('1')", "eval('1')", "open('/etc/passwd')",
    "x if x else x", "x[0]", "x and x", "x == x", "{}", "'a' * 3", "9**9**9**9", "x @ x",
])
def test_hostile_expressions_are_rejected(text):
    with pytest.raises(SpecError):
        parse_expression(text, {"x": sympy.Symbol("x")})


def test_a_name_that_is_not_ascii_says_so():
    """θ is a letter, so "use a letter followed by ..." did not tell a user what was wrong."""
    from stratplan.spec.expressions import validate_name

    with pytest.raises(SpecError, match=r"ASCII only: theta, not θ"):
        validate_name("θ", "state name")
    with pytest.raises(SpecError) as exc:
        validate_name("2x", "state name")
    assert "ASCII" not in str(exc.value)


@pytest.mark.parametrize("value, got", [([1], "got a list"), ({"a": 1}, "got a mapping"), (None, "got nothing"),
                                        (1j, "got complex")])
def test_a_value_that_is_not_an_expression_is_named_in_plain_words(value, got):
    """A field component written [1] said "got LocatedList" (the reader's own class)."""
    from stratplan.spec.reader import parse_spec

    with pytest.raises(SpecError, match=got):
        parse_expression(value, {})
    if value is not None and not isinstance(value, complex):
        text = "name: u\nstate: [x, y]\nstrata:\n  - name: s\n    fields:\n      a: [%s, 0]\n      b: [0, 1]\n"
        with pytest.raises(SpecError, match=got) as exc:
            parse_spec(text % ("[1]" if isinstance(value, list) else "{a: 1}"))
        assert "Located" not in str(exc.value)
        with pytest.raises(SpecError, match=got) as exc:  # a parameter's value
            parse_spec(text.replace("name: u\n", "name: u\nparameters: {l: %s}\n" % ("[1]" if isinstance(value, list) else "{a: 1}"))
                       % "1")
        assert "Located" not in str(exc.value)


def test_two_argument_functions_keep_their_order():
    """atan2(y, x) is the angle of (x, y): a parser that read its arguments right to left would turn
    every heading computed with it by a quarter turn and more (a mutant of the campaign that only an
    atan2 path of the CLI tests caught)."""
    import math

    import sympy

    y, x = sympy.Symbol("y", real=True), sympy.Symbol("x", real=True)
    e = parse_expression("atan2(y, x)", {"y": y, "x": x})
    assert float(e.subs({y: 1, x: -1})) == math.atan2(1, -1)
    assert float(parse_expression("atan2(1, 2)", {})) == math.atan2(1, 2)


def test_a_caret_is_a_power_that_binds_as_one():
    """(stop 30) A researcher writes ``(l + d)^2``, as in sympy, MATLAB and papers. It was refused
    ('operator not allowed ... at character 1', the start of the expression, not the ``^``); it is a
    power now, binding tighter than ``*`` and ``/`` (Python's ``^`` would bind looser, and
    ``-m*(l + d)^2/I`` would be read as ``(-m*(l + d)) ^ (2/I)``), right-associative like ``**``."""
    m, l, d, big_i = sympy.symbols("m l d I")
    names = {"m": m, "l": l, "d": d, "I": big_i}
    assert parse_expression("-m*(l + d)^2/(I + m*(l + d)^2)", names) == -m * (l + d) ** 2 / (big_i + m * (l + d) ** 2)
    assert parse_expression("2^3^2", {}) == 512
    assert parse_expression("2^-1", {}) == sympy.Rational(1, 2)
    with pytest.raises(SpecError):
        parse_expression("9^9^9^9", {})


@pytest.mark.parametrize("text,where", [("x % 2", 3), ("(x + 1) // 2", 9), ("x^2 % 2", 5), ("x^^2", 3), ("x^ *2", 4)])
def test_an_error_names_the_character_the_user_wrote(text, where):
    """(stop 30) The position in an error is the user's character: the operator itself (not the start
    of its left operand), and counted in the text as written (``^``, not the ``**`` parsed)."""
    with pytest.raises(SpecError, match=rf"at character {where}\b"):
        parse_expression(text, {"x": sympy.Symbol("x")})


def test_a_robot_written_with_carets_plans_and_replays(tmp_path):
    """The hopper in flight (tests/robots/hopper.yaml) as the book writes it, with ^: planned, and
    replayed by the independent replay, which reads the file on its own."""
    from pathlib import Path

    from conftest import replayed_error
    from stratplan import load_robot, plan, write_outputs

    path = Path(__file__).resolve().parent / "robots" / "hopper.yaml"
    result = plan(load_robot(path, cache=False), task="reorient", tol=1e-10)
    assert result.converged
    write_outputs(result, tmp_path, plots=False)
    assert replayed_error(tmp_path, path, task="reorient")[1] < 1e-10


@pytest.mark.parametrize("text", ["1if x else 2", "2or x", "0x1for x"])
def test_a_number_run_into_a_keyword_is_a_syntax_error_in_one_line(text, capfd):
    """Python's SyntaxWarning ("invalid decimal literal") was printed a line before the error."""
    with pytest.raises(SpecError, match="syntax error"):
        parse_expression(text, {"x": sympy.Symbol("x")})
    assert capfd.readouterr().err == ""
