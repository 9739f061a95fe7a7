"""Plan a campaign: specs × scenarios as cases, each check of a case as one work unit.

Keys are deterministic: a case's from its spec's content hash and its scenario (the grid
values), a unit's from its case, its check and its resolved options. Every random draw of
a unit comes from ``SeedSequence([campaign seed, case key, check])``, so results do not
depend on the executor, the worker count or the order in which units finish.
"""

from __future__ import annotations

import dataclasses
import difflib
import glob
import hashlib
import itertools
import json
import math
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path as FsPath
from typing import Any

import numpy as np
import pydantic

from nlverify.campaign.cost import declared_states, estimated_cost
from nlverify.campaign.model import Entry, LoadedCampaign, Threshold, parse_threshold
from nlverify.campaign.reproduce import check_command
from nlverify.errors import UsageError
from nlverify.spec.load import LoadedSpec, load_spec_file, validate_part, validation_error
from nlverify.spec.options import merge_options
from nlverify.spec.overrides import Value, apply_overrides
from nlverify.units import WorkUnit
from nlverify.verdicts import Verdict

Scenario = tuple[tuple[str, Any], ...]
MAX_UNITS = 100_000
"""The most work units a campaign may plan (counted before any is built)."""


@dataclasses.dataclass(frozen=True)
class PlannedUnit:
    """One work unit of a case, under its deterministic key."""

    key: str
    case_key: str
    position: int  # within the case, in the spec's check order
    work: WorkUnit
    reproduce: str = ""  # the `nlverify check` command that computes the same unit
    cost: float = 0.0  # its expected simulated work (campaign.cost.estimated_cost)


@dataclasses.dataclass(frozen=True)
class Case:
    """One spec under one scenario: one JUnit testcase, judged on all its units."""

    id: str  # spec name, with the scenario's grid values in brackets
    key: str
    entry: int  # index of the campaign entry it comes from
    spec_name: str
    spec_file: str
    spec_hash: str
    scenario: Scenario
    expect: Mapping[str, Verdict]
    thresholds: tuple[Threshold, ...]
    units: tuple[PlannedUnit, ...]
    judge_unexpected: bool = True  # results without an expectation must pass


@dataclasses.dataclass(frozen=True)
class Plan:
    """Every case of a campaign, in the campaign's order."""

    loaded: LoadedCampaign
    cases: tuple[Case, ...]

    @property
    def units(self) -> tuple[PlannedUnit, ...]:
        return tuple(u for c in self.cases for u in c.units)


def digest(data: Any) -> str:
    """The first 16 hex digits of the SHA-256 of ``data`` as canonical JSON."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def unit_seed(campaign_seed: int, case_key: str, check: str) -> int:
    """The seed of a case's check: from the campaign seed and the case key, 63 bits."""
    entropy = [campaign_seed, int(case_key, 16), int(digest(check), 16)]
    state = np.random.SeedSequence(entropy).generate_state(2, np.uint32)
    return (int(state[0]) << 31) | (int(state[1]) >> 1)


def value_text(value: Any) -> str:
    """A grid value as it appears in case names: 1.05, 400, rk4, true."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:.12g}"
    return str(value)


def plan_campaign(loaded: LoadedCampaign) -> Plan:
    """Expand every entry into cases and units, validating everything before anything runs.

    Raises
    ------
    SpecError
        For a path or glob that matches nothing, a spec that does not validate, an axis
        that is neither a parameter nor an option of a check the case runs, an option
        value the check refuses, or a case listed twice; located in the campaign file
        (or in the spec file, for the spec's own errors).
    """
    from nlverify.checks.registry import load_all

    registry = load_all()
    cases: list[Case] = []
    seen: dict[str, str] = {}
    for i, entry in enumerate(loaded.campaign.specs):
        matched: set[int] = set()
        for spec_path in _spec_files(loaded, i, entry):
            spec = load_spec_file(spec_path)
            for case in _cases(loaded, i, entry, spec, registry, matched,
                               sum(len(c.units) for c in cases)):
                if case.key in seen:
                    raise loaded.error(f"the case {case.id} ({spec.file}) is planned twice "
                                       f"(also by {seen[case.key]})", ("specs", i, "path"))
                seen[case.key] = f"specs[{i}]"
                cases.append(case)
        for k, item in enumerate(entry.scenarios):
            if k not in matched:  # a typo in 'when' or 'spec' would silently judge nothing
                raise loaded.error("matches no scenario of this entry"
                                   + (f" (spec {item.spec})" if item.spec else ""),
                                   ("specs", i, "scenarios", k, "when"),
                                   "the values must be on the grid, written as in 'axes'")
    return Plan(loaded, tuple(cases))


def _spec_files(loaded: LoadedCampaign, i: int, entry: Entry) -> list[str]:
    pattern = FsPath(entry.path)
    full = pattern if pattern.is_absolute() else loaded.folder / pattern
    if glob.has_magic(entry.path):
        files = sorted(p for p in glob.glob(str(full)) if FsPath(p).is_file())
        if not files:
            raise loaded.error(f"'{entry.path}' matches no file (relative to "
                               f"{loaded.folder or '.'})", ("specs", i, "path"))
        return files
    if not full.is_file():
        raise loaded.error(f"'{entry.path}': no such spec file (paths are relative to the "
                           f"campaign file's folder, {loaded.folder})", ("specs", i, "path"))
    return [str(full)]


def _scenarios(entry: Entry) -> list[Scenario]:
    if entry.grid is None:
        return [()]
    axes = list(entry.grid.axes.items())
    rows: Iterable[tuple[Any, ...]]
    if entry.grid.mode == "zip":
        rows = zip(*(values for _, values in axes), strict=True)
    else:
        rows = itertools.product(*(values for _, values in axes))
    return [tuple(zip((name for name, _ in axes), row, strict=True)) for row in rows]


def _is_option(axis: str, registry: Mapping[str, Any]) -> bool:
    """``CHECK.OPTION`` (the first part names a registered check), else a ``--set`` name."""
    head, dot, _ = axis.partition(".")
    return bool(dot) and head in registry


def _cases(loaded: LoadedCampaign, i: int, entry: Entry, spec: LoadedSpec,
           registry: Mapping[str, Any], matched: set[int], planned: int) -> list[Case]:
    """The cases of one spec of an entry; ``planned``: the units of the cases before."""
    spec_checks = spec.spec.check_options()
    checks = list(spec_checks) if entry.checks is None else entry.checks
    for j, name in enumerate(checks):
        if name in checks[:j]:  # its units would share one key
            raise loaded.error(f"the check '{name}' is listed twice", ("specs", i, "checks", j))
        if name not in registry:  # a check the spec does not list runs with its defaults
            close = difflib.get_close_matches(name, list(registry), n=1)
            raise loaded.error(f"unknown check '{name}' (available: {', '.join(registry)})",
                               ("specs", i, "checks", j),
                               f"did you mean '{close[0]}'?" if close else "")
    for name in entry.options:
        if name not in checks:
            raise loaded.error(f"options for '{name}', which this entry does not run "
                               f"(checks: {', '.join(checks)})", ("specs", i, "options", name))
    for axis in (entry.grid.axes if entry.grid else {}):
        if _is_option(axis, registry) and axis.partition(".")[0] not in checks:
            raise loaded.error(f"the axis '{axis}' sets an option of "
                               f"'{axis.partition('.')[0]}', which this entry does not run "
                               f"(checks: {', '.join(checks)})",
                               ("specs", i, "grid", "axes", axis))
    # Counted before any unit is built: a huge plan (chunk: 1 of a million samples) is
    # refused at once instead of being built in memory for minutes.
    resolved = []
    for scenario in _scenarios(entry):
        overrides = _overrides(loaded, i, spec, scenario, registry)
        options = {check: _options(loaded, i, entry, spec, registry[check], check, scenario)
                   for check in checks}
        planned += sum(_chunk_count(entry, check, options[check]) for check in checks)
        if planned > MAX_UNITS:
            raise loaded.error(f"the campaign has more than {MAX_UNITS} work units",
                               ("specs", i, "chunk" if entry.chunk else "path"),
                               "a larger chunk, a smaller grid, or several campaigns")
        resolved.append((scenario, overrides, options))
    out = []
    states = declared_states(spec)
    for scenario, overrides, options_of in resolved:
        key = digest([spec.hash, [list(item) for item in scenario]])
        units: list[PlannedUnit] = []
        for check in checks:
            options = options_of[check]
            seed = unit_seed(loaded.campaign.seed, key, check)
            campaign_set = [*entry.options.get(check, {}), *_axis_options(check, scenario)]
            for index_range in _chunks(entry, check, options):
                work = WorkUnit(spec_text=spec.text, spec_hash=spec.hash, spec_file=spec.file,
                                overrides=overrides, check=check, options=options, seed=seed,
                                index_range=index_range)
                unit_key = digest([key, check, options,
                                   None if index_range is None else list(index_range)])
                units.append(PlannedUnit(unit_key, key, len(units), work,
                                         check_command(work, campaign_set),
                                         estimated_cost(check, options, states)))
        expect, thresholds = _expectations(loaded, i, entry, spec, options_of, scenario,
                                           matched)
        name = spec.spec.name
        if scenario:
            name += "[" + ",".join(f"{a}={value_text(v)}" for a, v in scenario) + "]"
        out.append(Case(name, key, i, spec.spec.name, spec.file, spec.hash, scenario, expect,
                        thresholds, tuple(units), entry.unexpected == "fail"))
    return out


def _chunk_count(entry: Entry, check: str, options: Mapping[str, Any]) -> int:
    """How many units the check is split into (``entry.chunk`` random cases each)."""
    samples = options.get("samples")
    if check != "montecarlo" or entry.chunk is None or not isinstance(samples, int):
        return 1
    return max(1, math.ceil(samples / entry.chunk))


def _chunks(entry: Entry, check: str, options: Mapping[str, Any]
            ) -> Iterator[tuple[int, int] | None]:
    """The index ranges of a montecarlo check's random cases, ``entry.chunk`` per unit
    (all chunks share the case's seed, so together they try exactly what one unit would;
    the adversarial stages run in the first)."""
    if _chunk_count(entry, check, options) == 1:
        yield None
        return
    samples, chunk = int(options["samples"]), int(entry.chunk or 1)
    for start in range(0, samples, chunk):
        yield start, min(start + chunk, samples)


def _overrides(loaded: LoadedCampaign, i: int, spec: LoadedSpec, scenario: Scenario,
               registry: Mapping[str, Any]) -> tuple[tuple[str, Value], ...]:
    """The scenario's ``--set`` overrides, each refused (at its axis) as ``--set`` would."""
    pairs: list[tuple[str, Value]] = []
    for axis, value in scenario:
        if _is_option(axis, registry):
            continue
        if isinstance(value, bool):
            raise loaded.error(f"'{axis}' takes a number or a word, got {value_text(value)}",
                               ("specs", i, "grid", "axes", axis))
        pairs.append((axis, float(value) if isinstance(value, int | float) else str(value)))
        try:
            apply_overrides(spec, pairs[-1:])
        except UsageError as exc:
            raise loaded.error(f"{spec.spec.name}: {exc}", ("specs", i, "grid", "axes", axis)
                               ) from None
    return tuple(pairs)


def _options(loaded: LoadedCampaign, i: int, entry: Entry, spec: LoadedSpec, check: Any,
             name: str, scenario: Scenario) -> dict[str, Any]:
    """The check's options: the spec's, the entry's on top, then the scenario's axes."""
    axis_values = _axis_options(name, scenario)
    spec_options = spec.spec.check_options().get(name, {})
    raw = merge_options(merge_options(spec_options, entry.options.get(name, {})), axis_values)
    try:
        options = check.Options.model_validate(raw)
    except pydantic.ValidationError as exc:
        field = str(exc.errors()[0]["loc"][0]) if exc.errors()[0]["loc"] else ""
        if field in axis_values:
            path: tuple[str | int, ...] = ("specs", i, "grid", "axes", f"{name}.{field}")
        elif field in entry.options.get(name, {}):
            path = ("specs", i, "options", name, field)
        else:  # the spec's own option is wrong: located in the spec file
            validate_part(spec, check.Options, raw, ("checks", name))
            path = ("specs", i, "options", name)
        error = validation_error(exc, raw, {}, loaded.file, model=check.Options)
        where = ", ".join(f"{a}={value_text(v)}" for a, v in scenario)
        raise loaded.error(f"{name}: {error.field}: {error.message}"
                           + (f" (at {where})" if where else ""), path, error.hint) from None
    return dict(options.model_dump(mode="json"))


def _axis_options(check: str, scenario: Scenario) -> dict[str, Any]:
    """The options of ``check`` that the scenario's axes set (``montecarlo.samples``)."""
    return {axis.partition(".")[2]: v for axis, v in scenario
            if axis.partition(".")[0] == check and "." in axis}


def _expectations(loaded: LoadedCampaign, i: int, entry: Entry, spec: LoadedSpec,
                  options_of: Mapping[str, Mapping[str, Any]], scenario: Scenario,
                  matched: set[int]) -> tuple[dict[str, Verdict], tuple[Threshold, ...]]:
    """The case's expected verdicts and thresholds: the entry's (else the spec's), then
    those of every ``scenarios`` item whose ``when`` matches; ``options_of``: each check
    the case runs, with its resolved options."""
    checks = list(options_of)
    if entry.expect is None:  # the spec's own, for the checks this entry runs
        expect = {k: v for k, v in spec.spec.expect.items() if k.partition(":")[0] in checks}
    else:
        expect = dict(entry.expect)
        _known(loaded, checks, [(k, ("specs", i, "expect", k)) for k in expect])
    texts: list[tuple[str, tuple[str | int, ...]]] = [
        (t, ("specs", i, "metrics", j)) for j, t in enumerate(entry.metrics)]
    values = dict(scenario)
    axes = set(entry.grid.axes) if entry.grid else set()
    for k, item in enumerate(entry.scenarios):
        for axis in item.when:
            if axis not in axes:
                raise loaded.error(f"'{axis}' is not an axis of this entry's grid (axes: "
                                   f"{', '.join(sorted(axes)) or 'none'})",
                                   ("specs", i, "scenarios", k, "when", axis))
        if item.spec in (None, spec.spec.name) and \
                all(values[a] == v for a, v in item.when.items()):
            matched.add(k)
            _known(loaded, checks, [(key, ("specs", i, "scenarios", k, "expect", key))
                                    for key in item.expect])
            expect.update(item.expect)
            texts += [(t, ("specs", i, "scenarios", k, "metrics", j))
                      for j, t in enumerate(item.metrics)]
    thresholds = []
    for text, path in texts:
        threshold = parse_threshold(text)
        _known(loaded, checks, [(threshold.check, path)])
        _producible(loaded, threshold, options_of[threshold.check], path)
        thresholds.append(threshold)
    return expect, tuple(thresholds)


def _producible(loaded: LoadedCampaign, threshold: Threshold, options: Mapping[str, Any],
                path: tuple[str | int, ...]) -> None:
    """Refuse a threshold on a metric its check cannot produce: it would fail the case
    only after every unit ran."""
    from nlverify.checks.metric_names import DECLARED, unknown_metric

    declared = DECLARED.get(threshold.check)
    hint = None if declared is None else unknown_metric(threshold.metric, declared, options)
    if hint is not None:
        raise loaded.error(f"'{threshold.text}': the {threshold.check} check produces no "
                           f"metric '{threshold.metric}'", path, hint)


def _known(loaded: LoadedCampaign, checks: list[str],
           keys: list[tuple[str, tuple[str | int, ...]]]) -> None:
    """Refuse an expectation (``check`` or ``check:target``) of a check not run."""
    for key, path in keys:
        check = key.partition(":")[0]
        if check not in checks:
            raise loaded.error(f"expects a result of '{check}', which this entry does not "
                               f"run (checks: {', '.join(checks)})", path)


__all__ = ["Case", "Plan", "PlannedUnit", "digest", "plan_campaign",
           "unit_seed", "value_text"]
