"""Every registered function declares every property, and each declaration is true.

The properties are checked against numpy's own implementations of the functions (not the
registry's sympy forms) on sample grids: ``bounded`` against the largest |h| seen (at most
10 when bounded, over 100 somewhere when not: every unbounded function here passes 100 on
the grid), ``total`` against finite values on [-25, 25] (a pole shows as |h| > 1e12),
``odd`` against h(−u) = −h(u) to 1e-12, ``lipschitz`` against every secant slope (at
most the constant, and within 1% of it somewhere; an undeclared constant means a slope
over 1e3 somewhere). Through the CLI, tanh(y·h(y)) gets the sympy spread bound 2 for
every bounded total h, atan included (it used to be missing from one list).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from nlverify.expr.functions import KNOWN_FUNCTIONS, PROPERTIES, KnownFunction
from tests.test_incremental_cli import write_l_spec

NUMPY: dict[str, Callable[..., np.ndarray]] = {
    "sin": np.sin, "cos": np.cos, "tan": np.tan, "exp": np.exp, "log": np.log,
    "sqrt": np.sqrt, "tanh": np.tanh, "atan": np.arctan, "abs": np.abs, "sign": np.sign,
    "sat": lambda u: np.clip(u, -1.0, 1.0), "min": np.minimum, "max": np.maximum,
}
IDENTITY = {"name", "min_args", "max_args", "sympy_name"}


def _grid() -> np.ndarray:
    wide = np.concatenate([-np.logspace(-12, 2.845, 4000), [0.0], np.logspace(-12, 2.845,
                                                                              4000)])
    return np.concatenate([wide, np.linspace(-700, 700, 20001),
                           [np.pi / 2, -np.pi / 2, 1e-300, -1e-300, 1e300, -1e300]])


def _evaluate(name: str, *args: np.ndarray) -> np.ndarray:
    with np.errstate(all="ignore"):
        return np.asarray(NUMPY[name](*args), dtype=float)


def _args(known: KnownFunction, u: np.ndarray) -> tuple[np.ndarray, ...]:
    # Functions of several arguments: the other arguments shifted copies of the first.
    return tuple(u + 0.37 * i for i in range(known.min_args))


def test_every_property_is_a_required_field() -> None:
    fields = {f.name: f for f in dataclasses.fields(KnownFunction)}
    assert set(fields) - IDENTITY == set(PROPERTIES)
    for name in PROPERTIES:
        assert fields[name].default is dataclasses.MISSING, name
        assert fields[name].default_factory is dataclasses.MISSING, name
    with pytest.raises(TypeError):
        KnownFunction(name="f", min_args=1, max_args=1, sympy_name="sin",  # type: ignore[call-arg]
                      bounded=True, total=True, odd=True)


def test_every_function_has_a_reference() -> None:
    assert set(NUMPY) == set(KNOWN_FUNCTIONS)


@pytest.mark.parametrize("name", sorted(KNOWN_FUNCTIONS))
def test_declared_properties_hold(name: str) -> None:
    known = KNOWN_FUNCTIONS[name]
    u = _grid()
    h = _evaluate(name, *_args(known, u))
    finite = np.isfinite(h)
    largest = float(np.max(np.abs(h[finite])))
    if known.bounded:
        assert finite.all() and largest <= 10.0
    else:
        assert largest > 100.0
    inside = np.abs(u) <= 25  # exp(25) < 1e12 < |tan(pi/2)| in floating point
    defined = np.isfinite(h[inside]) & (np.abs(h[inside]) < 1e12)
    assert bool(defined.all()) is known.total
    if known.min_args == 1:
        minus = _evaluate(name, -u)
        odd = np.isclose(minus, -h, rtol=1e-12, atol=1e-300, equal_nan=True)
        assert bool(odd[finite].all()) is known.odd
    rng = np.random.default_rng(12)
    a = np.concatenate([rng.uniform(-30, 30, 200_000), rng.uniform(-1e-3, 1e-3, 20_000),
                        rng.uniform(-1e-9, 1e-9, 20_000)])
    b = a + rng.uniform(-1, 1, a.shape) * np.where(np.arange(a.size) % 2, 1.0, 1e-6)
    args_a, args_b = _args(known, a), _args(known, b)
    ha, hb = _evaluate(name, *args_a), _evaluate(name, *args_b)
    # the sup-norm distance of the arguments as rounded, not of a and b
    distance = np.max([np.abs(x - y) for x, y in zip(args_a, args_b, strict=True)], axis=0)
    ok = np.isfinite(ha) & np.isfinite(hb) & (distance > 0)
    slope = np.abs(ha - hb)[ok] / distance[ok]
    if known.lipschitz is None:
        assert float(np.max(slope)) > 1e3
    else:
        assert float(np.max(slope)) <= known.lipschitz * (1 + 1e-9)
        assert float(np.max(slope)) >= 0.99 * known.lipschitz


def _proved(run_cli: Any, spec: str) -> dict[str, Any]:
    code, out, err = run_cli("incremental", spec, "--map", "F", "--json")
    assert out, err
    data = json.loads(out)
    return {"code": code, "F": next(c for c in data["checks"] if c["target"] == "F")}


BOUNDED_TOTAL = sorted(n for n, f in KNOWN_FUNCTIONS.items()
                       if f.bounded and f.total and f.min_args == 1)


def test_atan_is_among_the_bounded_total_functions() -> None:
    assert "atan" in BOUNDED_TOTAL and "sin" in BOUNDED_TOTAL


@pytest.mark.parametrize("name", BOUNDED_TOTAL)
def test_cli_bounds_a_bounded_function_of_an_unbounded_argument(
        run_cli: Any, tmp_path: Path, name: str) -> None:
    # tanh(y h(y)) moves by at most 2 (the range of tanh) whatever y h(y) does, because
    # y h(y) is defined on all of R: the sympy certificate is the spread 2.
    found = _proved(run_cli, write_l_spec(tmp_path, f"tanh(y*{name}(y))"))
    assert found["F"]["verdict"] == "proved", found["F"]["summary"]
    assert found["F"]["metrics"]["spread"] == pytest.approx(2.0, rel=1e-12)
    assert found["code"] == 0


def test_cli_gives_no_bound_through_a_function_that_is_not_total(
        run_cli: Any, tmp_path: Path) -> None:
    # log(y) is not real for y <= 0: no structural rule may claim a bound through it.
    found = _proved(run_cli, write_l_spec(tmp_path, "tanh(y*log(y))"))
    assert found["F"]["verdict"] != "proved"
