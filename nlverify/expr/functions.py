"""Registry of the functions an expression may call, each declaring what is known of it.

The incremental-stability analysis reads the declared properties (bounded, globally
Lipschitz) to prove what sampling can only suggest.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import sympy as sp


@dataclasses.dataclass(frozen=True)
class KnownFunction:
    """One whitelisted function: its arity, its sympy form and its global properties."""

    name: str
    min_args: int
    max_args: int | None  # None: variadic
    build: Callable[..., sp.Expr]
    bounded: bool = False  # |h(u)| <= const for all u
    lipschitz: bool = False  # globally Lipschitz
    lipschitz_constant: float | None = None
    odd: bool = False


def _sat(x: sp.Expr) -> sp.Expr:
    # sat(u) = clip(u, -1, 1), written with Min/Max so every printer understands it.
    return sp.Min(sp.Max(x, -1), 1)


KNOWN_FUNCTIONS: dict[str, KnownFunction] = {
    f.name: f
    for f in (
        KnownFunction("sin", 1, 1, sp.sin, bounded=True, lipschitz=True, lipschitz_constant=1.0,
                      odd=True),
        KnownFunction("cos", 1, 1, sp.cos, bounded=True, lipschitz=True, lipschitz_constant=1.0),
        KnownFunction("tan", 1, 1, sp.tan, odd=True),
        KnownFunction("exp", 1, 1, sp.exp),
        KnownFunction("log", 1, 1, sp.log),
        KnownFunction("sqrt", 1, 1, sp.sqrt),
        KnownFunction("tanh", 1, 1, sp.tanh, bounded=True, lipschitz=True,
                      lipschitz_constant=1.0, odd=True),
        KnownFunction("abs", 1, 1, sp.Abs, lipschitz=True, lipschitz_constant=1.0),
        KnownFunction("sign", 1, 1, sp.sign, bounded=True, odd=True),
        KnownFunction("sat", 1, 1, _sat, bounded=True, lipschitz=True, lipschitz_constant=1.0,
                      odd=True),
        KnownFunction("min", 2, None, sp.Min, lipschitz=True, lipschitz_constant=1.0),
        KnownFunction("max", 2, None, sp.Max, lipschitz=True, lipschitz_constant=1.0),
    )
}

# diff(expr, var[, order]) is handled by the parser itself (its second argument is a name).
SPECIAL_FORMS = frozenset({"diff"})

RESERVED_NAMES = frozenset(KNOWN_FUNCTIONS) | SPECIAL_FORMS | frozenset({"t", "pi"})
