"""The ``harmonics`` check: the steady-state spectrum of y and e = r − y at the harmonics
of a declared fundamental, and its reduction in dB against a baseline design.

The loop is simulated under the spec's declared periodic disturbances (zero on the other
channels) and its reference, past a settling time, then over two windows of ``periods``
whole periods each: the second gives the spectrum (:mod:`nlverify.analysis.spectrum`), the
first how far the loop still is from its steady state (the largest change in dB between
the two windows, over the harmonics that carry signal). The baseline is the same spec
with ``--set`` overrides (``baseline: {set: {follower: 0}}``) or another controller block
(``baseline: {controller: {tf: ...}}``), simulated the same way.

It is a measurement on one simulated trajectory, judged like a requirement
(docs/verdicts.md): ``falsified`` when a harmonic's reduction is below
``min_reduction_db`` by more than the measurement's uncertainty (the trajectory is the
counterexample: deterministic, the stored spec and disturbance reproduce it),
``no_counterexample`` when every one is above it by more than that, ``inconclusive`` in
between, when the loop is not in steady state, when it diverged, or when no threshold was
asked. It never proves.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from pydantic import BaseModel, Field, ValidationError, field_validator, model_validator

from nlverify.analysis.spectrum import Window, decibels, harmonic_amplitudes, sample
from nlverify.checks.registry import RunContext, register
from nlverify.errors import ModelError, NlverifyError, SpecError, UsageError
from nlverify.evidence import HarmonicsEvidence
from nlverify.falsify.options import Engine
from nlverify.model.system import System
from nlverify.sim.compiled_model import sim_model
from nlverify.sim.disturbances import DisturbanceBatch, declared
from nlverify.sim.engine import SimulationSettings, simulate_batch
from nlverify.sim.stepping import make_grid
from nlverify.spec.models import Controller
from nlverify.spec.options import CheckOptions
from nlverify.spec.overrides import SHORT_NAMES
from nlverify.verdicts import CheckResult, Verdict

MAX_HARMONICS = 100
STEADY_RELATIVE = 1e-6  # harmonics below this fraction of the largest carry no signal


class Baseline(CheckOptions):
    """The design the reduction is measured against: the same spec with another
    ``controller`` block (any controller form, as the spec's own), and/or these ``set``
    overrides (``--set NAME=VALUE``: a parameter, ``rate_hz``, ``r``, a dotted path)."""

    set: dict[str, float | str] = {}
    controller: dict[str, Any] | None = None

    @field_validator("controller")
    @classmethod
    def _a_controller(cls, value: dict[str, Any] | None) -> dict[str, Any] | None:
        if value is not None:
            try:
                Controller.model_validate(value)
            except ValidationError as exc:
                first = exc.errors()[0]
                where = ".".join(str(p) for p in first["loc"])
                raise ValueError(f"{where}: {first['msg']}" if where else first["msg"]
                                 ) from None
        return value

    @model_validator(mode="after")
    def _names_a_design(self) -> Baseline:
        if not self.set and self.controller is None:
            raise ValueError("give the baseline's set: {NAME: VALUE} or controller: {...}")
        return self


class HarmonicsOptions(CheckOptions):
    """Steady-state harmonics of y and e = r − y at k·``fundamental_hz``, k = 1 …
    ``count``, over ``periods`` whole periods after ``settle`` seconds (rounded up to
    whole periods); with a ``baseline``, the reduction in dB, judged against
    ``min_reduction_db`` (one number, or one per harmonic)."""

    fundamental_hz: float = Field(gt=0)
    count: int = Field(7, ge=1, le=MAX_HARMONICS)
    baseline: Baseline | None = None
    min_reduction_db: float | list[float] | None = None
    settle: float = Field(10.0, ge=0)
    periods: int = Field(8, ge=1, le=10_000)
    dt: float | None = Field(None, gt=0)  # plant step of a continuous loop: default 1e-3
    substeps: int = Field(10, ge=1)  # plant steps per sample of a sampled controller
    steady_tolerance_db: float = Field(0.1, gt=0)
    engine: Engine = "fast"

    @model_validator(mode="after")
    def _threshold_needs_baseline(self) -> HarmonicsOptions:
        limit = self.min_reduction_db
        if limit is not None and self.baseline is None:
            raise ValueError("min_reduction_db is a reduction against a baseline: give "
                             "baseline: {set: {NAME: VALUE}}")
        if isinstance(limit, list) and len(limit) != self.count:
            raise ValueError(f"min_reduction_db gives {len(limit)} values for count = "
                             f"{self.count} harmonics: give one number or one per harmonic")
        return self


@dataclasses.dataclass(frozen=True)
class Spectrum:
    """One design's measured harmonics (amplitudes, not dB) of y and e in the final
    window and the change in dB from the window before (None: the loop diverged)."""

    y: np.ndarray
    e: np.ndarray
    change_db: float
    aligned: bool
    step: float


class HarmonicsCheck:
    name = "harmonics"
    description = ("steady-state harmonics of y and e = r − y at a declared fundamental "
                   "under the declared periodic disturbances, reduction in dB against a "
                   "baseline (--set variant)")
    Options: type[BaseModel] = HarmonicsOptions

    def accepts(self, system: System, options: HarmonicsOptions) -> str | None:
        _below_nyquist(system, options, "")
        if options.baseline is not None:
            for name in options.baseline.set:
                if not (name in system.parameters or name in SHORT_NAMES or name == "r"
                        or "." in name):
                    raise _located(system, ("checks", "harmonics", "baseline", "set", name),
                                   f"'{name}' names nothing to set: not a parameter of the "
                                   f"spec ({', '.join(sorted(system.parameters)) or 'none'})"
                                   ", rate_hz, method, r, or a dotted path such as "
                                   "u2.bound")
            if options.baseline.controller is not None:
                _vet_controller(system, options.baseline.controller,
                                tuple(options.baseline.set.items()))
        return None

    def run(self, system: System, options: HarmonicsOptions, context: RunContext
            ) -> list[CheckResult]:
        disturbance = declared(system.channels)
        own = measure(system, disturbance, options)
        base = None
        if options.baseline is not None:
            base_system = _baseline_system(system, options.baseline, context)
            _below_nyquist(base_system, options, "the baseline's ")
            base = measure(base_system, declared(base_system.channels), options)
        return [judge(system, options, own, base, disturbance)]


def _vet_controller(system: System, controller: dict[str, Any],
                    overrides: Sequence[tuple[str, float | str]]) -> None:
    """Build the baseline controller on the spec file as written, so that one that does
    not build is refused before anything runs."""
    from nlverify.spec.load import read_input_file

    try:
        text = read_input_file(system.spec_file).decode("utf-8")
    except (NlverifyError, OSError, UnicodeDecodeError):
        return  # no file to read (a stored text): the run builds it
    _with_controller(system, text, system.spec_file, controller, overrides)


def _located(system: System, path: tuple[str | int, ...], message: str) -> SpecError:
    """A SpecError at ``path`` of the spec file (unlocated when it cannot be read)."""
    from nlverify.spec.load import LoadedDocument, read_input_file
    from nlverify.spec.yamlsafe import load_yaml

    try:
        text = read_input_file(system.spec_file).decode("utf-8")
        document = LoadedDocument(text, system.spec_file, load_yaml(text, system.spec_file)[1])
    except (NlverifyError, OSError, UnicodeDecodeError):
        document = LoadedDocument("", system.spec_file or "<spec>", {})
    return document.error(message, path)


def _below_nyquist(system: System, options: HarmonicsOptions, whose: str) -> None:
    if system.sampling is None:
        return
    top = options.count * options.fundamental_hz
    nyquist = system.sampling.rate_hz / 2
    if top >= nyquist:
        raise _located(system, ("checks", "harmonics", "count"),
                       f"harmonic {options.count} of {options.fundamental_hz:g} Hz is at "
                       f"{top:g} Hz, not below {whose}controller's Nyquist frequency "
                       f"{nyquist:g} Hz (sampled at {system.sampling.rate_hz:g} Hz): at most "
                       f"{math.ceil(nyquist / options.fundamental_hz) - 1} harmonics")


def _baseline_system(system: System, baseline: Baseline, context: RunContext) -> System:
    """The spec's System with the baseline's controller block and overrides."""
    if context.rebuild is None:
        raise UsageError("harmonics: a baseline needs the spec to rebuild the system")
    if baseline.controller is None:
        try:
            return context.rebuild(baseline.set)
        except UsageError as exc:
            raise _located(system, ("checks", "harmonics", "baseline", "set"),
                           str(exc)) from None
    text = getattr(context.rebuild, "spec_text", None)
    if text is None:
        raise UsageError("harmonics: a baseline controller needs the spec's text")
    file = getattr(context.rebuild, "spec_file", system.spec_file)
    overrides = (*getattr(context.rebuild, "overrides", ()), *baseline.set.items())
    return _with_controller(system, text, file, baseline.controller, overrides)


def _with_controller(system: System, text: str, file: str, controller: dict[str, Any],
                     overrides: Sequence[tuple[str, float | str]]) -> System:
    """The spec ``text`` with another controller block, built like the spec itself."""
    import yaml

    from nlverify.model.build import build_system
    from nlverify.spec.load import load_spec_text
    from nlverify.spec.overrides import apply_overrides
    from nlverify.spec.yamlsafe import load_yaml

    tree = load_yaml(text, file)[0]
    tree["controller"] = controller
    try:
        applied = apply_overrides(load_spec_text(yaml.safe_dump(tree, sort_keys=False), file),
                                  tuple(overrides))
        return build_system(applied.loaded, applied.parameters)
    except (SpecError, UsageError, ModelError) as exc:
        said = (f"{exc.field}: {exc.message}" if isinstance(exc, SpecError | ModelError)
                else str(exc))
        raise _located(system, ("checks", "harmonics", "baseline", "controller"),
                       f"the baseline controller does not build: {said}") from None


def _window_plan(system: System, options: HarmonicsOptions) -> tuple[float, float, float]:
    """The settling time (whole periods), the horizon (settle + two windows) and the
    plant step: a continuous loop's step divides the period (and a multiple of the
    trace's stride does), so that the trace lands on every window instant."""
    period = 1.0 / options.fundamental_hz
    settle = _settle(options)
    horizon = settle + 2 * options.periods * period
    if system.sampling is not None:
        return settle, horizon, 0.0
    model = sim_model(system)
    n = max(1, math.ceil(period / (options.dt or 1e-3) - 1e-9))
    for _ in range(32):
        stride = make_grid(model, horizon, period / n, 1, None, 1e6).stride
        if n % stride == 0:
            break
        n = stride * math.ceil(n / stride)
    return settle, horizon, period / n


def measure(system: System, disturbance: DisturbanceBatch, options: HarmonicsOptions
            ) -> Spectrum | None:
    """The design's harmonics in the last window, and their change from the one before
    (None when the simulation diverged)."""
    settle, horizon, step = _window_plan(system, options)
    settings = SimulationSettings(horizon=horizon, dt=step or None, substeps=options.substeps,
                                  keep=("0",))
    result = simulate_batch(system, disturbance, settings, engine=options.engine)
    if result.diverged[0]:
        return None
    trace = result.traces["0"]
    t = trace.t
    signal = disturbance.select(np.zeros(len(t), dtype=int))
    w = signal.evaluate(t)
    e = system.loop.signal("e", t, trace.x, w)[:, 0]
    y = trace.y[:, 0]
    period = 1.0 / options.fundamental_hz
    spacing = float(np.median(np.diff(t)))
    per_period = max(2 * options.count + 2, round(period / spacing))
    windows = [Window(settle + k * options.periods * period, period, options.periods,
                      per_period) for k in (0, 1)]
    amplitudes, aligned = [], True
    for window in windows:
        ys, ok_y = sample(window, t, y)
        es, _ = sample(window, t, e)
        aligned = aligned and ok_y
        amplitudes.append((harmonic_amplitudes(ys, options.periods, options.count),
                           harmonic_amplitudes(es, options.periods, options.count)))
    (y0, e0), (y1, e1) = amplitudes
    change = max(_change(y0, y1), _change(e0, e1))
    grid_step = result.grid.h if result.grid is not None else spacing
    return Spectrum(y1, e1, change, aligned, grid_step)


def _change(before: np.ndarray, after: np.ndarray) -> float:
    """The largest |Δ dB| between two windows over the harmonics that carry signal."""
    carry = after > STEADY_RELATIVE * max(float(np.max(after)), 0.0)
    if not np.any(carry):
        return 0.0
    return float(np.max(np.abs(decibels(after[carry]) - decibels(before[carry]))))


def judge(system: System, options: HarmonicsOptions, own: Spectrum | None,
          base: Spectrum | None, disturbance: DisturbanceBatch) -> CheckResult:
    """The result: the metrics of both spectra and the verdict (see the module)."""
    count = options.count
    orders = list(range(1, count + 1))
    window = (f"{options.periods} periods of {1 / options.fundamental_hz:.6g} s after "
              f"{_settle(options):.6g} s")
    if own is None or (options.baseline is not None and base is None):
        which = "the design" if own is None else "the baseline"
        summary = f"{which} diverged under the declared disturbances: no steady state"
        return _result(Verdict.INCONCLUSIVE, summary, {}, HarmonicsEvidence(
            reason=summary, fundamental_hz=options.fundamental_hz, harmonics=orders,
            disturbance=disturbance.case(0)))
    metrics: dict[str, float] = {"fundamental_hz": options.fundamental_hz,
                                 "periods": options.periods, "steady_change_db":
                                 own.change_db if base is None else
                                 max(own.change_db, base.change_db)}
    y_db, e_db = decibels(own.y), decibels(own.e)
    for k, (a, b) in enumerate(zip(y_db, e_db, strict=True), start=1):
        metrics[f"harmonic{k}_db"] = float(a)
        metrics[f"error_harmonic{k}_db"] = float(b)
    evidence: dict[str, Any] = dict(
        fundamental_hz=options.fundamental_hz, harmonics=orders, y_db=y_db.tolist(),
        e_db=e_db.tolist(), settle=_settle(options), periods=options.periods,
        step=own.step, aligned=own.aligned, disturbance=disturbance.case(0))
    uncertainty = metrics["steady_change_db"]
    if base is None:
        summary = (f"harmonics of y at {options.fundamental_hz:g} Hz: "
                   + ", ".join(f"{v:.4g}" for v in y_db) + f" dB ({window}); no baseline, "
                   "nothing judged")
        return _result(Verdict.INCONCLUSIVE, summary, metrics,
                       HarmonicsEvidence(reason=summary, **evidence))
    reduction = decibels(base.y) - y_db
    for k, (a, b, c) in enumerate(zip(decibels(base.y), reduction,
                                      decibels(base.e) - e_db, strict=True), start=1):
        metrics[f"baseline_harmonic{k}_db"] = float(a)
        metrics[f"harmonic{k}_reduction_db"] = float(b)
        metrics[f"error_harmonic{k}_reduction_db"] = float(c)
    metrics["min_reduction_db"] = float(np.min(reduction))
    evidence.update(baseline=_described(options.baseline),
                    baseline_y_db=decibels(base.y).tolist(),
                    baseline_e_db=decibels(base.e).tolist(),
                    aligned=own.aligned and base.aligned)
    said = ", ".join(f"{v:.4g}" for v in reduction)
    head = (f"reduction of y's harmonics 1-{count} of {options.fundamental_hz:g} Hz against "
            f"the baseline: {said} dB ({window}; the windows differ by at most "
            f"{uncertainty:.2g} dB)")
    verdict, why = _verdict(options, reduction, uncertainty)
    summary = f"{head}: {why}" if why else head
    return _result(verdict, summary, metrics, HarmonicsEvidence(reason=summary, **evidence))


def _described(baseline: Baseline | None) -> dict[str, float | str]:
    """The baseline's overrides, and its controller's form when it gives one."""
    if baseline is None:
        return {}
    form = [k for k in baseline.controller or {} if k != "sampling"]
    return {**baseline.set, **({"controller": form[0]} if form else {})}


def _settle(options: HarmonicsOptions) -> float:
    """The settling time rounded up to whole periods."""
    period = 1.0 / options.fundamental_hz
    return math.ceil(options.settle / period - 1e-9) * period


def _verdict(options: HarmonicsOptions, reduction: np.ndarray, uncertainty: float
             ) -> tuple[Verdict, str]:
    if uncertainty > options.steady_tolerance_db:
        return Verdict.INCONCLUSIVE, (
            f"not in steady state: the last two windows differ by {uncertainty:.3g} dB > "
            f"steady_tolerance_db {options.steady_tolerance_db:g} (raise settle)")
    limit = options.min_reduction_db
    if limit is None:
        return Verdict.INCONCLUSIVE, "no min_reduction_db: measured, nothing judged"
    limits = np.broadcast_to(np.asarray(limit, dtype=float), reduction.shape)
    below = np.flatnonzero(reduction + uncertainty < limits)
    if below.size:
        k = int(below[0])
        return Verdict.FALSIFIED, (
            f"harmonic {k + 1} is reduced by {reduction[k]:.4g} dB < min_reduction_db "
            f"{limits[k]:g} on the simulated trajectory (deterministic: the stored spec "
            "reproduces it)")
    close = np.flatnonzero(reduction - uncertainty < limits)
    if close.size:
        k = int(close[0])
        return Verdict.INCONCLUSIVE, (
            f"harmonic {k + 1}'s reduction {reduction[k]:.4g} dB is within the windows' "
            f"difference of min_reduction_db {limits[k]:g}")
    return Verdict.NO_COUNTEREXAMPLE, (
        "every harmonic is reduced by at least min_reduction_db on the simulated "
        "trajectory (a measurement, not a proof)")


def _result(verdict: Verdict, summary: str, metrics: dict[str, float],
            evidence: HarmonicsEvidence) -> CheckResult:
    return CheckResult("harmonics", "reduction", verdict, summary, metrics=metrics,
                       evidence=evidence)


register(HarmonicsCheck())
