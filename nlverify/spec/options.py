"""Base model for check options in specs: unknown keys refused, numbers finite."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, ValidationInfo, field_validator

from nlverify.spec.models import strict_value


class CheckOptions(BaseModel):
    """Options of a check, as written under ``checks: {name: {...}}`` in a spec.

    Fields declared ``int``, ``float`` or ``bool`` (also in ``X | None`` and ``list[X]``)
    are strict: ``samples: 10.0``, ``samples: "10"`` or ``adversarial: 1`` are refused.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    @field_validator("*", mode="before")
    @classmethod
    def _strict_scalars(cls, value: Any, info: ValidationInfo) -> Any:
        field = cls.model_fields.get(info.field_name or "")
        return value if field is None else strict_value(field.annotation, value)
