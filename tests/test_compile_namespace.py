"""compile_vector lambdifies in numpy's own namespace (not ``modules="numpy"``, whose
``from numpy import *`` imports numpy.f2py, testing and ma): the reference is sympy's
``modules="numpy"`` lambdify of the same forms, compared bit for bit (NaN where it is NaN)
for every function of the expression language, and nothing of numpy's lazily imported
submodules is imported."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import sympy as sp

from nlverify.expr.compile import compile_vector
from nlverify.expr.functions import KNOWN_FUNCTIONS

X, Y = sp.symbols("x y", real=True)
GRID = np.array([-np.inf, -1e300, -3.0, -1.0, -0.5, -1e-300, 0.0, 1e-300, 0.25, 1.0, 2.5,
                 1e300, np.inf, np.nan])


def _forms() -> list[sp.Expr]:
    out = []
    for known in KNOWN_FUNCTIONS.values():
        args = (X, Y, 3 * X - Y)[:max(known.min_args, 1) + (known.max_args is None)]
        out.append(known.build(*args))
        out.append(known.build(*(2 * a - sp.Rational(1, 3) for a in args)) * X + Y ** 3)
    out += [sp.pi * X, sp.Integer(2), sp.Piecewise((X, Y > 0), (Y ** 2, True)), sp.atan2(Y, X),
            sp.Heaviside(X), sp.exp(-X ** 2) / (1 + Y ** 2)]
    return out


@pytest.mark.parametrize("form", _forms(), ids=str)
def test_compiled_forms_equal_sympys_numpy_lambdify(form: sp.Expr) -> None:
    reference = sp.lambdify([X, Y], [form], modules="numpy", cse=True)
    xs, ys = np.meshgrid(GRID, GRID)
    with np.errstate(all="ignore"):
        expected = np.broadcast_to(np.asarray(reference(xs, ys)[0], dtype=float), xs.shape)
        got = compile_vector([form], [X, Y], simplify=False)(xs, ys)[0]
    np.testing.assert_array_equal(got, expected)


def test_compiling_imports_no_lazy_numpy_submodule() -> None:
    program = ("import sys, sympy as sp\nfrom nlverify.expr.compile import compile_vector\n"
               "x = sp.Symbol('x')\ncompile_vector([sp.tanh(x) + sp.Min(x, 1)], [x])(1.0)\n"
               "print(sorted(m for m in ('numpy.f2py', 'numpy.testing', 'numpy.ma') "
               "if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", program], capture_output=True, text=True,
                          check=True, timeout=120)
    assert done.stdout.strip() == "[]"
