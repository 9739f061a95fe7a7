"""Registry of the functions an expression may call, each declaring what is known of it.

The incremental-stability analysis reads the declared properties (bounded, total, odd,
globally Lipschitz, smooth, continuous) to prove what sampling can only suggest; nothing
else in the package keeps a list of functions or of their properties. Every analysis
that differentiates asks :func:`kinks` (or :func:`is_smooth`) first: a function declared
non-smooth has no derivative at its kinks, and sympy's derivative there (Heaviside with
H(0) = 1/2) is the average of the pieces', not a Jacobian. sympy is imported only when a function
is built, so the syntax check of the spec loader does not pay for importing it.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import sympy as sp


PROPERTIES = ("bounded", "total", "odd", "lipschitz", "smooth", "continuous", "sector",
              "slope")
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
    smooth
        Continuously differentiable wherever it is defined. False for a function with
        kinks (abs, min, max, sat) or jumps (sign).
    continuous
        Continuous wherever it is defined. False for a function with jumps (sign).
    sector
        [α, β] (exact decimals, as text) with α ≤ h(u)/u ≤ β for every real u ≠ 0 and
        h(0) = 0, or None (absolute-stability certificates, :mod:`nlverify.certify.lure`).
    slope
        [μ₁, μ₂] with μ₁ ≤ (h(u) − h(v))/(u − v) ≤ μ₂ for every real u ≠ v, or None: the
        sector of h(σ + d) − h(d) about any point d.
    """

    name: str
    min_args: int
    max_args: int | None  # None: variadic
    sympy_name: str  # the sympy class it builds, or "sat"
    bounded: bool
    total: bool
    odd: bool
    lipschitz: float | None
    smooth: bool
    continuous: bool
    sector: tuple[str, str] | None
    slope: tuple[str, str] | None

    def build(self, *args: sp.Expr) -> sp.Expr:
        """The sympy expression of this function applied to ``args``."""
        import sympy as sp

        if self.sympy_name == "sat":
            # sat(u) = clip(u, -1, 1), written with Min/Max so every printer understands it.
            return sp.Min(sp.Max(args[0], -1), 1)
        built: sp.Expr = getattr(sp, self.sympy_name)(*args)
        return built


def _unary(name: str, sympy_name: str, *, bounded: bool, total: bool, odd: bool,
           lipschitz: float | None, smooth: bool = True, continuous: bool = True,
           sector: tuple[str, str] | None = None, slope: tuple[str, str] | None = None
           ) -> KnownFunction:
    return KnownFunction(name=name, min_args=1, max_args=1, sympy_name=sympy_name,
                         bounded=bounded, total=total, odd=odd, lipschitz=lipschitz,
                         smooth=smooth, continuous=continuous, sector=sector, slope=slope)


_UNIT = ("0", "1")  # tanh, atan, sat: h(u)/u and h' lie in [0, 1]
# sin(u)/u ≥ −0.21723362821... (at tan u = u, u ≈ 4.4934), rounded outward


KNOWN_FUNCTIONS: dict[str, KnownFunction] = {
    f.name: f
    for f in (
        _unary("sin", "sin", bounded=True, total=True, odd=True, lipschitz=1.0,
               sector=("-0.2173", "1"), slope=("-1", "1")),
        _unary("cos", "cos", bounded=True, total=True, odd=False, lipschitz=1.0,
               slope=("-1", "1")),
        _unary("tan", "tan", bounded=False, total=False, odd=True, lipschitz=None),
        _unary("exp", "exp", bounded=False, total=True, odd=False, lipschitz=None),
        _unary("log", "log", bounded=False, total=False, odd=False, lipschitz=None),
        _unary("sqrt", "sqrt", bounded=False, total=False, odd=False, lipschitz=None),
        _unary("tanh", "tanh", bounded=True, total=True, odd=True, lipschitz=1.0,
               sector=_UNIT, slope=_UNIT),
        _unary("atan", "atan", bounded=True, total=True, odd=True, lipschitz=1.0,
               sector=_UNIT, slope=_UNIT),
        _unary("abs", "Abs", bounded=False, total=True, odd=False, lipschitz=1.0,
               smooth=False, sector=("-1", "1"), slope=("-1", "1")),
        _unary("sign", "sign", bounded=True, total=True, odd=True, lipschitz=None,
               smooth=False, continuous=False),
        _unary("sat", "sat", bounded=True, total=True, odd=True, lipschitz=1.0, smooth=False,
               sector=_UNIT, slope=_UNIT),
        KnownFunction(name="min", min_args=2, max_args=None, sympy_name="Min", bounded=False,
                      total=True, odd=False, lipschitz=1.0, smooth=False, continuous=True,
                      sector=None, slope=None),
        KnownFunction(name="max", min_args=2, max_args=None, sympy_name="Max", bounded=False,
                      total=True, odd=False, lipschitz=1.0, smooth=False, continuous=True,
                      sector=None, slope=None),
    )
}

# diff(expr, var[, order]) is handled by the parser itself (its second argument is a name).
SPECIAL_FORMS = frozenset({"diff"})

RESERVED_NAMES = frozenset(KNOWN_FUNCTIONS) | SPECIAL_FORMS | frozenset({"t", "pi"})


@functools.cache
def _nonsmooth_classes() -> tuple[tuple[type, ...], tuple[type, ...]]:
    """(every sympy class that is not smooth, those of them that jump), from the
    declarations above; sympy's own piecewise forms, which differentiation and
    simplification produce from them, are added to both."""
    import sympy as sp

    x = sp.symbols("x1:3", real=True)
    kinked: set[type] = {sp.Heaviside, sp.Piecewise, sp.DiracDelta}
    jumping: set[type] = {sp.Heaviside, sp.Piecewise, sp.DiracDelta}
    for known in KNOWN_FUNCTIONS.values():
        if known.smooth:
            continue
        built = known.build(*x[:known.min_args])
        classes = {type(node) for node in sp.preorder_traversal(built) if not node.is_Atom}
        kinked |= classes
        if not known.continuous:
            jumping |= classes
    return tuple(kinked), tuple(jumping)


def kinks(expr: sp.Basic) -> set[sp.Basic]:
    """The sub-expressions of ``expr`` that are not smooth (a declared non-smooth function
    applied, or a piecewise form sympy made of one)."""
    import sympy as sp

    kinked, _ = _nonsmooth_classes()
    return {node for node in sp.preorder_traversal(expr) if isinstance(node, kinked)}


def jumps(expr: sp.Basic) -> set[sp.Basic]:
    """The sub-expressions of ``expr`` that are not continuous (sign, Heaviside, ...)."""
    import sympy as sp

    _, jumping = _nonsmooth_classes()
    return {node for node in sp.preorder_traversal(expr) if isinstance(node, jumping)}


def is_smooth(expr: sp.Basic) -> bool:
    """True when nothing in ``expr`` is declared non-smooth, so its derivatives are
    derivatives everywhere it is defined."""
    return not kinks(expr)


@dataclasses.dataclass(frozen=True)
class Application:
    """A registered scalar function applied to one argument, found in an expression."""

    function: KnownFunction
    node: sp.Expr  # the whole application, e.g. Min(Max(x, -1), 1) for sat(x)
    argument: sp.Expr


def sector_applications(expr: sp.Basic) -> list[Application]:
    """The applications in ``expr`` of unary functions that declare a sector or a slope
    (tanh, atan, sat, sin, cos, abs), outermost first; a node is one when building the
    function of one of its own sub-expressions gives the node back exactly."""
    import sympy as sp

    x = sp.Dummy("x")
    templates = [(known, type(known.build(x))) for known in KNOWN_FUNCTIONS.values()
                 if known.max_args == 1 and (known.sector or known.slope)]
    found: list[Application] = []
    seen: set[sp.Basic] = set()
    for node in sp.preorder_traversal(expr):
        if node in seen or node.is_Atom:
            continue
        for known, cls in templates:
            if not isinstance(node, cls):
                continue
            # the smallest such argument: sat(x) is also sat(max(x, -1))
            arguments = [a for a in sp.preorder_traversal(node)
                         if a is not node and known.build(a) == node]
            if arguments:
                seen.add(node)
                found.append(Application(known, node, min(arguments, key=sp.count_ops)))
                break
    return found
