"""Moves: commutator displacement and sign rules, and exact synthesis in the free nilpotent group."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.integrate import solve_ivp

from stratplan.lie_algebra import free_nilpotent_algebra
from stratplan.moves import merge_moves, synthesize_moves, word_for


def flow(f, x, a):
    return solve_ivp(lambda t, y: a * f(y), (0, 1), x, method="LSODA", rtol=1e-12, atol=1e-14).y[:, -1]


def unicycle_x(x):
    return np.array([np.cos(x[2]), np.sin(x[2]), 0.0])


def unicycle_y(x):
    return np.array([0.0, 0.0, 1.0])


def test_four_move_commutator_displaces_by_plus_e2_bracket():
    """X, Y, -X, -Y of amplitude e displaces by +e^2 [X, Y] + O(e^3) (ERRATA conventions)."""
    x0 = np.array([0.2, -0.1, 0.7])
    bracket = np.array([np.sin(x0[2]), -np.cos(x0[2]), 0.0])  # [g_drive, g_turn] = (dg_turn/dx) g_drive - ...
    errs = []
    for e in [0.1, 0.05, 0.025]:
        x = x0
        for f, a in [(unicycle_x, e), (unicycle_y, e), (unicycle_x, -e), (unicycle_y, -e)]:
            x = flow(f, x, a)
        errs.append(np.linalg.norm((x - x0) / e ** 2 - bracket))
    assert errs[0] < 0.2 and errs[1] < errs[0] / 1.8 and errs[2] < errs[1] / 1.8  # O(e) remainder


def test_word_sign_rules():
    L = free_nilpotent_algebra(2, 2)
    assert word_for(L, 2, 0.25) == [(0, 0.5), (1, 0.5), (0, -0.5), (1, -0.5)]
    assert word_for(L, 2, -0.25) == [(1, 0.5), (0, 0.5), (1, -0.5), (0, -0.5)]
    L3 = free_nilpotent_algebra(2, 3)
    w = word_for(L3, 3, -0.008)  # odd degree: the cube root keeps the sign
    assert abs(L3.first_kind(L3.moves_to_group(w))[3] + 0.008) < 1e-12


def test_merge_moves():
    assert merge_moves([(0, 1.0), (0, 2.0), (1, 1.0), (1, -1.0), (0, 1.0)]) == [(0, 4.0)]


@settings(max_examples=30, deadline=None)
@given(st.sampled_from([(2, 2), (2, 3), (3, 2), (2, 4), (3, 3)]), st.lists(st.floats(-2, 2), min_size=14, max_size=14))
def test_synthesis_is_exact_in_the_free_group(mk, values):
    L = free_nilpotent_algebra(*mk)
    h = np.array(values[:L.dim])
    moves = synthesize_moves(L, h)
    got = L.moves_to_group([(m.generator, m.amplitude) for m in moves])
    want = L.from_backward(h)
    assert np.abs(got - want).max() < 1e-10
    assert all(a.generator != b.generator for a, b in zip(moves, moves[1:]))  # merged


def test_free_step_three_move_count():
    """METHOD-NOTES: the free step-3 two-input system is steered exactly in about 23 moves."""
    L = free_nilpotent_algebra(2, 3)
    h = np.array([1, 0.5, -0.3, 0.2, 0.4])
    assert len(synthesize_moves(L, h)) <= 23


def test_order_two_recipe_is_the_papers():
    """Order 2: commutator for h3, then h2 along Y, then h1 along X (B_s first)."""
    L = free_nilpotent_algebra(2, 2)
    h = np.array([0.5, 0.5, 0.75])
    moves = synthesize_moves(L, h)
    e = np.sqrt(0.75)
    assert [m.generator for m in moves] == [0, 1, 0, 1, 0]
    assert [m.amplitude for m in moves] == pytest.approx([e, e, -e, -e + 0.5, 0.5])
