"""sympy expressions written in the spec's expression language.

Numbers are written so that the spec parser reads them back exactly where it can: it
reads a decimal literal as the exact rational it denotes, so a rational whose denominator
has no prime factor other than 2 and 5 is written as its exact decimal; any other is
written as its nearest double (relative error below 1.2e-16, which the design's margin on
φ_Δ covers).
"""

from __future__ import annotations

from decimal import Decimal, localcontext

import sympy as sp
from sympy.printing.precedence import precedence
from sympy.printing.str import StrPrinter

from nlverify.errors import ModelError
from nlverify.expr.functions import KNOWN_FUNCTIONS

_SPEC_NAMES = {f.sympy_name: f.name for f in KNOWN_FUNCTIONS.values() if f.sympy_name != "sat"}


class SpecPrinter(StrPrinter):
    """A StrPrinter whose output the spec parser accepts (``abs``, ``min``, decimals)."""

    def _print_Rational(self, expr: sp.Rational) -> str:
        return decimal_text(expr)

    def _print_Mul(self, expr: sp.Mul) -> str:
        # 1.25*y rather than 5*y/4: the decimals of K and P̄ stay readable
        coeff, rest = expr.as_coeff_Mul()
        if isinstance(coeff, sp.Rational) and not coeff.is_Integer and _is_decimal(coeff) \
                and rest != 1:
            sign = "-" if coeff < 0 else ""
            return f"{sign}{decimal_text(abs(coeff))}*{self.parenthesize(rest, precedence(expr))}"
        return str(super()._print_Mul(expr))

    def _print_Integer(self, expr: sp.Integer) -> str:
        return str(int(expr))

    def _print_Float(self, expr: sp.Float) -> str:
        return repr(float(expr))

    def _print_Exp1(self, expr: sp.Expr) -> str:
        return "exp(1)"

    def _print_Pi(self, expr: sp.Expr) -> str:
        return "pi"

    def _print_Abs(self, expr: sp.Abs) -> str:
        return f"abs({self._print(expr.args[0])})"

    def _print_Function(self, expr: sp.Expr) -> str:
        name = _SPEC_NAMES.get(type(expr).__name__)
        if name is None:
            raise ModelError(f"cannot write {type(expr).__name__} in the spec's expression "
                             "language", field="controller")
        return f"{name}({', '.join(self._print(a) for a in expr.args)})"

    _print_Min = _print_Function
    _print_Max = _print_Function
    _print_sign = _print_Function

    def emptyPrinter(self, expr: object) -> str:  # noqa: N802 - sympy's hook name
        raise ModelError(f"cannot write {type(expr).__name__} in the spec's expression "
                         "language", field="controller")


def decimal_text(value: sp.Rational) -> str:
    """The exact decimal of a rational p/q with q = 2^a 5^b, else the nearest double."""
    p, q = int(value.p), int(value.q)
    if not _is_decimal(value):
        return repr(float(value))
    with localcontext() as ctx:
        ctx.prec = len(str(p)) + len(str(q)) * 2 + 10  # enough digits to be exact
        text = format(Decimal(p) / Decimal(q), "f")
    if "." in text:
        text = text.rstrip("0").rstrip(".")
    return text


def _is_decimal(value: sp.Rational) -> bool:
    rest = int(value.q)
    for prime in (2, 5):
        while rest % prime == 0:
            rest //= prime
    return rest == 1


def spec_text(expr: sp.Expr) -> str:
    """``expr`` as spec-language text.

    Raises
    ------
    ModelError
        When it uses a function the spec language does not have.
    """
    return SpecPrinter({"order": "none"}).doprint(expr)
