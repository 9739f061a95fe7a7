"""Scalar (one-trajectory) functions of a model's groups: sympy ``lambdify`` with the
``math`` module and common-subexpression elimination.

They serve the reference engine as they are and the numba kernel once ``njit``-compiled.
Each takes ``(t, x, a, w, p)`` (1-D arrays, indexed by the generated code) and returns a
tuple of floats; constants are written as floats so the tuple is homogeneous. A numeric
inverse of M in a group (:mod:`nlverify.model.newton`) becomes a call of its compiled
solve (:mod:`nlverify.sim.inverse`), once per distinct argument, before the expressions.
"""

from __future__ import annotations

from collections.abc import Callable

import sympy as sp
from sympy.core.function import AppliedUndef

from nlverify.model.newton import NumericInverse, inverse_of
from nlverify.model.system import T
from nlverify.sim.compiled_model import Group, SimModel
from nlverify.sim.inverse import with_inverses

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
    Y = sp.IndexedBase("_Y")
    exprs, solves = _solves(exprs, Y)
    if not solves:
        function: ScalarFunction = sp.lambdify([T, *bases], exprs, modules="math", cse=True)
        return function
    stages = [(sp.lambdify([T, *bases, Y], tuple(_as_float(a) for a in args), modules="math",
                           cse=True), inverse, offset) for inverse, args, offset in solves]
    body = sp.lambdify([T, *bases, Y], exprs, modules="math", cse=True)
    size = sum(len(inverse.y) for inverse, _, _ in solves)
    return with_inverses(body, stages, size)


def _solves(exprs: tuple[sp.Expr, ...], Y: sp.IndexedBase
            ) -> tuple[tuple[sp.Expr, ...], list[tuple[NumericInverse, tuple[sp.Expr, ...],
                                                        int]]]:
    """The expressions with each ``Minv_k(args)`` read from Y, and the solves that fill Y:
    (inverse, arguments, offset), one per distinct (inverse, arguments), inner ones
    (whose arguments hold no other inverse) first."""
    solves: list[tuple[NumericInverse, tuple[sp.Expr, ...], int]] = []
    offsets: dict[tuple[NumericInverse, tuple[sp.Expr, ...]], int] = {}
    while True:
        applied = {a for e in exprs for a in e.atoms(AppliedUndef) if inverse_of(a)}
        inner = sorted((a for a in applied if not any(
            inverse_of(b) for arg in a.args for b in arg.atoms(AppliedUndef))),
            key=sp.default_sort_key)
        if not inner:
            return exprs, solves
        read: dict[sp.Basic, sp.Expr] = {}
        for a in inner:
            found = inverse_of(a)
            assert found is not None
            inverse, k = found
            key = (inverse, a.args)
            if key not in offsets:
                offsets[key] = sum(len(i.y) for i, _, _ in solves)
                solves.append((inverse, a.args, offsets[key]))
            read[a] = Y[offsets[key] + k]
        exprs = tuple(e.xreplace(read) for e in exprs)


def scalar_functions(model: SimModel) -> dict[str, ScalarFunction]:
    """Every group of the model as a scalar function (cached by structure)."""
    key = model.key()
    if key not in _CACHE:
        _CACHE[key] = {name: scalar_function(g, model) for name, g in model.groups().items()}
    return _CACHE[key]
