"""compile_vector: polynomial cancellation made exact, no overflow from split exponentials."""

from __future__ import annotations

import numpy as np
import sympy as sp

from nlverify.expr.compile import compile_vector


def test_cubic_difference_is_evaluated_without_cancellation() -> None:
    y, d = sp.symbols("y d", real=True)
    f = compile_vector([y**3 - (y + d) ** 3], [y, d])
    yv, dv = 1e8, 1e-3
    exact = -3 * yv**2 * dv - 3 * yv * dv**2 - dv**3
    np.testing.assert_allclose(f(yv, dv)[0], exact, rtol=1e-12)


def test_exponential_of_a_sum_stays_finite_where_the_product_would_overflow() -> None:
    y = sp.Symbol("y", real=True)
    f = compile_vector([sp.exp(-(y**2) + 2 * y) * y], [y])
    value = f(1e3)[0]
    assert np.isfinite(value) and value == 0.0


def test_constants_broadcast_to_the_argument_shape() -> None:
    x = sp.Symbol("x", real=True)
    out = compile_vector([x, sp.Integer(2)], [x])(np.arange(3.0))
    np.testing.assert_array_equal(out, [[0, 1, 2], [2, 2, 2]])
