"""The free nilpotent Lie algebra engine (lie.algebra, lie.tensor, lie.coordinates): Witt sizes, basis
order, BCH, exp/log, coordinates and A(h), cross-checked with esig."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from stratplan.lie.algebra import (
    format_element,
    free_nilpotent_algebra,
    hall_basis,
    nilpotent_dimension,
    witt_dimension,
)


@pytest.mark.parametrize("m, sizes", [(2, [2, 1, 2, 3, 6]), (3, [3, 3, 8, 18, 48]), (4, [4, 6, 20, 60, 204])])
def test_hall_basis_sizes_match_witt(m, sizes):
    basis = hall_basis(m, 5)
    counts = [sum(1 for b in basis if b.degree == d) for d in range(1, 6)]
    assert counts == sizes
    assert counts == [witt_dimension(m, d) for d in range(1, 6)]


@settings(max_examples=20, deadline=None)
@given(st.integers(1, 5), st.integers(1, 6))
def test_hall_basis_sizes_witt_property(m, k):
    if m ** k > 20000:
        return
    basis = hall_basis(m, k)
    for d in range(1, k + 1):
        assert sum(1 for b in basis if b.degree == d) == witt_dimension(m, d)
    assert len(basis) == nilpotent_dimension(m, k)


def test_hall_basis_order_two_generators():
    basis = hall_basis(2, 4)
    labels = [format_element(basis, i, "XY") for i in range(len(basis))]
    assert labels == ["X", "Y", "[X,Y]", "[X,[X,Y]]", "[Y,[X,Y]]", "[X,[X,[X,Y]]]", "[Y,[X,[X,Y]]]",
                      "[Y,[Y,[X,Y]]]"]


def test_hall_basis_three_generators_leaves_out_x_yz():
    basis = hall_basis(3, 3)
    labels = [format_element(basis, i, "XYZ") for i in range(len(basis))]
    assert "[X,[Y,Z]]" not in labels and "[Y,[X,Z]]" in labels and "[Z,[X,Y]]" in labels


def test_hall_elements_are_independent_lie_polynomials():
    for m, k in [(2, 5), (3, 4)]:
        L = free_nilpotent_algebra(m, k)
        for d in range(1, k + 1):
            cols = np.array([L.expansions[i] for i in L.elements_of_degree(d)]).T
            assert np.linalg.matrix_rank(cols) == cols.shape[1]


def unit(L, i, a=1.0):
    v = np.zeros(L.dim)
    v[i] = a
    return v


def test_bch_degree_four_series():
    """log(e^X e^Y) = X + Y + 1/2[X,Y] + 1/12[X,[X,Y]] - 1/12[Y,[X,Y]] - 1/24[Y,[X,[X,Y]]] (ERRATA)."""
    L = free_nilpotent_algebra(2, 4)
    z = L.bch(unit(L, 0), unit(L, 1))
    np.testing.assert_allclose(z, [1, 1, 1 / 2, 1 / 12, -1 / 12, 0, -1 / 24, 0], atol=1e-14)


def test_log_signature_values_from_method_notes():
    L = free_nilpotent_algebra(2, 4)
    np.testing.assert_allclose(L.first_kind(L.moves_to_group([(0, 0.3), (1, 0.5)])),
                               [0.3, 0.5, 0.075, 0.00375, -0.00625, 0, -0.0009375, 0], atol=1e-15)
    loop = L.first_kind(L.moves_to_group([(0, 1), (1, 1), (0, -1), (1, -1)]))
    np.testing.assert_allclose(loop, [0, 0, 1, 0.5, 0.5, 1 / 6, 1 / 4, 1 / 6], atol=1e-14)
    inverse_loop = L.first_kind(L.moves_to_group([(1, 1), (0, 1), (1, -1), (0, -1)]))
    np.testing.assert_allclose(inverse_loop, -loop, atol=1e-14)


@settings(max_examples=30, deadline=None)
@given(st.sampled_from([(2, 3), (2, 4), (3, 3)]), st.lists(st.floats(-1.5, 1.5), min_size=32, max_size=32))
def test_exp_log_and_coordinate_round_trips(mk, values):
    L = free_nilpotent_algebra(*mk)
    c = np.array(values[:L.dim])
    g = L.exp(L.lie_to_tensor(c))
    np.testing.assert_allclose(L.first_kind(g), c, atol=1e-11)
    np.testing.assert_allclose(L.to_backward(L.from_backward(c)), c, atol=1e-10)
    np.testing.assert_allclose(L.to_forward(L.from_forward(c)), c, atol=1e-10)
    h = L.to_backward(L.from_forward(c))
    assert np.abs(L.from_backward(h) - L.from_forward(c)).max() < 1e-10


@settings(max_examples=20, deadline=None)
@given(st.lists(st.floats(-2, 2), min_size=5, max_size=5))
def test_forward_and_first_kind_coordinates_degree_three(h):
    """METHOD-NOTES: g3 = h3 - h1 h2, g4 = h4 - h1 h3 + h1^2 h2/2, g5 = h5 - h2 h3 + h1 h2^2/2."""
    L = free_nilpotent_algebra(2, 3)
    h1, h2, h3, h4, h5 = h
    g = L.to_forward(L.from_backward(np.array(h)))
    np.testing.assert_allclose(g, [h1, h2, h3 - h1 * h2, h4 - h1 * h3 + h1 ** 2 * h2 / 2,
                                   h5 - h2 * h3 + h1 * h2 ** 2 / 2], atol=1e-11)
    c = L.first_kind(L.from_backward(np.array(h)))
    np.testing.assert_allclose(c, [h1, h2, h3 - h1 * h2 / 2, h4 - h1 * h3 / 2 + h1 ** 2 * h2 / 12,
                                   h5 - h2 * h3 / 2 - h1 * h2 ** 2 / 12], atol=1e-11)


@settings(max_examples=20, deadline=None)
@given(st.lists(st.floats(-2, 2), min_size=8, max_size=8), st.lists(st.floats(-2, 2), min_size=8, max_size=8))
def test_A_of_h_explicit_formulas(h, v):
    """h' = A(h) v against the explicit degree-3 and degree-4 formulas of METHOD-NOTES."""
    L = free_nilpotent_algebra(2, 4)
    h1, h2 = h[0], h[1]
    v1, v2, v3, v4, v5, v6, v7, v8 = v
    got = L.backward_rates(np.array(h), np.array(v))
    want = [v1, v2, v3 + h1 * v2, v4 + h1 * v3 + h1 ** 2 * v2 / 2, v5 + h2 * v3 + h1 * h2 * v2,
            v6 + h1 * v4 + h1 ** 2 * v3 / 2 + h1 ** 3 * v2 / 6,
            v7 + h1 * v5 + h2 * v4 + h1 * h2 * v3 + h1 ** 2 * h2 * v2 / 2,
            v8 + h2 * v5 + h2 ** 2 * v3 / 2 + h1 * h2 ** 2 * v2 / 2]
    np.testing.assert_allclose(got, want, atol=1e-11)
    np.testing.assert_allclose(L.A(np.array(h)) @ np.array(v), want, atol=1e-11)


def test_backward_coordinates_solve_S_prime_equals_S_V():
    """Integrating h' = A(h) v gives the same group element as the time-ordered product of
    exp(V dt) with V = sum v_i(t) B_i (Eq. 5), here for piecewise-constant v."""
    L = free_nilpotent_algebra(3, 3)
    rng = np.random.default_rng(3)
    vs = rng.normal(size=(4, L.dim))
    h = np.zeros(L.dim)
    S = L.one()
    from scipy.integrate import solve_ivp
    for v in vs:
        h = solve_ivp(lambda t, y: L.backward_rates(y, v), (0, 0.5), h, rtol=1e-12, atol=1e-13).y[:, -1]
        S = L.multiply(S, L.exp(L.lie_to_tensor(0.5 * v)))
    assert np.abs(L.from_backward(h) - S).max() < 1e-9


@settings(max_examples=25, deadline=None)
@given(st.sampled_from([(2, 4), (3, 3), (4, 2)]), st.data())
def test_structure_constants_antisymmetry_and_jacobi(mk, data):
    L = free_nilpotent_algebra(*mk)
    vec = st.lists(st.floats(-1, 1), min_size=L.dim, max_size=L.dim).map(np.array)
    x, y, z = data.draw(vec), data.draw(vec), data.draw(vec)
    np.testing.assert_allclose(L.bracket(x, y), -L.bracket(y, x), atol=1e-12)
    jac = L.bracket(x, L.bracket(y, z)) + L.bracket(y, L.bracket(z, x)) + L.bracket(z, L.bracket(x, y))
    np.testing.assert_allclose(jac, 0, atol=1e-11)
    # the bracket in coordinates is the commutator in the tensor algebra
    tx, ty = L.lie_to_tensor(x), L.lie_to_tensor(y)
    comm = L.multiply(tx, ty) - L.multiply(ty, tx)
    np.testing.assert_allclose(L.tensor_to_lie(comm, check=True), L.bracket(x, y), atol=1e-11)


def test_esig_log_signature_equals_bch_product_of_moves():
    """Chen: a piecewise-linear input path's log-signature is the log of its product of moves."""
    import esig  # the independent implementation (RoughPy underneath), a test dependency
    rng = np.random.default_rng(5)
    for m, k in [(2, 4), (3, 3), (2, 5)]:
        L = free_nilpotent_algebra(m, k)
        moves = [(int(rng.integers(m)), float(rng.normal())) for _ in range(7)]
        path = np.zeros((len(moves) + 1, m))
        for j, (g, a) in enumerate(moves):
            path[j + 1] = path[j]
            path[j + 1, g] += a
        np.testing.assert_allclose(esig.stream2logsig(path, k), L.first_kind(L.moves_to_group(moves)), atol=1e-10)
