"""Work units: one check of one spec (with its overrides), as data that pickles.

A :class:`WorkUnit` carries everything a worker process needs — the spec text, the
overrides, the check's options as resolved, the seed — and :func:`run_unit` is the one
pure function that computes it: the same unit gives the same results, bit for bit, in
any process and in any order. ``nlverify check`` runs its checks as units; batch
campaigns send them to process pools or Dask workers.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Collection, Mapping, Sequence
from typing import Any

from nlverify.checks.registry import RunContext, get_check
from nlverify.errors import ModelError, UsageError
from nlverify.model.build import Template, build_template, instantiate
from nlverify.model.system import System
from nlverify.progress import Progress, no_progress
from nlverify.spec.load import LoadedSpec, load_spec_text
from nlverify.spec.overrides import Applied, Value, apply_overrides
from nlverify.verdicts import CheckResult

Overrides = tuple[tuple[str, Value], ...]


@dataclasses.dataclass(frozen=True)
class WorkUnit:
    """One check of one spec with its overrides, ready to run anywhere.

    ``options`` are the check's options as resolved (defaults filled in, JSON data);
    ``index_range`` restricts a montecarlo search to the random cases with index in
    [start, stop) (the adversarial stages belong to the chunk that starts at 0); None runs
    the whole check.
    """

    spec_text: str
    spec_hash: str
    spec_file: str
    overrides: Overrides
    check: str
    options: Mapping[str, Any]
    seed: int
    index_range: tuple[int, int] | None = None

    @property
    def key(self) -> str:
        """A deterministic key: equal units have equal keys in every process."""
        data = json.dumps([self.spec_hash, [list(o) for o in self.overrides], self.check,
                           self.options, self.seed, self.index_range], sort_keys=True)
        return hashlib.sha256(data.encode("utf-8")).hexdigest()[:16]


@dataclasses.dataclass(frozen=True)
class Rebuild:
    """The spec's System with more overrides (a sweep's grid value); picklable.

    A parameter's value is substituted into the spec's built template (see
    :func:`built_system`): a sweep over a parameter builds the model once.
    """

    spec_text: str
    spec_file: str
    overrides: Overrides

    def __call__(self, extra: Mapping[str, Value]) -> System:
        return built_system(self.spec_text, self.spec_file, (*self.overrides, *extra.items()))[1]

    def symbolic(self, names: Collection[str]) -> System:
        """The spec's System with the parameters ``names`` left as symbols (the others as
        the overrides set them): the polytope certificate differentiates in them."""
        applied = apply_overrides(load_spec_text(self.spec_text, self.spec_file),
                                  self.overrides)
        return instantiate(template(applied), applied.parameters, symbolic=names)


# Per process: building a System (sympy) and compiling its functions (numba) costs seconds;
# a worker given many units of one spec builds it once, and its template (the System
# before parameter values) once for all the parameter values it is given.
_SYSTEMS: dict[tuple[str, str, Overrides], tuple[Applied, System]] = {}
_TEMPLATES: dict[tuple[str, str, Overrides], Template] = {}
_CACHE_LIMIT = 32


def built_system(spec_text: str, spec_file: str, overrides: Sequence[tuple[str, Value]] = ()
                 ) -> tuple[Applied, System]:
    """The spec with its overrides applied and its System, cached in this process.

    Raises
    ------
    SpecError, UsageError
        For a bad spec or override.
    """
    digest = hashlib.sha256(spec_text.encode("utf-8")).hexdigest()
    key = (digest, spec_file, tuple(overrides))
    if key not in _SYSTEMS:
        applied = apply_overrides(load_spec_text(spec_text, spec_file), overrides)
        # the spec as changed by the overrides that are not parameter values
        shape = (digest, spec_file, tuple(o for o in overrides if o[0] not in applied.parameters))
        if shape not in _TEMPLATES:
            _remember(_TEMPLATES, shape, template(applied))
        _remember(_SYSTEMS, key, (applied, build(applied, _TEMPLATES[shape])))
    return _SYSTEMS[key]


def _remember(cache: dict[Any, Any], key: Any, value: Any) -> None:
    if len(cache) >= _CACHE_LIMIT:
        cache.pop(next(iter(cache)))
    cache[key] = value


def template(applied: Applied) -> Template:
    """The spec's template (every parameter symbolic); a model error located in the spec."""
    loaded: LoadedSpec = applied.loaded
    try:
        return build_template(loaded)
    except ModelError as exc:
        raise loaded.error(exc.message, tuple(exc.field.split(".")) if exc.field else ()
                           ) from None


def build(applied: Applied, built: Template) -> System:
    """The System of a spec with its overrides, from its template; a model error located
    in the spec. The parameters the overrides set are runtime values of the simulation
    (one compiled model for every value: ``--set``, sweeps, campaign axes and replay
    share it); the others are folded into it."""
    loaded: LoadedSpec = applied.loaded
    try:
        system = instantiate(built, applied.parameters, runtime=applied.parameters)
    except ModelError as exc:
        raise loaded.error(exc.message, tuple(exc.field.split(".")) if exc.field else ()
                           ) from None
    if system.lambda_program is not None:
        from nlverify.youla.setup import lambda_setup

        lambda_setup(system, loaded.error)  # its errors located in the spec
    return system


def run_unit(unit: WorkUnit, progress: Progress = no_progress) -> list[CheckResult]:
    """Run one work unit: rebuild (or reuse) the System in this process, run the check.

    Raises
    ------
    UsageError
        When the unit names no registered check, or the check does not apply (units are
        planned only for checks that do).
    """
    check = get_check(unit.check)
    if check is None:
        raise UsageError(f"work unit {unit.key}: no check named '{unit.check}'")
    _, system = built_system(unit.spec_text, unit.spec_file, unit.overrides)
    options = check.Options.model_validate(dict(unit.options))
    reason = check.accepts(system, options)
    if reason is not None:
        raise UsageError(f"work unit {unit.key}: the check {unit.check} does not apply: "
                         f"{reason}")
    context = RunContext(seed=unit.seed, progress=progress, overrides=dict(unit.overrides),
                         rebuild=Rebuild(unit.spec_text, unit.spec_file, unit.overrides),
                         index_range=unit.index_range)
    return check.run(system, options, context)
