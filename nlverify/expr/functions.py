"""Registry of the functions an expression may call, each declaring what is known of it.

The incremental-stability analysis reads the declared properties (bounded, total, odd,
globally Lipschitz) to prove what sampling can only suggest; nothing else in the package
keeps a list of functions or of their properties. sympy is imported only when a function
is built, so the syntax check of the spec loader does not pay for importing it.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import sympy as sp


PROPERTIES = ("bounded", "total", "odd", "lipschitz")
"""What every registered function declares about itself (all are required fields)."""


@dataclasses.dataclass(frozen=True, kw_only=True)
class KnownFunction:
    """One whitelisted function: its arity, its sympy form and its global properties.

    Every property is a required field, so a function cannot be registered with one of
    them forgotten.

    Attributes
    ----------
    bounded
        sup over the reals of |h(u)| is finite.
    total
        Defined (real and finite) at every real argument.
    odd
        h(−u) = −h(u).
    lipschitz
        A global Lipschitz constant, or None when h is not globally Lipschitz.
    """

    name: str
    min_args: int
    max_args: int | None  # None: variadic
    sympy_name: str  # the sympy class it builds, or "sat"
    bounded: bool
    total: bool
    odd: bool
    lipschitz: float | None

    def build(self, *args: sp.Expr) -> sp.Expr:
        """The sympy expression of this function applied to ``args``."""
        import sympy as sp

        if self.sympy_name == "sat":
            # sat(u) = clip(u, -1, 1), written with Min/Max so every printer understands it.
            return sp.Min(sp.Max(args[0], -1), 1)
        built: sp.Expr = getattr(sp, self.sympy_name)(*args)
        return built


def _unary(name: str, sympy_name: str, *, bounded: bool, total: bool, odd: bool,
           lipschitz: float | None) -> KnownFunction:
    return KnownFunction(name=name, min_args=1, max_args=1, sympy_name=sympy_name,
                         bounded=bounded, total=total, odd=odd, lipschitz=lipschitz)


KNOWN_FUNCTIONS: dict[str, KnownFunction] = {
    f.name: f
    for f in (
        _unary("sin", "sin", bounded=True, total=True, odd=True, lipschitz=1.0),
        _unary("cos", "cos", bounded=True, total=True, odd=False, lipschitz=1.0),
        _unary("tan", "tan", bounded=False, total=False, odd=True, lipschitz=None),
        _unary("exp", "exp", bounded=False, total=True, odd=False, lipschitz=None),
        _unary("log", "log", bounded=False, total=False, odd=False, lipschitz=None),
        _unary("sqrt", "sqrt", bounded=False, total=False, odd=False, lipschitz=None),
        _unary("tanh", "tanh", bounded=True, total=True, odd=True, lipschitz=1.0),
        _unary("atan", "atan", bounded=True, total=True, odd=True, lipschitz=1.0),
        _unary("abs", "Abs", bounded=False, total=True, odd=False, lipschitz=1.0),
        _unary("sign", "sign", bounded=True, total=True, odd=True, lipschitz=None),
        _unary("sat", "sat", bounded=True, total=True, odd=True, lipschitz=1.0),
        KnownFunction(name="min", min_args=2, max_args=None, sympy_name="Min", bounded=False,
                      total=True, odd=False, lipschitz=1.0),
        KnownFunction(name="max", min_args=2, max_args=None, sympy_name="Max", bounded=False,
                      total=True, odd=False, lipschitz=1.0),
    )
}

# diff(expr, var[, order]) is handled by the parser itself (its second argument is a name).
SPECIAL_FORMS = frozenset({"diff"})

RESERVED_NAMES = frozenset(KNOWN_FUNCTIONS) | SPECIAL_FORMS | frozenset({"t", "pi"})
