"""Options of the ``lyapunov`` check, as written under ``checks: {lyapunov: {...}}``."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Literal

from pydantic import Field, field_validator

from nlverify.certify.registry import CERTIFICATE_NAMES
from nlverify.spec.models import strict_value
from nlverify.spec.options import CheckOptions

if TYPE_CHECKING:
    Certificate = str
else:  # the names of the registry, as a Literal: validated and listed in the JSON Schema
    Certificate = Literal[CERTIFICATE_NAMES]


def _boxes(value: Any) -> Any:
    """Each entry a [lo, hi] pair of numbers with lo < hi."""
    if isinstance(value, dict):
        for name, pair in value.items():
            strict_value(list[float], pair)
            if not (isinstance(pair, list) and len(pair) == 2):
                raise ValueError(f"{name}: expected [lo, hi], got {pair!r}")
            if not pair[0] < pair[1]:
                raise ValueError(f"{name}: expected lo < hi, got [{pair[0]}, {pair[1]}]")
    return value


class PolytopeOptions(CheckOptions):
    """A box of states and of parameters whose vertex Jacobians span the polytope."""

    states: dict[str, list[float]] = {}
    parameters: dict[str, list[float]] = {}

    _check = field_validator("states", "parameters", mode="before")(
        lambda cls, value: _boxes(value))


class LyapunovOptions(CheckOptions):
    """``certificates``: which to seek (default: the linearization and the ultimate bound,
    where they apply); ``epsilon``: V' ≤ −ε(V − c) outside the level set (ultimate bound),
    V' ≤ −ε|x − x*|² inside it (region of attraction); ``max_level``, ``tolerance``: the
    bisection on the level c of V (normalized so λ_max(P) = 1); ``polytope``: boxes of
    states and parameters for a common quadratic Lyapunov function; ``max_boxes``: the
    sub-boxes the polytope and contraction certificates may split their box into, where
    the Jacobian is enclosed rather than taken at vertices; ``region`` (per
    state) or ``radius`` (around x*): the box of the contraction certificate; ``degree``: of
    V in the ultimate bound (2: ξᵀPξ with P from the Lyapunov equation; 4, 6, 8: a
    polynomial V searched by SOS together with its multipliers, ε then searched on a grid
    instead of ``epsilon``); ``taylor_degree``: the degree of the Taylor model (Taylor
    polynomial plus Lagrange remainder terms) that stands for a smooth non-polynomial
    loop in the region of attraction, on ``region`` (or x* ± ``radius``)."""

    certificates: list[Certificate] | None = None
    epsilon: float = Field(1e-3, gt=0)
    max_level: float = Field(1e4, gt=1)
    tolerance: float = Field(1e-3, gt=0, lt=1)
    polytope: PolytopeOptions | None = None
    max_boxes: int = Field(64, ge=1, le=1024)
    region: dict[str, list[float]] = {}
    radius: float = Field(10.0, gt=0)
    degree: int = Field(2, ge=2, le=8)
    taylor_degree: int = Field(3, ge=1, le=6)

    _check = field_validator("region", mode="before")(lambda cls, value: _boxes(value))

    @field_validator("degree")
    @classmethod
    def _even(cls, value: int) -> int:
        if value % 2:
            raise ValueError(f"expected an even degree (2, 4, 6 or 8), got {value}")
        return value
