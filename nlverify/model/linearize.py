"""Input-output feedback linearization of a SISO plant, derived symbolically.

For x' = f(x, u), y = h(x) with relative degree n (the number of states), the coordinates
ξ_k = L_f^{k-1} h give ξ' = A ξ + B (a(x) + b(x) u), A, B the chain of integrators. With
a relative degree r < n, :func:`output_chain` gives y⁽ʳ⁾ = a(x) + b(x) u alone (the zero
dynamics stay in x).
"""

from __future__ import annotations

import dataclasses

import sympy as sp

from nlverify.errors import ModelError
from nlverify.expr.functions import kinks
from nlverify.model.system import T


@dataclasses.dataclass(frozen=True)
class Linearization:
    """ξ = Φ(x), ξ_n' = a(x) + b(x) u, and the same terms in ξ coordinates."""

    states: tuple[sp.Symbol, ...]
    phi: tuple[sp.Expr, ...]
    a: sp.Expr
    b: sp.Expr
    xi: tuple[sp.Symbol, ...]
    phi_inverse: tuple[sp.Expr, ...]  # x as expressions of ξ
    a_xi: sp.Expr
    b_xi: sp.Expr


@dataclasses.dataclass(frozen=True)
class OutputChain:
    """y and its derivatives up to the relative degree r = len(phi): φ_k = y⁽ᵏ⁻¹⁾ as a
    function of (x, t), and y⁽ʳ⁾ = a(x, t) + b(x, t) u."""

    phi: tuple[sp.Expr, ...]
    a: sp.Expr
    b: sp.Expr


def output_chain(states: tuple[sp.Symbol, ...], u: sp.Symbol, dynamics: tuple[sp.Expr, ...],
                 output: sp.Expr) -> OutputChain:
    """Differentiate y along x' = f(x, u, t) until u appears (at most n times).

    Time is a coordinate of its own (ẏ = ∂y/∂x f + ∂y/∂t): a model driven by a signal
    of t, such as an identifier's estimate, has that signal's derivatives in a.

    Raises
    ------
    ModelError
        When an output derivative to be differentiated has a kink (abs, min, max, sat,
        sign of the states or of t), the derivative where u appears is not affine in u,
        or u does not appear within n derivatives.
    """
    n = len(states)
    phi = [sp.expand(output)]
    for k in range(1, n + 1):
        kinked = sorted((str(c) for c in kinks(phi[-1])
                         if c.free_symbols & {*states, T}), key=str)
        if kinked:
            # sympy would differentiate through it (Heaviside(0) = 1/2): the coordinates
            # ξ would not be differentiable there, and the cancellation would not hold
            raise ModelError(
                f"the output's derivative of order {k - 1} contains {kinked[0]}, which has "
                "no derivative at its kink: the plant is not feedback linearizable from "
                "this output; write the control law explicitly (controller.map or ode)")
        derivative = sp.expand(sum(sp.diff(phi[-1], x) * f for x, f in
                                   zip(states, dynamics, strict=True))
                               + sp.diff(phi[-1], T))
        if k < n and not derivative.has(u):
            phi.append(derivative)
            continue
        b = sp.simplify(sp.diff(derivative, u))
        if b.has(u):
            raise ModelError("the plant is not affine in the input u")
        if b == 0:
            raise ModelError("the input does not reach the output (b(x) = 0)")
        return OutputChain(tuple(phi), sp.expand(derivative.subs(u, 0)), b)
    raise AssertionError("unreachable: the loop returns at k = n")


def linearize(states: tuple[sp.Symbol, ...], u: sp.Symbol, dynamics: tuple[sp.Expr, ...],
              output: sp.Expr, xi_prefix: str = "xi") -> Linearization:
    """Derive the linearizing coordinates and terms; refuse a relative degree below n.

    Raises
    ------
    ModelError
        When the relative degree is below the number of states, or for the reasons of
        :func:`output_chain`, or when Φ cannot be inverted symbolically.
    """
    n = len(states)
    chain = output_chain(states, u, dynamics, output)
    k = len(chain.phi)
    if k < n:
        raise ModelError(
            f"the output has relative degree {k} < {n} (the number of states): the "
            "plant has zero dynamics and is not feedback linearizable from this "
            "output; write the control law explicitly (controller.map or ode)")
    phi, a, b = chain.phi, chain.a, chain.b
    xi = tuple(sp.Symbol(f"{xi_prefix}{k + 1}", real=True) for k in range(n))
    inverse = solve_triangular(tuple(phi), states, xi)
    sub = dict(zip(states, inverse, strict=True))
    return Linearization(states, tuple(phi), a, b, xi, inverse,
                         sp.expand(a.xreplace(sub)), sp.simplify(b.xreplace(sub)))


def _solve(*args: object, **kwargs: object) -> list:
    # sympy raises NotImplementedError for equations it has no method for (y + tanh(y) = z):
    # that is the spec's M lacking a symbolic inverse, not a crash of the tool.
    try:
        return list(sp.solve(*args, **kwargs))
    except NotImplementedError:
        raise ModelError("the map has no symbolic inverse sympy can find; give it explicitly "
                         "(M.inverse)") from None


def solve_triangular(maps: tuple[sp.Expr, ...], unknowns: tuple[sp.Symbol, ...],
                     values: tuple[sp.Symbol, ...]) -> tuple[sp.Expr, ...]:
    """Solve maps(unknowns) = values symbolically, one unknown at a time where possible.

    Raises
    ------
    ModelError
        When no unique symbolic solution is found.
    """
    solved: dict[sp.Symbol, sp.Expr] = {}
    remaining = list(zip(maps, values, strict=True))
    while remaining:
        for i, (expr, value) in enumerate(remaining):
            e = expr.xreplace(solved)
            free = [x for x in unknowns if x not in solved and e.has(x)]
            if len(free) != 1:
                continue
            roots = _solve(sp.Eq(e, value), free[0], dict=False)
            if len(roots) == 1:
                solved[free[0]] = sp.expand(roots[0])
                remaining.pop(i)
                break
        else:
            break
    if remaining:
        equations = [sp.Eq(m, v) for m, v in zip(maps, values, strict=True)]
        roots = _solve(equations, list(unknowns), dict=True)
        if len(roots) != 1 or set(roots[0]) != set(unknowns):
            raise ModelError("the map has no unique symbolic inverse; give it explicitly "
                             "(M.inverse)")
        solved = roots[0]
    return tuple(solved[x] for x in unknowns)
