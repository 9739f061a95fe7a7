"""Scalar (one-trajectory) functions of a model's groups: sympy ``lambdify`` with the
``math`` module and common-subexpression elimination.

They serve the reference engine as they are and the numba kernel once ``njit``-compiled.
Each takes ``(t, x, a, w, p)`` (1-D arrays, indexed by the generated code) and returns a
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
    # 17 significant digits print a double so that it reads back exactly (sp.Float's
    # default 15 would round every constant)
    return sp.Float(float(e), 17) if e.is_number else e


def scalar_function(group: Group, model: SimModel) -> ScalarFunction:
    """``f(t, x, a, w, p) -> tuple`` of the group's expressions."""
    # Symbols become indexed array elements (x[0], ...): numba unpacks arrays into names
    # (``[x1, x2] = x``) some thirty times slower than it indexes them.
    bases = [sp.IndexedBase(name) for name in ("_X", "_A", "_W", "_P")]
    index = {s: base[i] for base, symbols in zip(bases, (group.x, group.a, model.w, model.p),
                                                 strict=True) for i, s in enumerate(symbols)}
    exprs = tuple(_as_float(e).xreplace(index) for e in group.exprs)
    function: ScalarFunction = sp.lambdify([T, *bases], exprs, modules="math", cse=True)
    return function


def scalar_functions(model: SimModel) -> dict[str, ScalarFunction]:
    """Every group of the model as a scalar function (cached by structure)."""
    key = model.key()
    if key not in _CACHE:
        _CACHE[key] = {name: scalar_function(g, model) for name, g in model.groups().items()}
    return _CACHE[key]
