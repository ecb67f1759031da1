"""Numeric functions compiled from sympy expressions, once per robot: ``lambdify`` into numpy code,
the symbols renamed so that generated code never meets a user's name."""
from __future__ import annotations

from functools import lru_cache

import numpy as np
import sympy

__all__ = ["compile_vector", "compile_rows"]

#: what compiled code sees: numpy's own namespace (``modules="numpy"`` would star-import numpy,
#: loading its lazy submodules, numpy.testing among them: 0.1 s of every run); the same printer, the
#: same code and the same functions
_NUMPY = [{"numpy": np}, np]
#: exact numbers larger than this are printed as floats (inf beyond double range): Python refuses to
#: multiply a float by an integer literal past 1.8e308 (OverflowError), as the brackets of a field
#: written with 1e300 in it would ask; a float gives inf, which the rank tests report
_DOUBLE_RANGE = sympy.Integer(10) ** 300


#: integers this large are printed as floats too: numpy's functions refuse a Python int past int64
#: (``sin(100000000000000000000)``, an unevaluated sin(1e20), raised TypeError)
_INT64 = sympy.Integer(2) ** 63


def _in_double_range(body):
    """``body`` (a sympy object) with its exact numbers beyond :data:`_DOUBLE_RANGE`, and its
    integers beyond int64, made floats (the same doubles Python would round them to)."""
    huge = {a: sympy.Float(a) for a in body.atoms(sympy.Rational)
            if abs(a) > _DOUBLE_RANGE or (a.is_Integer and abs(a) >= _INT64)}
    return body.xreplace(huge) if huge else body


@lru_cache(maxsize=1024)
def _lambdified(arguments: tuple, packed: bool, body, flat: bool, cse: bool):
    """``lambdify`` of ``body`` (an ImmutableMatrix, or a tuple of expressions) in the renamed
    ``arguments``, remembered for the process: the strata of a walker share most of their fields
    (the octopod's 37 strata asked 186 compilations of 119 distinct bodies), and the code printed
    for equal bodies is the same code (a sweep of a parameter shares the bodies it leaves alone: 60
    hexapods of other leg lengths planned in 14 s instead of 18). At most 1024 kept, about 20 kB
    each. ``packed``: the function takes the ``arguments`` as one list
    (``f(x)``), else one each (``f(*rows)``); ``flat``: it returns a list, not the matrix."""
    args = [list(arguments)] if packed else list(arguments)
    return sympy.lambdify(args, list(body) if flat else body, modules=_NUMPY, cse=cse, dummify=False)


def compile_vector(exprs, symbols, cse: bool = True):
    """Numeric function x -> np.ndarray for a list (or Matrix) of sympy expressions.

    Compiled on first use (many compiled functions are never called). The symbols are renamed
    ``_x0, _x1, ...`` first: the names of a robot file cannot begin with an underscore, so the
    generated code never meets a user's name. ``f.many(X)`` evaluates at the rows of X at once.
    ``cse=False`` compiles faster and evaluates slower: for functions called a few times."""
    if not isinstance(exprs, sympy.MatrixBase):  # strict: never a string (Matrix would parse it as code)
        exprs = [sympy.sympify(e, strict=True) for e in exprs]
    matrix = sympy.Matrix(exprs)
    shape = matrix.shape
    compiled = {}

    def code(kind):
        if kind not in compiled:
            dummies = [sympy.Symbol(f"_x{i}") for i in range(len(symbols))]
            body = sympy.ImmutableMatrix(_in_double_range(matrix.xreplace(dict(zip(symbols, dummies)))))
            compiled[kind] = _lambdified(tuple(dummies), True, body, kind != "matrix", cse)
        return compiled[kind]

    def evaluate(x):
        return np.asarray(code("matrix")(x), dtype=float).reshape(shape)

    def many(X):
        """Values at the rows of X: an array of shape (len(X),) + shape."""
        X = np.asarray(X, dtype=float)
        out = np.empty((X.shape[0], len(matrix)))
        for j, value in enumerate(code("flat")(X.T)):
            out[:, j] = value
        return out.reshape((X.shape[0],) + shape)

    def rows(XT):
        """The raw values at the columns of XT (one coordinate per row): a list with an array (or a
        number, for a constant) per component; the cheapest call, for inner loops."""
        return code("flat")(XT)

    evaluate.many = many
    evaluate.rows = rows
    return evaluate


def compile_rows(exprs, symbols):
    """A function of one array per symbol (``f(*rows)``) giving a list with one array (or number)
    per expression: the cheapest call, for the inner loops of :mod:`.flows`. Symbols are renamed
    ``_a0, _a1, ...`` first, as in :func:`compile_vector`."""
    dummies = [sympy.Symbol(f"_a{i}") for i in range(len(symbols))]
    # strict: sympy objects and numbers only, never a string (a string would be parsed as code)
    body = tuple(_in_double_range(sympy.sympify(e, strict=True).xreplace(dict(zip(symbols, dummies)))) for e in exprs)
    return _lambdified(tuple(dummies), False, body, True, True)
