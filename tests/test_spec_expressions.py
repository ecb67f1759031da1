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
