"""Registry of the functions an expression may call, each declaring what is known of it.

The incremental-stability analysis reads the declared properties (bounded, globally
Lipschitz) to prove what sampling can only suggest. sympy is imported only when a function
is built, so the syntax check of the spec loader does not pay for importing it.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import sympy as sp


@dataclasses.dataclass(frozen=True)
class KnownFunction:
    """One whitelisted function: its arity, its sympy form and its global properties."""

    name: str
    min_args: int
    max_args: int | None  # None: variadic
    sympy_name: str  # the sympy class it builds, or "sat"
    bounded: bool = False  # |h(u)| <= const for all u
    lipschitz: bool = False  # globally Lipschitz
    lipschitz_constant: float | None = None
    odd: bool = False

    def build(self, *args: sp.Expr) -> sp.Expr:
        """The sympy expression of this function applied to ``args``."""
        import sympy as sp

        if self.sympy_name == "sat":
            # sat(u) = clip(u, -1, 1), written with Min/Max so every printer understands it.
            return sp.Min(sp.Max(args[0], -1), 1)
        built: sp.Expr = getattr(sp, self.sympy_name)(*args)
        return built


KNOWN_FUNCTIONS: dict[str, KnownFunction] = {
    f.name: f
    for f in (
        KnownFunction("sin", 1, 1, "sin", bounded=True, lipschitz=True, lipschitz_constant=1.0,
                      odd=True),
        KnownFunction("cos", 1, 1, "cos", bounded=True, lipschitz=True, lipschitz_constant=1.0),
        KnownFunction("tan", 1, 1, "tan", odd=True),
        KnownFunction("exp", 1, 1, "exp"),
        KnownFunction("log", 1, 1, "log"),
        KnownFunction("sqrt", 1, 1, "sqrt"),
        KnownFunction("tanh", 1, 1, "tanh", bounded=True, lipschitz=True,
                      lipschitz_constant=1.0, odd=True),
        KnownFunction("atan", 1, 1, "atan", bounded=True, lipschitz=True,
                      lipschitz_constant=1.0, odd=True),
        KnownFunction("abs", 1, 1, "Abs", lipschitz=True, lipschitz_constant=1.0),
        KnownFunction("sign", 1, 1, "sign", bounded=True, odd=True),
        KnownFunction("sat", 1, 1, "sat", bounded=True, lipschitz=True, lipschitz_constant=1.0,
                      odd=True),
        KnownFunction("min", 2, None, "Min", lipschitz=True, lipschitz_constant=1.0),
        KnownFunction("max", 2, None, "Max", lipschitz=True, lipschitz_constant=1.0),
    )
}

# diff(expr, var[, order]) is handled by the parser itself (its second argument is a name).
SPECIAL_FORMS = frozenset({"diff"})

RESERVED_NAMES = frozenset(KNOWN_FUNCTIONS) | SPECIAL_FORMS | frozenset({"t", "pi"})
