"""The controller canonical realization is scipy.signal's, bit for bit (it exists so that
building a model does not import scipy.signal)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import scipy.signal

from nlverify.model.canonical import controller_form, zpk_polynomials


def _same(ours: tuple[np.ndarray, ...], theirs: tuple[np.ndarray, ...]) -> None:
    assert len(ours) == len(theirs)
    for a, b in zip(ours, theirs, strict=True):
        assert a.shape == b.shape and a.dtype == b.dtype
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("seed", range(25))
def test_tf_realization_is_scipys(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 6))
    den = rng.normal(size=n + 1) * 10.0 ** rng.integers(-3, 4)
    num = rng.normal(size=int(rng.integers(1, n + 2)))
    _same(controller_form(num, den), scipy.signal.tf2ss(num, den))


def test_negligible_leading_numerator_is_dropped_as_scipy_does() -> None:
    num, den = np.array([1e-16, 2.0, 1.0]), np.array([1.0, 3.0, 2.0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", scipy.signal.BadCoefficients)
        theirs = scipy.signal.tf2ss(num, den)
    _same(controller_form(num, den), theirs)


@pytest.mark.parametrize("seed", range(25))
def test_zpk_realization_is_scipys(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)

    def roots(pairs: int, real: int) -> np.ndarray:
        c = rng.normal(size=pairs) + 1j * rng.normal(size=pairs)
        return np.asarray([*[x for z in c for x in (z, z.conjugate())],
                           *rng.normal(size=real).astype(complex)])

    poles = roots(int(rng.integers(0, 3)), int(rng.integers(1, 3)))
    zeros = roots(0, int(rng.integers(0, poles.size + 1)))
    gain = float(rng.normal())
    _same(controller_form(*zpk_polynomials(zeros, poles, gain)),
          scipy.signal.zpk2ss(zeros, poles, gain))
