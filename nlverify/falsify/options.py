"""Options of the ``montecarlo`` check, as written under ``checks: {montecarlo: {...}}``."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Literal

from pydantic import Field, field_validator, model_validator

from nlverify.errors import UsageError
from nlverify.falsify.sweep import monotone
from nlverify.sim.disturbances import family_options
from nlverify.sim.registry import CAMPAIGN_FAMILIES, ENGINE_NAMES, FAMILIES, FAMILY_NAMES
from nlverify.spec.models import ordered, strict_value
from nlverify.spec.options import CheckOptions

if TYPE_CHECKING:  # the Literals are built from the registry, which mypy cannot follow
    Family = str
    Engine = str
else:
    Family = Literal[FAMILY_NAMES]
    Engine = Literal[ENGINE_NAMES]


class Tracking(CheckOptions):
    """Optional tracking criteria: ``final`` bounds sup |r − y| over the final window
    [T − ``window``, T] (default the last tenth of the horizon), ``sup`` bounds
    sup |r − y| after the engine's transient."""

    final: float | None = Field(None, gt=0)
    sup: float | None = Field(None, gt=0)
    window: float | None = Field(None, gt=0)


class Bisect(CheckOptions):
    """Smallest falsifying amplitude of a scalar family on one channel.

    ``channel`` is a free disturbance channel (constant bias) or a generated one (its
    initial value d(0)); ``sign`` picks the direction(s); ``max_amplitude`` defaults to the
    channel's bound; the threshold is found to within ``tolerance``; ``criterion``
    ``bounded`` counts only escapes and unbounded growth as falsifying (not tracking).
    """

    channel: str = "u2"
    criterion: Literal["any", "bounded"] = "any"
    sign: Literal["negative", "positive", "both"] = "both"
    max_amplitude: float | None = Field(None, gt=0)
    tolerance: float = Field(0.005, gt=0)


class Sweep(CheckOptions):
    """A spec parameter (or ``rate_hz``, the controller's sampling rate) on a grid: per
    point a verdict; the passing intervals and the limit, reading the grid as written
    (from the nominal design outward, strictly increasing or strictly decreasing)."""

    parameter: str
    values: list[float] = Field(min_length=1, max_length=200)
    samples: int | None = Field(None, ge=1)

    @model_validator(mode="after")
    def _monotone(self) -> Sweep:
        if not monotone(self.values):
            raise ValueError("values must be strictly increasing or strictly decreasing as "
                             "written: the sweep starts at the nominal design and moves away "
                             "from it (write e.g. [-1, -2, -3] or [400, 20, 5])")
        return self


class AdaptiveOptions(CheckOptions):
    """What the montecarlo check asks of an adaptive loop beyond its nominal run and
    frozen twin: ``draws`` more runs with ψ̂(0) entries drawn uniformly in ``initial``
    ranges and spec or plant parameters (the true θ, γ) in ``parameters`` ranges; a limit
    ``peak_ratio`` on peak |y − r| against the frozen design's (an unacceptable
    transient falsifies); ``excitation`` the level α0 that λ_min of W's Gram matrix
    (1/L) ∫ W Wᵀ dt over the final window must reach to count as persistently exciting
    (the definition's ∫ W Wᵀ ≥ α0 L I, on that window)."""

    draws: int = Field(0, ge=0, le=1000)
    initial: dict[str, list[float]] = Field(default_factory=dict)
    parameters: dict[str, list[float]] = Field(default_factory=dict)
    peak_ratio: float | None = Field(None, gt=0)
    excitation: float = Field(1e-6, gt=0)

    @model_validator(mode="after")
    def _ranges(self) -> AdaptiveOptions:
        for field in ("initial", "parameters"):
            for name, span in getattr(self, field).items():
                if len(span) != 2:
                    raise ValueError(f"{field}.{name}: give a range [low, high]")
                ordered(span[0], span[1], f"{field}.{name}[0]", f"{field}.{name}[1]")
            if getattr(self, field) and not self.draws:
                raise ValueError(f"{field} gives ranges to draw from: set draws as well")
        return self


class MonteCarloOptions(CheckOptions):
    """Random and adversarial bounded-disturbance search on the closed loop.

    ``samples`` trajectories split over ``families`` (``family_options`` sets a family's
    options: frequency range, hold time, ...; a sampled loop's sinusoids and noise reach
    up to near the Nyquist frequency by default); the sensor channel u2 is driven in
    every family unless the spec makes it absent (Fact 12). A trajectory fails when it
    diverges (|x| above ``state_bound``, non-finite, finite escape), grows without bound
    (equilibrium and growth test on runs ``extend``/2 and ``extend`` times longer) or
    violates a
    ``tracking`` bound. The extended runs reach ``time_constants`` time constants
    1/|Re λ| of the loop's slowest mode, at most ``horizon_budget`` times the horizon;
    growth that a budget-limited horizon cannot show to be sustained is undecided.
    """

    samples: int = Field(200, ge=1, le=1_000_000)
    seed: int | None = Field(None, ge=0)
    horizon: float = Field(20.0, gt=0)
    dt: float | None = Field(None, gt=0)  # plant step; default: the engine's
    substeps: int = Field(10, ge=1)
    families: list[Family] = Field(default_factory=lambda: list(CAMPAIGN_FAMILIES),
                                   min_length=1)
    family_options: dict[Family, dict[str, float]] = Field(default_factory=dict)
    state_bound: float = Field(1e6, gt=0)
    tracking: Tracking | None = None
    transient: float | None = Field(None, ge=0)
    extend: float = Field(5.0, gt=1)
    time_constants: float = Field(10.0, gt=0)  # of the slowest mode, in the extended runs
    horizon_budget: float = Field(100.0, gt=1)  # the extended runs' end, at most, times T
    growth_ratio: float = Field(1.5, gt=1)
    equilibrium_tolerance: float = Field(0.02, gt=0)
    candidates: int = Field(16, ge=1)
    adversarial: bool = True
    optimizer_iterations: int = Field(10, ge=0)
    optimizer_population: int = Field(8, ge=2)
    keep_cases: int = Field(10, ge=1)
    bisect: Bisect | None = None
    sweep: Sweep | None = None
    engine: Engine = "fast"
    rate_hz: float | None = Field(None, gt=0)  # sample the controller at this rate instead
    adaptive: AdaptiveOptions | None = None  # an adaptive controller's draws and limits

    @field_validator("family_options", mode="before")
    @classmethod
    def _known_family_options(cls, value: Any) -> Any:
        if not isinstance(value, dict):
            return value
        for family, given in value.items():
            if family not in FAMILIES or not isinstance(given, dict):
                continue  # pydantic names the unknown family or the wrong type
            if "horizon" in given:
                raise ValueError(f"{family}.horizon: the levels cover the campaign's horizon; "
                                 "set checks.montecarlo.horizon instead")
            for key, number in given.items():
                try:
                    strict_value(float, number)
                except ValueError as exc:
                    raise ValueError(f"{family}.{key}: {exc}") from None
            try:
                family_options(family, given)
            except UsageError as exc:
                raise ValueError(str(exc)) from None
        return value

    @model_validator(mode="after")
    def _transient_inside_horizon(self) -> MonteCarloOptions:
        if self.transient is not None and self.transient >= self.horizon:
            raise ValueError(f"transient ({self.transient:g}) must be shorter than the "
                             f"horizon ({self.horizon:g})")
        if self.horizon_budget < self.extend:
            raise ValueError(f"horizon_budget ({self.horizon_budget:g}) must be at least "
                             f"extend ({self.extend:g}): the extended runs end at "
                             "extend·horizon or later")
        if self.dt is not None:  # the plant step must fit inside the simulated time
            ordered(self.dt, self.horizon, "dt", "horizon")
        if self.tracking is not None and self.tracking.window is not None:
            if self.tracking.final is None:
                raise ValueError("tracking.window is the window of the final bound: give "
                                 "tracking.final as well")
            if self.tracking.window > self.horizon:
                raise ValueError(f"tracking.window ({self.tracking.window:g}) must not "
                                 f"exceed the horizon ({self.horizon:g})")
        return self
