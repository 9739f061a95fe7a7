"""Scalar (one-trajectory) functions of a model's groups: sympy ``lambdify`` with the
``math`` module and common-subexpression elimination.

They serve the reference engine as they are and the numba kernel once ``njit``-compiled.
Each takes ``(t, x, a, w, p)`` (1-D arrays, unpacked by the generated code) and returns a
tuple of floats; constants are written as floats so the tuple is homogeneous.
"""

from __future__ import annotations

from collections.abc import Callable

import sympy as sp

from nlverify.model.system import T
from nlverify.sim.model import Group, SimModel

ScalarFunction = Callable[..., tuple[float, ...]]

_CACHE: dict[str, dict[str, ScalarFunction]] = {}


def _as_float(e: sp.Expr) -> sp.Expr:
    return sp.Float(e) if e.is_number else e


def scalar_function(group: Group, model: SimModel) -> ScalarFunction:
    """``f(t, x, a, w, p) -> tuple`` of the group's expressions."""
    exprs = tuple(_as_float(e) for e in group.exprs)
    args = [T, list(group.x), list(group.a), list(model.w), list(model.p)]
    return sp.lambdify(args, exprs, modules="math", cse=True)  # type: ignore[no-any-return]


def scalar_functions(model: SimModel) -> dict[str, ScalarFunction]:
    """Every group of the model as a scalar function (cached by structure)."""
    key = model.key()
    if key not in _CACHE:
        _CACHE[key] = {name: scalar_function(g, model) for name, g in model.groups().items()}
    return _CACHE[key]
