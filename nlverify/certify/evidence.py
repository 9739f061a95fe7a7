"""The typed evidence of a certificate (the ``certificate`` kind of the contract).

Every field a report needs to redraw the certificate: the function V (text and, when
quadratic, its matrix), the certified level set, its region, the rate, margins, bounds,
the solver, its status and time, and how the certificate was re-verified.
"""

from __future__ import annotations

import math
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict

Method = Literal["lyapunov_equation", "lmi", "common_quadratic", "sos", "ultimate_bound",
                 "region_of_attraction", "contraction"]


def _number(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, dict):
        return {k: _number(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_number(v) for v in value]
    return value


class CertificateEvidence(BaseModel):
    """A Lyapunov, LMI, SOS or contraction certificate, or the reason there is none."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    kind: Literal["certificate"] = "certificate"
    method: Method
    states: list[str]
    V: str = ""
    P: list[list[float]] | None = None  # V = (x − x*)ᵀ P (x − x*)
    center: list[float] = []  # x*
    level: float | None = None  # the certified sublevel set V ≤ level
    region: dict[str, list[float]] = {}  # box per variable, [lo, hi]
    rate: float | None = None
    margins: dict[str, float] = {}
    bounds: dict[str, float] = {}
    solver: str = "CLARABEL"
    status: str = ""
    solve_time_s: float = 0.0
    rechecked: dict[str, Any] = {}
    samples: list[list[float]] = []

    def to_json(self) -> dict[str, Any]:
        return _number(self.model_dump())  # type: ignore[no-any-return]
