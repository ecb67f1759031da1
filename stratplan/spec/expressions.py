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
import numbers
import re
import warnings
from fractions import Fraction

import sympy

from ..errors import SpecError

__all__ = ["FUNCTIONS", "CONSTANTS", "parse_expression", "parse_real", "parameter_value", "validate_name", "kind", "names_infinity", "to_number", "number_problem",
           "excerpt", "MAX_EXPRESSION_LENGTH"]

FUNCTIONS = {
    "sin": (sympy.sin, 1), "cos": (sympy.cos, 1), "tan": (sympy.tan, 1),
    "asin": (sympy.asin, 1), "acos": (sympy.acos, 1), "atan": (sympy.atan, 1),
    "atan2": (sympy.atan2, 2), "sinh": (sympy.sinh, 1), "cosh": (sympy.cosh, 1),
    "tanh": (sympy.tanh, 1), "exp": (sympy.exp, 1), "log": (sympy.log, 1),
    "sqrt": (sympy.sqrt, 1), "Abs": (sympy.Abs, 1), "sign": (sympy.sign, 1),
}
#: other names of the same functions: Python's ``abs`` and numpy's ``arc...`` (the same sympy objects)
FUNCTIONS.update({"abs": FUNCTIONS["Abs"], "arcsin": FUNCTIONS["asin"], "arccos": FUNCTIONS["acos"],
                  "arctan": FUNCTIONS["atan"], "arctan2": FUNCTIONS["atan2"]})
CONSTANTS = {"pi": sympy.pi, "E": sympy.E}
RESERVED = set(FUNCTIONS) | set(CONSTANTS)

MAX_EXPRESSION_LENGTH = 2000
MAX_NODES = 400
MAX_DEPTH = 40
MAX_EXPONENT = 64
MAX_POWER_NESTING = 3

_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")
#: a decimal number written as text: YAML 1.1 reads ``1e-3`` (no dot) as a string
_DECIMAL = re.compile(r"\s*[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?\s*\Z")
_BUILTINS = {n for n in dir(builtins) if not n.startswith("_")} | {"numpy", "math", "sympy", "mpmath"}


#: the largest size of a number in a robot file (floats overflow a little above 1e308)
LARGEST_LOG10 = 300.0


def _log10_size(value) -> float:
    """log10 of |value| for a sympy number, without computing it as a float (it may be huge)."""
    v = abs(value.evalf(30))
    if v == 0:
        return -math.inf
    return float(sympy.log(v, 10).evalf(15))


def number_problem(value) -> str | None:
    """Why a sympy value that is a number cannot be used: not real, infinite or undefined, or larger
    than 1e300 in size; None when it can (and for expressions that are not numbers)."""
    if not getattr(value, "is_number", False):
        return None
    if value.has(sympy.zoo, sympy.nan, sympy.oo, -sympy.oo):
        return "is undefined (a division by zero, a pole, or an infinity)"
    try:
        c = complex(value.evalf(30))
    except (OverflowError, TypeError, ValueError):
        return f"is larger than 1e{LARGEST_LOG10:.0f}"
    if not (math.isfinite(c.real) and math.isfinite(c.imag)):
        return f"is larger than 1e{LARGEST_LOG10:.0f} or undefined"
    if abs(c.imag) > 1e-12 * max(1.0, abs(c.real)):
        return "is not a real number"
    if abs(c.real) > 10 ** LARGEST_LOG10:
        return f"is larger than 1e{LARGEST_LOG10:.0f}"
    return None


def excerpt(text, limit: int = 60) -> str:
    """A short excerpt of a (possibly long) text for a message."""
    text = str(text)
    return text if len(text) <= limit else text[:limit] + "..."


def validate_name(name, what: str = "name") -> str:
    """Check that ``name`` may become a symbol; return it or raise :class:`SpecError`."""
    if not isinstance(name, str) or not _NAME.match(name):
        hint = " (ASCII only: theta, not \u03b8)" if isinstance(name, str) and not name.isascii() else ""
        raise SpecError(f"invalid {what} {excerpt(repr(name))}: use a letter followed by letters, digits or '_'{hint}")
    if keyword.iskeyword(name) or keyword.issoftkeyword(name):
        raise SpecError(f"invalid {what} {name!r}: it is a Python keyword; choose another name")
    if name in RESERVED or name in _BUILTINS:
        raise SpecError(f"invalid {what} {name!r}: it is the name of a function or constant; choose another name")
    if name.startswith("_") or len(name) > 64:
        raise SpecError(f"invalid {what} {excerpt(repr(name))}: at most 64 characters")
    return name


def names_infinity(value) -> bool:
    """Whether a bound is written as infinity (-inf, .inf, oo): what a user writes for an open side."""
    if isinstance(value, float):
        return math.isinf(value)
    return isinstance(value, str) and value.strip().lstrip("+-").lower() in ("inf", "infinity", "oo")


def kind(value) -> str:
    """What a value from a file or the API is, in a user's words (never the reader's LocatedList)."""
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, (list, tuple)):
        return "a list"
    if value is None:
        return "nothing"
    return f"{type(value).__name__} {excerpt(repr(value))}"


def to_number(value, what: str = "value") -> sympy.Rational | sympy.Float:
    """An exact sympy number from a YAML/CLI int or float, or any real number of the API (numpy's
    int64 and float32 too; bool is refused), or a decimal written as text (YAML's ``1e-3``)."""
    if isinstance(value, str) and _DECIMAL.match(value):
        value = float(value)
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise SpecError(f"{what} must be a number, got {kind(value)}")
    if type(value) not in (int, float):  # numpy scalars (float64 too), Fraction: as the Python number they equal
        value = int(value) if isinstance(value, numbers.Integral) else float(value)
    if isinstance(value, float) and not math.isfinite(value):
        raise SpecError(f"{what} must be finite, got {value!r}")
    if isinstance(value, int):
        if abs(value) > 10 ** 300:
            raise SpecError(f"{what} is larger than 1e300")
        return sympy.Integer(value)
    f = Fraction(repr(value))  # the decimal the user wrote, exactly
    return sympy.Rational(f.numerator, f.denominator)


def _powers(text: str):
    """``text`` with each ``^`` written ``**`` (a power, as in sympy, MATLAB and papers; Python's
    ``^`` would bind looser than ``*``), and per character of the result the index of the character
    of ``text`` it comes from, for error positions."""
    source, origin = [], []
    for i, ch in enumerate(text):
        source.append("**" if ch == "^" else ch)
        origin.extend([i] * len(source[-1]))
    return "".join(source), origin + [len(text)]


class _Builder:
    def __init__(self, symbols: dict, text: str, source: str | None = None, origin=None):
        self.symbols = symbols
        self.text = text  # as the user wrote it
        self.source = text if source is None else source  # as parsed (``^`` written ``**``)
        self.origin = origin
        self.nodes = 0

    def position(self, offset: int) -> int:
        """The character (from 1) of the user's text at an offset into the parsed source."""
        return (offset if self.origin is None else self.origin[min(offset, len(self.origin) - 1)]) + 1

    def fail(self, node, message, offset=None):
        col = getattr(node, "col_offset", None) if offset is None else offset
        at = f" at character {self.position(col)}" if col is not None else ""
        raise SpecError(f"{message}{at} of expression {excerpt(self.text)!r}")

    def operator_offset(self, node) -> int | None:
        """Where a binary operator's symbol stands: the first character after its left operand (and
        any closing parentheses) in the parsed source."""
        end = getattr(node.left, "end_col_offset", None)
        if end is None:
            return None
        while end < len(self.source) and self.source[end] in " )":
            end += 1
        return end

    def checked(self, node, value):
        """A number computed from numbers must be real, finite and at most 1e300 in size."""
        problem = number_problem(value)
        if problem is not None:
            self.fail(node, f"the value {excerpt(str(value))} {problem}")
        return value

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
            return self.checked(node, to_number(v, "constant"))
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
                self.fail(node, "operator not allowed (use + - * / ** or ^)", self.operator_offset(node))
            nest = pow_nesting + (op == "**")
            if nest > MAX_POWER_NESTING:
                self.fail(node, f"powers nested more than {MAX_POWER_NESTING} deep")
            left = self.build(node.left, depth + 1, nest)
            right = self.build(node.right, depth + 1, nest)
            if op == "/" and right == 0:
                self.fail(node, "division by zero")
            if op == "**" and right.is_number:
                if number_problem(right) is not None or abs(float(right)) > MAX_EXPONENT:
                    self.fail(node, f"exponent {excerpt(str(right))} must be a real number of at most {MAX_EXPONENT}")
                if left.is_number and _log10_size(left) * float(right) > LARGEST_LOG10:
                    self.fail(node, f"this power is larger than 1e{LARGEST_LOG10:.0f}")
            value = {"+": sympy.Add, "-": lambda a, b: a - b, "*": sympy.Mul, "/": lambda a, b: a / b,
                     "**": sympy.Pow}[op](left, right)
            return self.checked(node, value)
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
            return self.checked(node, func(*args))
        self.fail(node, f"{type(node).__name__} is not allowed in an expression")


def parse_expression(value, symbols: dict) -> sympy.Expr:
    """sympy expression for a number or a string, over the given name -> symbol mapping.

    Raises :class:`SpecError` (without location; callers add the file position).
    """
    if isinstance(value, bool):
        raise SpecError(f"expected a number or an expression, got {excerpt(repr(value))}")
    if isinstance(value, numbers.Real):
        return to_number(value, "constant")
    if not isinstance(value, str):
        raise SpecError(f"expected a number or an expression string, got {kind(value)}")
    text = value.strip()
    if not text:
        raise SpecError("empty expression")
    if len(text) > MAX_EXPRESSION_LENGTH:
        raise SpecError(f"expression is {len(text)} characters long (at most {MAX_EXPRESSION_LENGTH})")
    source, origin = _powers(text)
    try:
        with warnings.catch_warnings():  # Python's SyntaxWarning ("invalid decimal literal" of 1if x) printed
            warnings.simplefilter("error", SyntaxWarning)  # a line before the error: a syntax error here
            tree = ast.parse(source, mode="eval")
    except SyntaxError as exc:
        col = f" at character {origin[min(exc.offset, len(origin)) - 1] + 1}" if exc.offset else ""
        raise SpecError(f"syntax error{col} in expression {excerpt(text)!r}") from None
    except (ValueError, MemoryError, RecursionError):
        raise SpecError(f"cannot parse expression {excerpt(text)!r}") from None
    result = _Builder(symbols, text, source, origin).build(tree)
    if result.has(sympy.zoo, sympy.nan, sympy.oo, -sympy.oo):
        raise SpecError(f"expression {excerpt(text)!r} is undefined (division by zero or infinity)")
    if result.has(sympy.I):
        raise SpecError(f"expression {excerpt(text)!r} is not real (it takes a root or a power of a negative number)")
    return result


def parse_real(value) -> sympy.Expr:
    """An exact real number from a number or an expression without names ("pi/8"), for --param,
    --at and parameter overrides; SpecError (without location) otherwise."""
    e = parse_expression(value, {})
    if not (e.is_number and e.is_real):
        raise SpecError(f"{value!r} is not a real number")
    return e


def parameter_value(value, what: str, earlier: dict | None = None) -> sympy.Expr:
    """A parameter's value (robot file, per-leg list, --param, API): a number, or an expression such
    as ``2*pi`` or ``sqrt(2)/2``, exact; in a robot file (``earlier``: name -> symbol of the
    parameters listed before it) also an expression over those (``L/2``), returned as it is.
    SpecError naming ``what`` otherwise."""
    if isinstance(value, bool) or not isinstance(value, (str, numbers.Real)):
        raise SpecError(f"{what} must be a number or a constant expression such as 2*pi, got {kind(value)}")
    if not isinstance(value, str) or _DECIMAL.match(value):
        return to_number(value, what)
    try:
        e = parse_expression(value, earlier or {})
    except SpecError as exc:
        hint = ""
        if exc.message.startswith("unknown name"):
            hint = (" (a parameter is a number or an expression of numbers, such as 2*pi: it cannot use another "
                    "parameter or the state)" if earlier is None else
                    " (a parameter may use only the parameters listed before it, not the state)")
        raise SpecError(f"{what}: {exc.message}{hint}") from None
    if not e.free_symbols and not (e.is_number and e.is_real):
        raise SpecError(f"{what}: {value!r} is not a real number")
    return e
