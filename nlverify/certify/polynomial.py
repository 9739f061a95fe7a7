"""Exact polynomials for the SOS programs: sympy does the monomial bookkeeping.

A polynomial is a mapping from exponent tuples (over a fixed tuple of variables) to
rational coefficients. Floats of the model are taken as the binary numbers they are, so
the polynomial verified is exactly the one the simulation integrates.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from fractions import Fraction

import sympy as sp

from nlverify.expr.compile import as_expr

Monomial = tuple[int, ...]
Poly = dict[Monomial, Fraction]


def exact_expr(expr: sp.Expr) -> sp.Expr:
    """``expr`` with every Float replaced by the rational number it stores, and every
    other irrational constant (π, √2) by the double the simulation uses for it."""
    expr = as_expr(expr)
    floats = expr.atoms(sp.Float)
    if floats:
        expr = expr.xreplace({f: sp.Rational(f) for f in floats})
    constants = {a for a in sp.preorder_traversal(expr)
                 if a.is_number and not a.is_Rational and not a.free_symbols}
    if constants:
        expr = expr.xreplace({a: sp.Rational(float(a)) for a in constants
                              if a.is_real and a.is_finite})
    return expr


def is_polynomial(expr: sp.Expr, variables: Sequence[sp.Symbol]) -> bool:
    return bool(as_expr(expr).is_polynomial(*variables))


def to_poly(expr: sp.Expr, variables: Sequence[sp.Symbol]) -> Poly:
    """The exact coefficients of a polynomial expression in ``variables``."""
    poly = sp.Poly(sp.expand(exact_expr(expr)), *variables, domain=sp.QQ)
    out: Poly = {}
    for monomial, coefficient in poly.terms():
        q = sp.Rational(coefficient)
        if q != 0:
            out[tuple(monomial)] = Fraction(int(q.p), int(q.q))
    return out


def degree(poly: Mapping[Monomial, Fraction]) -> int:
    return max((sum(m) for m in poly), default=0)


def monomials(n: int, max_degree: int, min_degree: int = 0) -> list[Monomial]:
    """Every exponent tuple of n variables with total degree in [min, max], graded."""
    out = []
    for d in range(min_degree, max_degree + 1):
        for combo in itertools.combinations_with_replacement(range(n), d):
            m = [0] * n
            for i in combo:
                m[i] += 1
            out.append(tuple(m))
    return out


def add_monomials(a: Monomial, b: Monomial) -> Monomial:
    return tuple(x + y for x, y in zip(a, b, strict=True))


def multiply(a: Mapping[Monomial, Fraction], b: Mapping[Monomial, Fraction]) -> Poly:
    out: Poly = {}
    for (ma, ca), (mb, cb) in itertools.product(a.items(), b.items()):
        m = add_monomials(ma, mb)
        out[m] = out.get(m, Fraction(0)) + ca * cb
    return {m: c for m, c in out.items() if c != 0}


def combine(*terms: tuple[Fraction, Mapping[Monomial, Fraction]]) -> Poly:
    """Σ c_k p_k."""
    out: Poly = {}
    for c, p in terms:
        for m, v in p.items():
            out[m] = out.get(m, Fraction(0)) + c * v
    return {m: v for m, v in out.items() if v != 0}


def gram_poly(basis: Sequence[Monomial], q: Sequence[Sequence[Fraction]]) -> Poly:
    """zᵀ Q z for the monomial vector z of ``basis``."""
    out: Poly = {}
    for i, j in itertools.product(range(len(basis)), repeat=2):
        if q[i][j]:
            m = add_monomials(basis[i], basis[j])
            out[m] = out.get(m, Fraction(0)) + q[i][j]
    return {m: v for m, v in out.items() if v != 0}


def derivative(poly: Mapping[Monomial, Fraction], index: int) -> Poly:
    """∂p/∂x_index."""
    out: Poly = {}
    for m, c in poly.items():
        if m[index]:
            dm = tuple(k - (i == index) for i, k in enumerate(m))
            out[dm] = out.get(dm, Fraction(0)) + c * m[index]
    return out


def degree_in(poly: Mapping[Monomial, Fraction], indices: Sequence[int]) -> int:
    """The total degree of p in the variables ``indices`` alone."""
    return max((sum(m[i] for i in indices) for m in poly), default=0)


def substitute(poly: Mapping[Monomial, Fraction], values: Mapping[int, Fraction]) -> Poly:
    """p with x_i = values[i], over the variables left (their order kept)."""
    keep = [i for i in range(len(next(iter(poly), ()))) if i not in values]
    out: Poly = {}
    for m, c in poly.items():
        for i, v in values.items():
            c *= v ** m[i]
        if c:
            key = tuple(m[i] for i in keep)
            out[key] = out.get(key, Fraction(0)) + c
    return {m: v for m, v in out.items() if v != 0}


def constant(value: Fraction | int, n: int) -> Poly:
    return {(0,) * n: Fraction(value)} if value else {}


def variable(index: int, n: int) -> Poly:
    return {tuple(int(i == index) for i in range(n)): Fraction(1)}
