"""The library behind `incremental`: sympy increment bounds, ω(δ, R) sampling, unimodularity.

Closed forms: for a linear map K y, ω(δ, R) = ‖K‖∞ δ for every R; a polynomial of degree d
has ω growing like R^(d − 1); sat is 1-Lipschitz with range [−1, 1]; sign has spread 2.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from nlverify.analysis.growth_table import SamplingPlan, estimate_growth, growth_exponent
from nlverify.analysis.symbolic_bounds import (
    NoRule,
    analyse_symbolic,
    increment_bound,
    polynomial_degree,
    singularities,
)
from nlverify.analysis.unimodular import check_unimodular
from nlverify.model.system import AlgebraicMap
from nlverify.verdicts import Verdict

y1, y2 = sp.symbols("y1 y2", real=True)
z1, z2 = sp.symbols("z1 z2", real=True)
SAT = sp.Min(sp.Max(y1, -1), 1)


@pytest.mark.parametrize(("expr", "lipschitz", "spread"), [
    (SAT, 1.0, 2.0),
    (sp.tanh(y1), 1.0, 2.0),
    (3 * sp.sin(2 * y1) - y2, 7.0, math.inf),
    (sp.sign(y1), math.inf, 2.0),
    (sp.tanh(y1) * sp.cos(y2), 2.0, 2.0),  # |Δ(f g)| <= |f| |Δg| + |g| |Δf|
    (sp.Abs(y1 - 2 * y2), 3.0, math.inf),
])
def test_increment_bounds_from_declared_properties(expr, lipschitz: float, spread: float
                                                   ) -> None:
    b = increment_bound(expr, [y1, y2])
    assert b.lipschitz == pytest.approx(lipschitz)
    assert b.spread == pytest.approx(spread)


@pytest.mark.parametrize("expr", [y1 * sp.sin(y1), sp.exp(y1), y1 * y2])
def test_no_rule_for_unbounded_products_and_undeclared_functions(expr) -> None:
    with pytest.raises(NoRule):
        increment_bound(expr, [y1, y2])


def test_polynomial_growth_order_is_degree_minus_one() -> None:
    a = analyse_symbolic([y1, y2], [y1 * y2**3 + y1, sp.tanh(y2)])
    assert a.polynomial_degrees == (4, None)
    assert a.growth_order == 3 and a.certificate is None
    assert polynomial_degree(2 * y1 - 3, [y1]) == 1


def test_singularities_name_the_point_and_removability() -> None:
    (text,) = singularities(sp.sin(y1) / y1, [y1])
    assert "y1 = 0" in text and "removable" in text and "limit there is 1" in text
    assert singularities(y1 / (1 + y1**2), [y1]) == []
    assert singularities(y1 / sp.cosh(y2), [y1, y2]) == []  # cosh > 0 never vanishes
    assert singularities(y1 / (y1 - y2), [y1, y2])


@settings(max_examples=8, deadline=None)
@given(st.lists(st.floats(-5, 5, allow_nan=False), min_size=4, max_size=4),
       st.floats(0.05, 5.0))
def test_linear_maps_omega_is_infinity_norm_times_delta(entries: list[float], delta: float
                                                        ) -> None:
    K = np.array(entries).reshape(2, 2)
    outputs = list(sp.Matrix(K) @ sp.Matrix([y1, y2]))
    table = estimate_growth([y1, y2], outputs,
                            SamplingPlan(radii=(1.0, 10.0), deltas=(delta,), samples=64,
                                         refine=1))
    norm = float(np.abs(K).sum(axis=1).max())
    np.testing.assert_allclose(table.omega, norm * delta, rtol=1e-9, atol=1e-12)
    a = analyse_symbolic([y1, y2], outputs)
    assert a.certificate is not None
    assert a.certificate.lipschitz == pytest.approx(norm, rel=1e-12, abs=1e-15)


def test_growth_exponent_of_power_laws() -> None:
    R = np.logspace(0, 4, 9)
    assert growth_exponent(R, 5 * R**2) == pytest.approx(2.0)
    assert growth_exponent(R, np.full(9, 0.3)) == pytest.approx(0.0, abs=1e-12)
    assert growth_exponent(R, np.zeros(9)) == 0.0


def test_unimodular_triangular_map_is_proved() -> None:
    M = AlgebraicMap("M", (y1, y2), (y1, y2 + sp.tanh(y1)))
    M_inv = AlgebraicMap("M_inverse", (z1, z2), (z1, z2 - sp.tanh(z1)))
    result = check_unimodular(M, M_inv, samples=200)
    assert result.verdict == Verdict.PROVED
    assert result.metrics["max_relative_residual"] < 1e-12


def test_wrong_inverse_is_falsified_with_a_witness() -> None:
    M = AlgebraicMap("M", (y1, y2), (y1, y2 + sp.tanh(y1)))
    wrong = AlgebraicMap("M_inverse", (z1, z2), (z1, z2 + sp.tanh(z1)))
    result = check_unimodular(M, wrong, samples=200)
    assert result.verdict == Verdict.FALSIFIED
    y = np.array(result.evidence.witness)
    assert y.shape == (2,)


def test_singular_inverse_is_inconclusive() -> None:
    M = AlgebraicMap("M", (y1,), (y1**3,))
    M_inv = AlgebraicMap("M_inverse", (z1,), (sp.cbrt(z1),))
    result = check_unimodular(M, M_inv, samples=200)
    assert result.verdict == Verdict.INCONCLUSIVE


@pytest.mark.parametrize("module", [
    "nlverify.analysis.symbolic_bounds", "nlverify.analysis.growth_table",
    "nlverify.analysis.map_verdict", "nlverify.analysis.dynamic",
    "nlverify.analysis.dynamic_verdict", "nlverify.analysis.unimodular",
])
def test_docstring_examples_hold(module: str) -> None:
    import doctest
    import importlib

    result = doctest.testmod(importlib.import_module(module))
    assert result.attempted > 0 and result.failed == 0
