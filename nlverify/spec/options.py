"""Base model for check options in specs: unknown keys refused, numbers finite; merging
option blocks given in several places (the spec, a flag, a campaign)."""

from __future__ import annotations

from collections.abc import Mapping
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


def merge_options(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with ``override`` on top, nested option blocks merged key by key.

    ``--bisect u2`` sets the channel of the spec's ``bisect:`` block and keeps its sign and
    tolerance; a campaign's options go over the spec's the same way.
    """
    out = dict(base)
    for key, value in override.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge_options(out[key], value)
        else:
            out[key] = value
    return out
