"""Safe parsing of the expressions in robot files and on the command line.

Expressions are parsed with :mod:`ast` and a whitelist, and sympy objects are built directly from the
syntax tree: no text ever reaches ``eval``, ``exec``, ``sympify`` or ``parse_expr``. Allowed: numbers,
declared names, ``pi``, ``E``, ``+ - * / **``, unary minus and plus, and calls of the functions in
:data:`FUNCTIONS` with positional arguments.
"""
from __future__ import annotations

import ast
import builtins
import keyword
import math
import re
from fractions import Fraction

import sympy

from ..errors import SpecError

__all__ = ["FUNCTIONS", "CONSTANTS", "parse_expression", "validate_name", "to_number",
           "MAX_EXPRESSION_LENGTH"]

FUNCTIONS = {
    "sin": (sympy.sin, 1), "cos": (sympy.cos, 1), "tan": (sympy.tan, 1),
    "asin": (sympy.asin, 1), "acos": (sympy.acos, 1), "atan": (sympy.atan, 1),
    "atan2": (sympy.atan2, 2), "sinh": (sympy.sinh, 1), "cosh": (sympy.cosh, 1),
    "tanh": (sympy.tanh, 1), "exp": (sympy.exp, 1), "log": (sympy.log, 1),
    "sqrt": (sympy.sqrt, 1), "Abs": (sympy.Abs, 1), "sign": (sympy.sign, 1),
}
CONSTANTS = {"pi": sympy.pi, "E": sympy.E}
RESERVED = set(FUNCTIONS) | set(CONSTANTS)

MAX_EXPRESSION_LENGTH = 2000
MAX_NODES = 400
MAX_DEPTH = 40
MAX_EXPONENT = 64
MAX_POWER_NESTING = 3

_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")
_BUILTINS = {n for n in dir(builtins) if not n.startswith("_")} | {"numpy", "math", "sympy", "mpmath"}


def validate_name(name, what: str = "name") -> str:
    """Check that ``name`` may become a symbol; return it or raise :class:`SpecError`."""
    if not isinstance(name, str) or not _NAME.match(name):
        raise SpecError(f"invalid {what} {name!r}: use a letter followed by letters, digits or '_'")
    if keyword.iskeyword(name) or keyword.issoftkeyword(name):
        raise SpecError(f"invalid {what} {name!r}: it is a Python keyword; choose another name")
    if name in RESERVED or name in _BUILTINS:
        raise SpecError(f"invalid {what} {name!r}: it is the name of a function or constant; choose another name")
    if name.startswith("_") or len(name) > 64:
        raise SpecError(f"invalid {what} {name!r}: at most 64 characters")
    return name


def to_number(value, what: str = "value") -> sympy.Rational | sympy.Float:
    """An exact sympy number from a YAML/CLI int or float (bool is refused)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SpecError(f"{what} must be a number, got {type(value).__name__} {value!r}")
    if isinstance(value, float) and not math.isfinite(value):
        raise SpecError(f"{what} must be finite, got {value!r}")
    if isinstance(value, int):
        return sympy.Integer(value)
    f = Fraction(repr(value))  # the decimal the user wrote, exactly
    return sympy.Rational(f.numerator, f.denominator)


class _Builder:
    def __init__(self, symbols: dict, text: str):
        self.symbols = symbols
        self.text = text
        self.nodes = 0

    def fail(self, node, message):
        col = getattr(node, "col_offset", None)
        at = f" at character {col + 1}" if col is not None else ""
        raise SpecError(f"{message}{at} of expression {self.text!r}")

    def build(self, node, depth=0, pow_nesting=0):
        self.nodes += 1
        if self.nodes > MAX_NODES:
            self.fail(node, f"expression is too large (more than {MAX_NODES} terms); split it or simplify it")
        if depth > MAX_DEPTH:
            self.fail(node, f"expression is nested too deeply (more than {MAX_DEPTH} levels)")
        if isinstance(node, ast.Expression):
            return self.build(node.body, depth + 1, pow_nesting)
        if isinstance(node, ast.Constant):
            v = node.value
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                self.fail(node, f"only numbers are allowed as constants, not {type(v).__name__}")
            if isinstance(v, int) and abs(v) > 10**15:
                self.fail(node, "integer constant is too large")
            return to_number(v, "constant")
        if isinstance(node, ast.Name):
            if node.id in self.symbols:
                return self.symbols[node.id]
            if node.id in CONSTANTS:
                return CONSTANTS[node.id]
            if node.id in FUNCTIONS:
                self.fail(node, f"function {node.id!r} used without arguments")
            known = ", ".join(sorted(self.symbols)) or "none"
            self.fail(node, f"unknown name {node.id!r} (declared names: {known})")
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            operand = self.build(node.operand, depth + 1, pow_nesting)
            return -operand if isinstance(node.op, ast.USub) else operand
        if isinstance(node, ast.BinOp):
            ops = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**"}
            op = ops.get(type(node.op))
            if op is None:
                self.fail(node, "operator not allowed (use + - * / **)")
            nest = pow_nesting + (op == "**")
            if nest > MAX_POWER_NESTING:
                self.fail(node, f"powers nested more than {MAX_POWER_NESTING} deep")
            left = self.build(node.left, depth + 1, nest)
            right = self.build(node.right, depth + 1, nest)
            if op == "+":
                return left + right
            if op == "-":
                return left - right
            if op == "*":
                return left * right
            if op == "/":
                if right == 0:
                    self.fail(node, "division by zero")
                return left / right
            if right.is_number and abs(float(right)) > MAX_EXPONENT:
                self.fail(node, f"exponent {right} is too large (at most {MAX_EXPONENT})")
            return left**right
        if isinstance(node, ast.Call):
            if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS:
                name = node.func.id if isinstance(node.func, ast.Name) else "this"
                self.fail(node, f"call of {name!r} is not allowed (allowed: {', '.join(FUNCTIONS)})")
            if node.keywords:
                self.fail(node, "keyword arguments are not allowed")
            func, arity = FUNCTIONS[node.func.id]
            if len(node.args) != arity or any(isinstance(a, ast.Starred) for a in node.args):
                self.fail(node, f"{node.func.id} takes {arity} argument(s)")
            args = [self.build(a, depth + 1, pow_nesting) for a in node.args]
            return func(*args)
        self.fail(node, f"{type(node).__name__} is not allowed in an expression")


def parse_expression(value, symbols: dict) -> sympy.Expr:
    """sympy expression for a number or a string, over the given name -> symbol mapping.

    Raises :class:`SpecError` (without location; callers add the file position).
    """
    if isinstance(value, bool):
        raise SpecError(f"expected a number or an expression, got {value!r}")
    if isinstance(value, (int, float)):
        return to_number(value, "constant")
    if not isinstance(value, str):
        raise SpecError(f"expected a number or an expression string, got {type(value).__name__}")
    text = value.strip()
    if not text:
        raise SpecError("empty expression")
    if len(text) > MAX_EXPRESSION_LENGTH:
        raise SpecError(f"expression is {len(text)} characters long (at most {MAX_EXPRESSION_LENGTH})")
    try:
        tree = ast.parse(text, mode="eval")
    except SyntaxError as exc:
        col = f" at character {exc.offset}" if exc.offset else ""
        raise SpecError(f"syntax error{col} in expression {text!r}") from None
    except (ValueError, MemoryError, RecursionError):
        raise SpecError(f"cannot parse expression {text!r}") from None
    result = _Builder(symbols, text).build(tree)
    if result.has(sympy.zoo, sympy.nan, sympy.oo, -sympy.oo):
        raise SpecError(f"expression {text!r} is undefined (division by zero or infinity)")
    return result
