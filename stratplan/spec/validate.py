"""Checks shared by every section of a robot file: keys, names, numbers and expressions, each error
naming the file, line and column, what is wrong and how to fix it."""
from __future__ import annotations

import difflib
import math

from ..errors import SpecError
from .expressions import excerpt as cut
from .expressions import kind, parse_expression, validate_name
from .yaml_nodes import LocatedList, LocatedMap

__all__ = ["Validator", "kind", "excerpt", "PATH_VARIABLE", "RESERVED_COLUMNS", "MAX_ORDER", "split_by_yaml"]

#: the path variable of task paths
PATH_VARIABLE = "t"
#: output column names no robot name may take
RESERVED_COLUMNS = {"segment", "move", "stratum", "t_start", "duration", "t"}
MAX_ORDER = 8
#: why an expression's parentheses do not balance in a robot file, most of the time
SPLIT_HINT = ("parentheses do not balance: a comma inside a call, as in atan2(y, x), ends an item of a YAML "
              "list [a, b] or mapping {x: a, y: b}, so quote the expression that holds it: \"atan2(y, x)\"")


def split_by_yaml(*values) -> bool:
    """Whether one of the values is text whose parentheses do not balance: an expression that YAML's
    flow list or mapping cut at a comma inside a call."""
    return any(isinstance(v, str) and v.count("(") != v.count(")") for v in values)


class Validator:
    """Validation helpers bound to one file (``source``); each raises a located SpecError."""

    def __init__(self, source: str):
        self.source = source

    def err(self, message, mark=None):
        line, col = mark if mark else (None, None)
        return SpecError(message, self.source, line, col)

    def check_keys(self, mapping, allowed: dict, where: str):
        for key in mapping:
            if key not in allowed:
                close = difflib.get_close_matches(key, list(allowed), n=1)
                hint = f"; did you mean {close[0]!r}?" if close else f"; allowed keys: {', '.join(allowed)}"
                raise self.err(f"unknown key {key!r} in {where}{hint}", mapping.key_marks[key])
        for key, required in allowed.items():
            if required and key not in mapping:
                raise self.err(f"{where} is missing the required key {key!r}", mapping.mark)

    def member(self, name, allowed, mark, message, listing=None):
        """Raise ``message`` with a "did you mean" hint (else the list of allowed names) unless
        ``name`` is in ``allowed``."""
        if name in allowed:
            return name
        close = difflib.get_close_matches(str(name)[:100], list(allowed), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else (f" ({listing}: {', '.join(allowed)})" if listing else "")
        raise self.err(message + hint, mark)

    def mapping(self, value, mark, what):
        if not isinstance(value, LocatedMap):
            raise self.err(f"{what} must be a mapping (key: value), got {kind(value)}", mark)
        return value

    def sequence(self, value, mark, what):
        if not isinstance(value, LocatedList):
            raise self.err(f"{what} must be a list, got {kind(value)}", mark)
        return value

    def name(self, value, mark, what):
        try:
            return validate_name(value, what)
        except SpecError as exc:
            raise self.err(exc.message, mark) from None

    def expr(self, value, symbols, mark, what):
        try:
            return parse_expression(value, symbols)
        except SpecError as exc:
            hint = f"; its {SPLIT_HINT}" if split_by_yaml(value) else ""
            raise self.err(f"{what}: {exc.message}{hint}", mark) from None

    def integer(self, value, mark, what, low=1, high=None):
        if isinstance(value, bool) or not isinstance(value, int) or value < low or (high and value > high):
            rng = f"between {low} and {high}" if high else f"at least {low}"
            raise self.err(f"{what} must be an integer {rng}, got {excerpt(value)}", mark)
        return value

    def number(self, value, mark, what) -> float:
        """A finite number; YAML reads some numbers as text (``1e-6``, a YAML 1.1 rule), so a string
        that is a number is one too."""
        if isinstance(value, str):
            try:
                value = float(value.strip())
            except ValueError:
                pass
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self.err(f"{what} must be a finite number, got {excerpt(value)}", mark)
        return float(value)

    def positive(self, value, mark, what):
        v = self.number(value, mark, what)
        if not v > 0:
            raise self.err(f"{what} must be a positive number, got {excerpt(value)}", mark)
        return v

    def boolean(self, value, mark, what) -> bool:
        if not isinstance(value, bool):
            raise self.err(f"{what} must be true or false, got {excerpt(value)}", mark)
        return value


def excerpt(value, limit: int = 60) -> str:
    """A value as quoted in a message: its repr, cut to a short excerpt."""
    return cut(repr(value), limit)
