"""Symbolic Lie brackets: antisymmetry, Jacobi, and the paper's hexapod brackets."""
import pytest
import sympy
from hypothesis import given, settings
from hypothesis import strategies as st
from stratplan.lie.brackets import is_zero_field, lie_bracket
from pathlib import Path

from stratplan.model import load_robot

ROBOTS = Path(__file__).resolve().parents[1] / "robots"

X = sympy.symbols("a b c", real=True)

coef = st.integers(-3, 3)
monomial = st.tuples(coef, st.integers(0, 2), st.integers(0, 2), st.integers(0, 1))


def poly(terms):
    a, b, c = X
    return sum(k * a ** i * b ** j * sympy.cos(c) ** l for k, i, j, l in terms)


field = st.lists(st.lists(monomial, max_size=3), min_size=3, max_size=3).map(lambda comps: sympy.Matrix([poly(t) for t in comps]))


@settings(max_examples=25, deadline=None)
@given(field, field, field)
def test_bracket_antisymmetry_and_jacobi(f, g, h):
    assert is_zero_field(lie_bracket(f, g, X) + lie_bracket(g, f, X), X)
    jac = (lie_bracket(f, lie_bracket(g, h, X), X) + lie_bracket(g, lie_bracket(h, f, X), X)
           + lie_bracket(h, lie_bracket(f, g, X), X))
    assert is_zero_field(jac, X)


@settings(max_examples=15, deadline=None)
@given(field, field, st.integers(-40, 40))
def test_the_zero_test_does_not_depend_on_the_fields_units(f, g, p):
    """(stop 26) The same fields in other units (times 10^p) have the same zero brackets: the zero
    test is relative. A cut at 1e-25 called a field 1e-30 long zero, and plan crashed on a robot
    whose every field it dropped."""
    k = sympy.Rational(10) ** p
    fk, gk = f * k, g * k
    assert is_zero_field(lie_bracket(fk, gk, X) + lie_bracket(gk, fk, X), X)
    assert is_zero_field(lie_bracket(fk, gk, X), X) == is_zero_field(lie_bracket(f, g, X), X)
    assert is_zero_field(fk, X) == is_zero_field(f, X)


def test_a_zero_that_does_not_simplify_is_zero_in_any_units():
    a, b, c = X
    zero = sympy.sin(a + b) - sympy.sin(a) * sympy.cos(b) - sympy.cos(a) * sympy.sin(b)
    for k in (sympy.Rational(1, 10 ** 30), 1, 10 ** 30):
        assert zero * k != 0 and is_zero_field(sympy.Matrix([zero * k, 0, 0]), X)
        assert not is_zero_field(sympy.Matrix([k * sympy.cos(c), 0, 0]), X)


def test_bracket_convention():
    """[f, g] = (dg/dx) f - (df/dx) g: for f = d/dx1 and g = x1 d/dx2 it is +d/dx2."""
    x1, x2 = sympy.symbols("x1 x2")
    assert lie_bracket(sympy.Matrix([1, 0]), sympy.Matrix([0, x1]), [x1, x2]) == sympy.Matrix([0, 1])


def test_hexapod_brackets_from_paper_and_errata(robots_dir):
    robot = load_robot(robots_dir / "hexapod.yaml", {"l": sympy.Symbol("l", positive=True)})
    x, y, theta = robot.x[:3]
    l = sympy.Symbol("l", positive=True)
    s12 = robot.stratum("S12")
    g1, g2 = s12.fields
    g3 = lie_bracket(g1, g2, robot.x)
    assert sympy.simplify(g3 - sympy.Matrix([-2 * l * sympy.sin(theta), 2 * l * sympy.cos(theta), 0, 0, 0, 0, 0])) == sympy.zeros(7, 1)
    g13 = lie_bracket(g1, g3, robot.x)
    g23 = lie_bracket(g2, g3, robot.x)
    want = -2 * l ** 2 * sympy.Matrix([sympy.cos(theta), sympy.sin(theta), 0, 0, 0, 0, 0])
    assert sympy.simplify(g13 - want) == sympy.zeros(7, 1)
    assert sympy.simplify(g23 + want) == sympy.zeros(7, 1)


def test_bracket_budgets_stop_a_blow_up(monkeypatch):
    """A bracket component over MAX_BRACKET_TERMS terms, or brackets running past the time budget,
    stop with a message naming the degree (made small here, so a real robot trips them)."""
    import pytest

    import stratplan.lie.brackets as brackets
    from stratplan import PlanningError, check_controllability

    robot = load_robot(ROBOTS / "car_trailer.yaml", cache=False)
    monkeypatch.setattr(brackets, "MAX_BRACKET_TERMS", 3)
    with pytest.raises(PlanningError, match="degree [0-9] of drive, steer grow too large"):
        check_controllability(robot)
    monkeypatch.setattr(brackets, "MAX_BRACKET_TERMS", 4000)
    monkeypatch.setattr(brackets, "BRACKET_BUDGET_SECONDS", 0.0)
    with pytest.raises(PlanningError, match="grow too large"):
        check_controllability(load_robot(ROBOTS / "car_trailer.yaml", cache=False))
    monkeypatch.setattr(brackets, "BRACKET_BUDGET_SECONDS", 300.0)
    assert check_controllability(load_robot(ROBOTS / "car_trailer.yaml", cache=False)).controllable


TEST_ROBOTS = Path(__file__).resolve().parent / "robots"


def test_brackets_of_rational_fields_are_refused_by_size_before_they_are_computed(monkeypatch):
    """(stop 34) The space arm's fields are rational in cos(q2): its brackets grow 4 times a degree in
    expression nodes but not in terms (395 terms at degree 8), so MAX_BRACKET_TERMS never tripped, and
    `plan --order 8` spent 136 s in the one sympy call of a degree-8 bracket (171 s in all, with a
    30 s time limit). A bracket whose operands exceed MAX_BRACKET_NODES is now refused before it is
    computed, naming the degree; a lower order is built as before."""
    import time

    import pytest

    import stratplan.lie.brackets as brackets
    from stratplan import PlanningError
    from stratplan.lie.brackets import HallFields

    robot = load_robot(TEST_ROBOTS / "space_arm.yaml", cache=False)
    s = robot.strata[0]
    hf = HallFields(s.fields, robot.x, 5, s.inputs)
    sizes = {d: max(hf.nodes(b.index) for b in hf.basis if b.degree == d) for d in range(1, 6)}
    assert sizes[1] < sizes[3] < sizes[5] and sizes[5] > 1000  # it grows with the degree
    monkeypatch.setattr(brackets, "MAX_BRACKET_NODES", sizes[5])
    started = time.perf_counter()
    with pytest.raises(PlanningError, match=r"degree 6 of joint1, joint2 grow too large \(a bracket's operands "
                                            r"have [0-9]+ expression nodes, more than [0-9]+\)"):
        HallFields(s.fields, robot.x, 6, s.inputs)
    assert time.perf_counter() - started < 30  # degree 5 again, and no degree-6 bracket (each about 2 s here)


def test_no_bracket_is_computed_past_the_preparation_deadline(monkeypatch):
    """(stop 34) The brackets stop at the bracket deadline (a plan's time limit, or PREPARATION_FLOOR
    seconds when that is later), with a message that says where; without a deadline they are built."""
    import time

    import pytest

    from stratplan import PlanningError, plan
    from stratplan.lie.brackets import HallFields, bracket_deadline
    from stratplan.planning import planner

    robot = load_robot(ROBOTS / "car_trailer.yaml", cache=False)
    s = robot.strata[0]
    with bracket_deadline(time.perf_counter() - 1.0):
        HallFields(s.fields, robot.x, 1, s.inputs)  # generators only: no bracket
        with pytest.raises(PlanningError, match=r"time limit ran out in the symbolic preparation, at the Lie brackets "
                                                r"of degree 2 of drive, steer \(2 of the 8 fields of order 4"):
            HallFields(s.fields, robot.x, 4, s.inputs)
    assert HallFields(s.fields, robot.x, 4, s.inputs).computed_degree == 4  # the deadline ended with the block
    monkeypatch.setattr(planner, "PREPARATION_FLOOR", 0.0)
    with pytest.raises(PlanningError, match="symbolic preparation.*raise --time-limit"):
        plan(load_robot(ROBOTS / "car_trailer.yaml", cache=False), task="sideways", time_limit=1e-9)
    monkeypatch.setattr(planner, "PREPARATION_FLOOR", 10.0)  # a short limit on the passes alone: an honest stop
    result = plan(load_robot(ROBOTS / "car_trailer.yaml", cache=False), task="sideways", time_limit=1e-9)
    assert not result.converged and "time limit" in result.stop["reason"]


def test_a_bracket_running_past_the_preparation_deadline_is_interrupted():
    """(stop 34) A check between brackets let one bracket run on past the deadline: fields of sqrt, log
    and atan (a random robot) took about 8 s a bracket at degree 3 here, and a plan limited to 10 s
    ran 40 s. A timer now interrupts the sympy call at the deadline (in the main thread)."""
    import time

    import pytest
    import sympy

    from stratplan import PlanningError
    from stratplan.lie.brackets import HallFields, bracket_deadline

    x, y, z = X3 = sympy.symbols("x y z", real=True)
    a = [-sympy.sin(x) * x * y + z + sympy.Rational(3, 10) / (2 + sympy.cos(x)),
         -y * sympy.sqrt(1 + x ** 2) + sympy.Rational(3, 10) * x * y * sympy.cos(y),
         -z * sympy.cos(y) + sympy.cos(y) * sympy.atan(z) + z]
    b = [-sympy.log(2 + y ** 2) ** 2 - sympy.sqrt(1 + x ** 2) * z, sympy.sqrt(1 + x ** 2), 0]
    ab = lie_bracket(sympy.Matrix(a), sympy.Matrix(b), X3)
    aab = lie_bracket(sympy.Matrix(a), ab, X3)  # [ab, aab] is one sympy call of 156 s here
    started = time.perf_counter()
    with bracket_deadline(started + 0.5):
        with pytest.raises(PlanningError, match="time limit ran out in the symbolic preparation, at the Lie "
                                                "brackets of degree 2 of ab, aab"):
            HallFields([ab, aab], X3, 2, ("ab", "aab"))
    assert time.perf_counter() - started < 3.0
    hf = HallFields([a, b], X3, 2, ("a", "b"))  # no deadline: built, and no timer left behind
    assert hf.computed_degree == 2


def test_a_zero_test_running_past_the_preparation_deadline_is_interrupted(monkeypatch):
    """(stop 35) The timer covered the bracket's sympy call but not its zero test, which falls back
    to sympy.simplify where a field does not evaluate at the sample points (minutes on a large
    bracket). A zero test that would take 10 s now ends at the deadline too."""
    import time

    import pytest
    import sympy

    from stratplan import PlanningError
    from stratplan.lie import brackets

    x, y, z = X3 = sympy.symbols("x y z", real=True)
    calls, plain = [], brackets.is_zero_field

    def slow(v, at):
        calls.append(v)
        if len(calls) > 2:  # the generators' tests are quick; the bracket's is not
            time.sleep(10)
        return plain(v, at)

    monkeypatch.setattr(brackets, "is_zero_field", slow)
    started = time.perf_counter()
    with brackets.bracket_deadline(started + 0.5):
        with pytest.raises(PlanningError, match="time limit ran out in the symbolic preparation"):
            brackets.HallFields([sympy.Matrix([1, 0, 0]), sympy.Matrix([0, 1, x])], X3, 2, ("a", "b"))
    assert time.perf_counter() - started < 3.0 and len(calls) == 3


def test_the_brackets_timer_gives_back_a_timer_set_before_it():
    """(stop 34) A caller's own SIGALRM timer, set before a bracket's timer, is set again with what it
    had left when the bracket is done, and its handler restored."""
    import signal
    import threading
    import time

    import pytest

    from stratplan.lie import brackets

    if threading.current_thread() is not threading.main_thread():
        pytest.skip("signals are delivered to the main thread only")
    fired, previous = [], signal.signal(signal.SIGALRM, lambda *a: fired.append(time.perf_counter()))
    try:
        started = time.perf_counter()
        signal.setitimer(signal.ITIMER_REAL, 0.5)
        with brackets._interrupted_at(time.perf_counter() + 5.0):
            time.sleep(0.2)
        time.sleep(0.6)
        assert len(fired) == 1 and 0.45 <= fired[0] - started <= 0.75, fired
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_a_deadline_alarm_that_python_drops_in_a_finalizer_fires_again():
    """(stop 41) An exception raised by the alarm while the main thread runs a finalizer (here a
    ``__del__``) is printed and dropped by Python, and the interrupted work went on: once in a soak
    of the suite, the test of an interrupted bracket failed so. The alarm now repeats every
    ALARM_REPEAT s until the block ends, so the next one interrupts the work."""
    import threading
    import time

    from stratplan.lie import brackets

    if threading.current_thread() is not threading.main_thread():
        pytest.skip("signals are delivered to the main thread only")

    class SlowToDelete:
        def __del__(self):
            until = time.perf_counter() + 0.3
            while time.perf_counter() < until:
                pass

    started = time.perf_counter()
    with pytest.raises(brackets._PastDeadline):
        with brackets._interrupted_at(started + 0.05):
            SlowToDelete()  # deleted at once: the first alarms fire inside its __del__
            while time.perf_counter() - started < 5.0:
                pass
    assert time.perf_counter() - started < 3.0  # without the repeat: the whole 5 s
