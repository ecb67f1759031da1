"""Backward P. Hall coordinates: the rates h' = A(h) v (one point and many) against the M(h) solve."""
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from stratplan.lie.algebra import free_nilpotent_algebra


@settings(max_examples=25, deadline=None)
@given(m=st.integers(2, 4), k=st.integers(1, 4), seed=st.integers(0, 10**6))
def test_batched_rates_equal_the_M_solve(m, k, seed):
    alg = free_nilpotent_algebra(m, k)
    rng = np.random.default_rng(seed)
    H, V = rng.normal(size=(5, alg.dim)), rng.normal(size=(5, alg.dim))
    ref = np.array([alg.A(h) @ v for h, v in zip(H, V)])  # A(h) = M(h)^-1, M formed column by column
    np.testing.assert_allclose(alg.backward_rates_many(H, V), ref, atol=1e-12)
    np.testing.assert_allclose([alg.backward_rates(h, v) for h, v in zip(H, V)], ref, atol=1e-12)
