"""Spectral quadrature on Chebyshev-Lobatto nodes: exactness, accuracy and the resolution check."""
import numpy as np
import pytest
from stratplan import chebyshev


@pytest.mark.parametrize("N", chebyshev.NODE_COUNTS[:3])
def test_cumulative_integral_exact_on_polynomials_and_spectral_on_analytic(N):
    t = chebyshev.nodes(N)
    assert t[0] == 0.0 and t[-1] == pytest.approx(1.0) and np.all(np.diff(t) > 0)
    for p in range(N - 1):
        np.testing.assert_allclose(chebyshev.cumulative_integral(t**p), t ** (p + 1) / (p + 1), atol=1e-14)
    np.testing.assert_allclose(chebyshev.cumulative_integral(np.exp(3 * t)), (np.exp(3 * t) - 1) / 3, atol=1e-13)
    s = np.linspace(0, 1, 7)
    np.testing.assert_allclose(chebyshev.interpolate(np.cos(2 * t), s), np.cos(2 * s), atol=1e-14)


def test_resolution_check_tells_resolved_from_not():
    t = chebyshev.nodes(17)
    assert chebyshev.resolved(np.column_stack([np.sin(t), t**3]))
    assert not chebyshev.resolved(1 / (1 + 100 * (t - 0.5) ** 2))  # a narrow bump needs more nodes
    assert chebyshev.resolved(1 / (1 + 100 * (chebyshev.nodes(257) - 0.5) ** 2))
    assert not chebyshev.resolved(np.where(t > 0.5, 1.0, 0.0))
    assert not chebyshev.resolved(np.full(17, np.nan))
