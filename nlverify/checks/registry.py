"""The registry of checks. Each check declares its options model and what it applies to.

A check module registers itself with :func:`register`; :func:`load_all` imports every
check module so the registry is complete.
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable, Mapping
from typing import Any, Protocol

import pydantic

from nlverify.model.system import System
from nlverify.progress import Progress, no_progress
from nlverify.verdicts import CheckResult


@dataclasses.dataclass(frozen=True)
class RunContext:
    """What a check may use beyond the system: the seed, a progress callback, the
    run's overrides (``--set``, in order), ``rebuild(overrides)``, the spec's System with
    more overrides (for parameter sweeps; None when the check runs without a spec), and
    ``index_range``, the chunk of random cases a montecarlo search runs (None: all)."""

    seed: int = 0
    progress: Progress = no_progress
    overrides: Mapping[str, float | str] = dataclasses.field(default_factory=dict)
    rebuild: Callable[[Mapping[str, float | str]], System] | None = None
    index_range: tuple[int, int] | None = None


class Check(Protocol):
    """The interface every check implements."""

    name: str
    description: str
    Options: type[pydantic.BaseModel]

    def accepts(self, system: System, options: Any) -> str | None:
        """None when the check applies to this design with these options, else why not.

        Raises UsageError for options that contradict the design (a map or channel it
        does not have), so that every planned check is vetted before the first runs.
        """
        ...

    def run(self, system: System, options: Any, context: RunContext) -> list[CheckResult]: ...


_CHECKS: dict[str, Check] = {}
CHECK_MODULES = ("structure", "incremental", "montecarlo", "lyapunov", "lambda_program",
                 "requirements", "harmonics")


def register(check: Check) -> Check:
    _CHECKS[check.name] = check
    return check


def load_all() -> dict[str, Check]:
    """Every registered check, by name, in registration order."""
    for module in CHECK_MODULES:
        importlib.import_module(f"nlverify.checks.{module}")
    return dict(_CHECKS)


def get_check(name: str) -> Check | None:
    return load_all().get(name)
