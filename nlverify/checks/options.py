"""Base model for check options in specs: unknown keys refused, numbers finite."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class CheckOptions(BaseModel):
    """Options of a check, as written under ``checks: {name: {...}}`` in a spec."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
