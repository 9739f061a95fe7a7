"""`nlverify validate`: specs checked (YAML, schema, expressions, model) without running."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

from nlverify.errors import NlverifyError
from nlverify.verdicts import Outcome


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


@dataclasses.dataclass(frozen=True)
class Validated:
    """The files validated, in the order given."""

    files: list[Validation]

    @property
    def exit_code(self) -> int:
        """0 when every file is valid, else 2 (a bad spec)."""
        return 0 if all(v.valid for v in self.files) else int(Outcome.USER_ERROR)

    def to_json(self) -> dict[str, Any]:
        return {"valid": [v.to_json() for v in self.files if v.valid],
                "invalid": [v.to_json() for v in self.files if not v.valid]}


def validate_specs(paths: Sequence[str]) -> Validated:
    """Validate every file given (one bad file does not stop the others); a spec found
    valid under this code before is not built again (:mod:`nlverify.app.validated`).

    Raises
    ------
    NlverifyError
        The error of the one file given when it is invalid (as every command reports
        one), and any error other than a bad spec.
    """
    from nlverify.app import validated
    from nlverify.pipeline import prepare_loaded
    from nlverify.spec.load import load_spec_file

    out = []
    for path in paths:
        try:
            loaded = load_spec_file(path)
            if not validated.seen(loaded):  # else valid under this code before: no rebuild
                prepare_loaded(loaded)
                validated.remember(loaded)
        except NlverifyError as exc:
            if exc.exit_code != 2:
                raise
            out.append(Validation(path, error=exc))
            continue
        out.append(Validation(path, loaded.spec.name, loaded.hash))
    if len(out) == 1 and out[0].error is not None:
        raise out[0].error
    return Validated(out)
