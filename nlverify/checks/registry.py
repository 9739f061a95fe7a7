"""The registry of checks. Each check declares its options model and what it applies to.

A check module registers itself with :func:`register`. The checks' names are known without
importing their modules (:data:`CHECK_MODULES`): :func:`get_check` imports only the module
of the check asked for (they import scipy, cvxpy and the simulation engine), and
:func:`load_all` every one.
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
# each check's name and the module of nlverify.checks that registers it, in the order
# checks are listed
CHECK_MODULES = {"structure": "structure", "incremental": "incremental",
                 "montecarlo": "montecarlo", "lyapunov": "lyapunov", "lambda": "lambda_program",
                 "requirements": "requirements", "harmonics": "harmonics"}


def register(check: Check) -> Check:
    _CHECKS[check.name] = check
    return check


def load_all() -> dict[str, Check]:
    """Every registered check, by name, in :func:`check_names` order (not the order the
    modules happened to be imported in, which the commands run before decides)."""
    for name in CHECK_MODULES:
        get_check(name)
    return {name: _CHECKS[name] for name in check_names()}


def check_names() -> list[str]:
    """The name of every check, in order, without importing any check module."""
    return [*CHECK_MODULES, *(name for name in _CHECKS if name not in CHECK_MODULES)]


def get_check(name: str) -> Check | None:
    """The check of that name (its module imported now), or None."""
    if name not in _CHECKS and name in CHECK_MODULES:
        importlib.import_module(f"nlverify.checks.{CHECK_MODULES[name]}")
    return _CHECKS.get(name)
