"""Kinks resolved to one of their pieces, for the analyses that need a derivative anyway.

A Newton step, a stiffness estimate or a local mode estimate needs some Jacobian even at
a kink. sympy's derivative there (Heaviside with H(0) = 1/2) is the average of the
pieces', the Jacobian of no piece; :func:`selection_form` writes every kink as the
choice of one piece, so that its derivative is an element of the generalized Jacobian.
Proofs do not rest on it: they look at every piece (:mod:`nlverify.certify.pieces`).
"""

from __future__ import annotations

from collections.abc import Sequence

import sympy as sp

from nlverify.expr.compile import as_expr
from nlverify.expr.functions import kinks


def switching_arguments(exprs: Sequence[sp.Expr]) -> list[sp.Expr]:
    """The expressions whose zeros are the kinks of ``exprs``: the argument of |g|,
    sign(g), Heaviside(g), and the pairwise differences of the arguments of max and min
    (an unknown kink contributes its arguments)."""
    out: list[sp.Expr] = []
    for node in sorted(set().union(*(kinks(e) for e in exprs)), key=sp.default_sort_key):
        if isinstance(node, sp.Max | sp.Min):
            out += [a - b for i, a in enumerate(node.args) for b in node.args[i + 1:]]
        elif not isinstance(node, sp.Piecewise):
            out.append(node.args[0])
    return out


def selection_form(expr: sp.Expr) -> sp.Expr:
    """``expr`` with every kink written as the choice of one of its pieces (the first
    argument of max or min on a tie, g itself at |g| = 0), so that its derivative at a
    kink is the Jacobian of one piece (an element of the generalized Jacobian), never
    the average sympy's Heaviside(0) = 1/2 gives; sign and Heaviside become locally
    constant choices, whose derivative is 0 wherever it exists.

    The choices test the kinks' own arguments, not their rewritten forms: a relation
    between piecewise expressions would become sympy's ITE, which numpy cannot select on.
    """
    if expr.is_Atom:
        return expr
    values = [selection_form(a) for a in expr.args]
    tests = expr.args
    if isinstance(expr, sp.Abs):
        return sp.Piecewise((values[0], tests[0] >= 0), (-values[0], True))
    if isinstance(expr, sp.sign):
        return sp.Piecewise((1, tests[0] > 0), (-1, tests[0] < 0), (0, True))
    if isinstance(expr, sp.Heaviside):
        at_zero = tests[1] if len(tests) > 1 else sp.Rational(1, 2)
        return sp.Piecewise((1, tests[0] > 0), (0, tests[0] < 0), (at_zero, True))
    if isinstance(expr, sp.Max | sp.Min):
        # the first argument if it is the max (min) of all, else the choice among the
        # rest: one relation per branch (numpy cannot reduce an And of an array and a
        # scalar)
        better = sp.Ge if isinstance(expr, sp.Max) else sp.Le
        rest = expr.func(*tests[1:], evaluate=False) if len(tests) > 2 else tests[1]
        return sp.Piecewise((values[0], better(tests[0], rest)),
                            (selection_form(rest) if len(tests) > 2 else values[1], True))
    return expr.func(*values) if values != list(tests) else expr


def selection_jacobian(exprs: Sequence[sp.Expr], variables: Sequence[sp.Symbol]
                       ) -> sp.Matrix:
    """∂exprs/∂variables with every kink resolved to one piece (:func:`selection_form`):
    the Jacobian a Newton step or a local mode estimate may use at a kink."""
    return sp.Matrix([selection_form(as_expr(e)) for e in exprs]).jacobian(
        sp.Matrix(list(variables)))
