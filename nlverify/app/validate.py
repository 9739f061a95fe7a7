"""`nlverify validate`: specs checked (YAML, schema, expressions, model) without running."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

from nlverify.errors import NlverifyError


@dataclasses.dataclass(frozen=True)
class Validation:
    """One file's outcome: its name and hash, or the error that refused it."""

    file: str
    name: str | None = None
    hash: str | None = None
    error: NlverifyError | None = None

    @property
    def valid(self) -> bool:
        return self.error is None

    def to_json(self) -> dict[str, Any]:
        return {"file": self.file, "valid": self.valid, "name": self.name, "hash": self.hash,
                "error": None if self.error is None else self.error.to_json()}


def validate_specs(paths: Sequence[str]) -> list[Validation]:
    """Validate every file given (one bad file does not stop the others)."""
    from nlverify.pipeline import prepare

    out = []
    for path in paths:
        try:
            prepared = prepare(path)
        except NlverifyError as exc:
            if exc.exit_code != 2:
                raise
            out.append(Validation(path, error=exc))
            continue
        out.append(Validation(path, prepared.loaded.spec.name, prepared.loaded.hash))
    return out
