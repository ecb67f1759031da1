"""Compiled numeric functions (model.robot.compile_vector): the same numbers as sympy's own
``lambdify(modules="numpy")``, bit for bit, for every whitelisted function and its derivatives (the
outputs of every plan depend on it: they must not change with how the code is compiled)."""
import numpy as np
import pytest
import sympy

from stratplan.model.compile import compile_rows, compile_vector
from stratplan.spec.expressions import CONSTANTS, FUNCTIONS


def _whitelist(x, y):
    out = [c * x for c in CONSTANTS.values()] + [sympy.E ** x, x ** sympy.Rational(2, 3)]
    for name, (fn, arity) in FUNCTIONS.items():
        if name == "sign":
            out.append(fn(y) * x)  # its derivative is DiracDelta, refused before compiling
            continue
        out.append(fn(x / 3) if arity == 1 else fn(y, x))
    return out + [sympy.diff(e, v) for e in out for v in (x, y) if not sympy.diff(e, v).has(sympy.DiracDelta)]


def _reference(exprs, symbols, prefix, packed):
    """sympy's own lambdify on the numpy module, with the renaming and cse that compile_* use."""
    dummies = [sympy.Symbol(f"{prefix}{i}") for i in range(len(symbols))]
    body = [e.xreplace(dict(zip(symbols, dummies))) for e in exprs]
    return sympy.lambdify([dummies] if packed else dummies, body, modules="numpy", cse=True, dummify=False)


def test_compiled_functions_match_lambdify_bit_for_bit():
    x, y = sympy.symbols("x y", real=True)
    exprs = _whitelist(x, y)
    X = np.random.default_rng(3).uniform(-2, 2, size=(300, 2))
    with np.errstate(all="ignore"):
        mine = compile_vector(exprs, [x, y]).many(X).reshape(len(X), -1)
        ref = _reference(exprs, [x, y], "_x", True)(X.T)
        rows = compile_rows(exprs, [x, y])(X[:, 0], X[:, 1])
        ref_rows = _reference(exprs, [x, y], "_a", False)(X[:, 0], X[:, 1])
    for j, e in enumerate(exprs):
        def full(v):
            return np.broadcast_to(np.asarray(v, float), (len(X),))
        assert np.array_equal(mine[:, j], full(ref[j]), equal_nan=True), e
        assert np.array_equal(full(rows[j]), full(ref_rows[j]), equal_nan=True), e


def test_compiled_code_is_shared_only_between_equal_bodies():
    """Compiled code is remembered per body (the strata of a walker share their fields): the same
    expressions in other symbols get the same code, and expressions that sympy tells apart (an
    integer and a float, floats of other precisions, other functions) never share it."""
    from stratplan.model.compile import _lambdified

    a, b, c, d = sympy.symbols("a b c d")
    assert compile_rows([sympy.sin(a) * b], [a, b]) is compile_rows([sympy.sin(c) * d], [c, d])
    f, g = compile_vector([a ** 2, 3 * b], [a, b]), compile_vector([c ** 2, 3 * d], [c, d])
    f(np.array([1.0, 2.0]))
    hits = _lambdified.cache_info().hits
    g(np.array([1.0, 2.0]))
    assert _lambdified.cache_info().hits == hits + 1
    renamed = {a: sympy.Symbol("_a0"), b: sympy.Symbol("_a1")}
    variants = [2 * a, sympy.Float(2.0) * a, sympy.Float(2.0, 30) * a, a ** 2, a ** sympy.Float(2.0),
                sympy.sin(a), sympy.cos(a), sympy.sin(a) * b, sympy.sin(b) * a]
    codes = [compile_rows([e], [a, b]) for e in variants]
    assert len({id(code) for code in codes}) == len(variants)
    for e, code in zip(variants, codes):
        assert code is _lambdified(tuple(renamed.values()), False, (e.xreplace(renamed),), True, True)
        X = np.array([0.5, 3.0])
        assert code(*X)[0] == _reference([e], [a, b], "_a", False)(*X)[0], e


def test_compiled_code_leaves_numpy_alone():
    """The namespace handed to lambdify is copied: compiling adds nothing to the numpy module."""
    before = set(vars(np))
    x = sympy.Symbol("x")
    compile_vector([sympy.sin(x) + sympy.pi], [x])(np.array([0.5]))
    assert set(vars(np)) == before
    assert pytest.approx(np.sin(0.5) + np.pi) == compile_vector([sympy.sin(x) + sympy.pi], [x])(np.array([0.5]))[0, 0]


def test_a_function_of_an_integer_past_int64_compiles(tmp_path):
    """(stop 24) A field with sin(1e20) (kept unevaluated by sympy) or a parameter sin(1e300) ended in
    "internal error: TypeError: loop of ufunc does not support argument 0 of type int": lambdify
    printed the exact integer and numpy refuses a Python int past int64. Such integers are compiled
    as the doubles Python rounds them to."""
    from stratplan.model.compile import compile_rows

    x = sympy.Symbol("x")
    big = sympy.Integer(10) ** 20
    f = compile_vector([sympy.sin(big), sympy.log(big + 1) * x, 2 ** 63 * x], [x])
    np.testing.assert_array_equal(f(np.array([0.5])).ravel(), [np.sin(1e20), np.log(float(big + 1)) * 0.5, 2.0 ** 62])
    assert compile_rows([sympy.cos(big) * x], [x])(np.array([1.0, 2.0]))[0].tolist() == [np.cos(1e20), 2 * np.cos(1e20)]
    robot = tmp_path / "big.yaml"
    robot.write_text("name: big\nstate: [x, y, th]\nstrata:\n  - name: s\n    fields:\n      a: [cos(th), sin(th), 0]\n"
                     "      b: [0, 0, 'sin(1e20)*th + 1']\n")
    from stratplan import load_robot, plan
    from conftest import assert_replays

    result = plan(load_robot(robot, cache=False), goal={"y": 0.1}, tol=1e-9)
    assert result.converged and assert_replays(result, robot, goal={"y": 0.1}) <= 1e-9


def test_compiling_refuses_strings():
    """Only sympy objects and numbers are compiled: a string (which sympy would parse as code) is
    refused, in a list as in a row."""
    x = sympy.Symbol("x")
    with pytest.raises(sympy.SympifyError):
        compile_vector(["__import__('os').getpid()"], [x])
    with pytest.raises(sympy.SympifyError):
        compile_rows(["__import__('os').getpid()"], [x])
    assert compile_rows([x ** 2, 0, 1.5], [x])(3.0) == [9.0, 0, 1.5]
