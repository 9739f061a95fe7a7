"""Compile sympy expressions into vectorized numpy functions.

Expressions are simplified first where that is cheap (``expand`` turns
``y**3 - (y + d)**3`` into ``-3*y**2*d - 3*y*d**2 - d**3``, which does not cancel
catastrophically at large ``y``), then lambdified with common-subexpression elimination.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import sympy as sp

VectorFunction = Callable[..., np.ndarray]


def as_expr(value: sp.Basic | float) -> sp.Expr:
    """A sympy expression, or a number as the exact rational of its double (sp.Float would
    be printed to 15 digits). Never text: nothing here parses a string."""
    if isinstance(value, sp.Basic):
        return value
    if isinstance(value, int | float) and not isinstance(value, bool):
        return sp.Rational(float(value)) if isinstance(value, float) else sp.Integer(value)
    raise TypeError(f"not an expression: {type(value).__name__}")


def numerically_stable_form(expr: sp.Expr) -> sp.Expr:
    """Expanded form when it is not much larger than the original, else the original."""
    if expr.is_number or not expr.has(sp.Pow, sp.Mul):
        return expr
    try:
        # Polynomial expansion only: splitting exp(a + b) into exp(a)*exp(b) would turn a
        # finite value into 0*inf at large arguments.
        expanded = sp.expand(expr, power_exp=False, power_base=False, log=False)
    except (ValueError, TypeError, RecursionError):
        return expr
    if sp.count_ops(expanded) <= 3 * sp.count_ops(expr) + 8:
        return expanded
    return expr


def compile_vector(
    exprs: Sequence[sp.Expr], args: Sequence[sp.Symbol], *, simplify: bool = True
) -> VectorFunction:
    """Return ``f(*arrays) -> ndarray`` of shape ``(len(exprs), *broadcast shape)``.

    Every argument may be a scalar or an array; constant expressions are broadcast to the
    common shape of the arguments.

    Example
    -------
    >>> x, y = sp.symbols("x y")
    >>> f = compile_vector([x * y, sp.Integer(2)], [x, y])
    >>> f(np.array([1.0, 2.0]), 3.0).tolist()
    [[3.0, 6.0], [2.0, 2.0]]
    """
    forms = [numerically_stable_form(as_expr(e)) if simplify else as_expr(e) for e in exprs]
    # numpy's own namespace, not modules="numpy": that runs `from numpy import *`, which
    # imports numpy.f2py, testing and ma (0.2 s of every command); same printer and names
    raw = sp.lambdify(list(args), forms, modules=[np], cse=True)
    count = len(forms)

    def evaluate(*values: Any) -> np.ndarray:
        arrays = [np.asarray(v, dtype=float) for v in values]
        shape = np.broadcast_shapes(*(a.shape for a in arrays)) if arrays else ()
        out = np.empty((count, *shape))
        with np.errstate(all="ignore"):
            results = raw(*arrays)
        for i, r in enumerate(results):
            out[i] = r
        return out

    return evaluate
