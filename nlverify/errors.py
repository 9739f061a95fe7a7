"""The tool's exceptions. Each owns its exit code; user errors exit 2, runtime ones 4."""

from __future__ import annotations

import dataclasses
from typing import Any


class NlverifyError(Exception):
    """Base of every error the tool raises on purpose."""

    exit_code = 4

    def to_json(self) -> dict[str, Any]:
        """One JSON object with the same keys for every error (``--json``)."""
        return {"error": type(self).__name__, "file": None, "line": None, "col": None,
                "field": "", "message": str(self), "hint": "", "text": str(self),
                "exit_code": self.exit_code}


class UserError(NlverifyError):
    """The spec or the command line is wrong; nothing was run or written."""

    exit_code = 2


@dataclasses.dataclass
class Location:
    """Where in a spec file something stands (1-based line and column)."""

    file: str = "<spec>"
    line: int | None = None
    col: int | None = None

    def __str__(self) -> str:
        parts = [self.file]
        if self.line is not None:
            parts.append(str(self.line))
            if self.col is not None:
                parts.append(str(self.col))
        return ":".join(parts)


class SpecError(UserError):
    """A spec file is malformed or inconsistent: carries file, line, column and field path."""

    def __init__(
        self,
        message: str,
        *,
        file: str = "<spec>",
        line: int | None = None,
        col: int | None = None,
        field: str = "",
        hint: str = "",
    ) -> None:
        self.message = message
        self.location = Location(file, line, col)
        self.field = field
        self.hint = hint
        super().__init__(self.render())

    def render(self) -> str:
        head = f"{self.location}: "
        if self.field:
            head += f"{self.field}: "
        text = head + self.message
        if self.hint:
            text += f" ({self.hint})"
        return text

    def to_json(self) -> dict[str, Any]:
        return {
            "error": "SpecError",
            "file": self.location.file,
            "line": self.location.line,
            "col": self.location.col,
            "field": self.field,
            "message": self.message,
            "hint": self.hint,
            "text": self.render(),
            "exit_code": self.exit_code,
        }


class ExpressionError(UserError):
    """An expression in a spec uses something outside the expression language."""

    def __init__(self, message: str, *, expression: str = "", token: str = "") -> None:
        self.message = message
        self.expression = expression
        self.token = token
        super().__init__(message)

    def to_json(self) -> dict[str, Any]:
        return {**super().to_json(), "expression": self.expression, "token": self.token}


class ModelError(UserError):
    """The spec is syntactically valid but describes an ill-posed system."""

    def __init__(self, message: str, *, field: str = "") -> None:
        self.message = message
        self.field = field
        super().__init__(message)

    def to_json(self) -> dict[str, Any]:
        return {**super().to_json(), "field": self.field, "message": self.message}


class UsageError(UserError):
    """A command-line argument is wrong."""


class SolverError(NlverifyError):
    """A numerical solver failed in a way that is not a verdict."""


class StoreError(NlverifyError):
    """The results database cannot be opened, read or written."""


class Interrupted(NlverifyError):
    """Interrupted (Ctrl-C, 130; or SIGTERM, 143); what was finished is kept, as the
    message says."""

    exit_code = 130

    def __init__(self, message: str, *, exit_code: int = 130) -> None:
        super().__init__(message)
        self.exit_code = exit_code


class Terminated(KeyboardInterrupt):
    """SIGTERM reached a command that handles it as Ctrl-C (a CI job cancelled); exit 143."""

    exit_code = 128 + 15


def is_solver_panic(exc: BaseException) -> bool:
    """Whether ``exc`` is a compiled solver's internal failure: Clarabel (Rust, through
    pyo3) raises pyo3's ``PanicException``, a BaseException that ``except Exception``
    does not catch, for instance on an eigenvalue failure inside its PSD cone."""
    return type(exc).__name__ == "PanicException"
