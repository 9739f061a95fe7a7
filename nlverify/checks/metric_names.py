"""The metric names each check can produce, so that a campaign threshold naming a metric
no check of its entry produces is refused while planning instead of after every unit ran.

A declaration lists exact names and templated families. A family's placeholders are
typed: ``{index}`` is a positive integer (``pole{index}_re``), ``{name}`` an identifier
(a state or output name: ``{name}0_max``), ``{kind}`` a kept case's kind
(:data:`nlverify.falsify.classify.KINDS`), ``{which}`` the inner or outer set of a robust
region (``in``, ``out``), ``{number}`` a number as ``:g`` writes it, and
``{option:PATH}`` the value of the check's resolved option at that dotted path (a
montecarlo sweep names its points' metric after ``{option:sweep.parameter}``).

Declarations may be wider than what one design produces (accepting a threshold that
later matches no result only costs the judge's "no result carries this metric"), never
narrower: tests/test_metric_names.py checks against these declarations every metric of
the catalog's golden results and of targeted runs, and every metric key written literally
(or as an f-string) in the modules that build a check's results.
"""

from __future__ import annotations

import dataclasses
import difflib
import re
from collections.abc import Mapping
from typing import Any

from nlverify.falsify.classify import KINDS

_IDENTIFIER = r"[A-Za-z_][A-Za-z0-9_]*"
_PLACEHOLDERS = {"index": r"[1-9][0-9]*", "name": _IDENTIFIER, "kind": "|".join(KINDS),
                 "which": "in|out", "number": r"[-+]?[0-9.]+(?:e[-+]?[0-9]+)?|inf|nan"}
_FIELD = re.compile(r"\{([a-z]+)(?::([A-Za-z0-9_.]+))?\}")


@dataclasses.dataclass(frozen=True)
class MetricNames:
    """What a check can put in its results' ``metrics``: exact names and families."""

    exact: frozenset[str]
    families: tuple[str, ...] = ()

    @classmethod
    def of(cls, *names: str) -> MetricNames:
        """Names with a ``{placeholder}`` are families, the others exact names."""
        return cls(frozenset(n for n in names if "{" not in n),
                   tuple(n for n in names if "{" in n))

    def matches(self, metric: str, options: Mapping[str, Any]) -> bool:
        """Whether the check, run with these resolved options, can produce ``metric``."""
        return metric in self.exact or any(
            pattern.fullmatch(metric) for pattern in self._patterns(options))

    def listed(self, options: Mapping[str, Any]) -> list[str]:
        """The names and families, sorted, an option placeholder by its value."""
        shown = [_FIELD.sub(lambda m: _option_text(m, options) or m[0], f)
                 for f in self.families]
        return sorted(self.exact) + sorted(shown)

    def _patterns(self, options: Mapping[str, Any]) -> list[re.Pattern[str]]:
        out = []
        for family in self.families:
            parts, end, complete = [], 0, True
            for m in _FIELD.finditer(family):
                parts.append(re.escape(family[end:m.start()]))
                if m[1] == "option":
                    value = _option_text(m, options)
                    complete = complete and value is not None
                    parts.append(re.escape(value or ""))
                else:
                    parts.append(f"(?:{_PLACEHOLDERS[m[1]]})")
                end = m.end()
            if complete:  # an option the check was not given produces no metric
                out.append(re.compile("".join(parts) + re.escape(family[end:])))
        return out


def _option_text(field: re.Match[str], options: Mapping[str, Any]) -> str | None:
    """The option at the field's dotted path, when it is set to a word."""
    value: Any = options
    for key in (field[2] or "").split("."):
        value = value.get(key) if isinstance(value, Mapping) else None
    return value if isinstance(value, str) else None


def unknown_metric(metric: str, declared: MetricNames, options: Mapping[str, Any]
                   ) -> str | None:
    """None when ``metric`` can be produced, else the names that can (did you mean?)."""
    if declared.matches(metric, options):
        return None
    names = declared.listed(options)
    close = difflib.get_close_matches(metric, names, n=1)
    return (f"did you mean '{close[0]}'? " if close else "") + "it produces " + ", ".join(names)


WALL_CLOCK: frozenset[str] = frozenset({"solve_time_s"})
"""Metrics that are seconds of the machine that ran the check, not properties of the
design: left out wherever two runs' results are compared (the catalog goldens, the
campaign bench's identical-results check)."""


def design_metrics(metrics: Mapping[str, Any]) -> dict[str, Any]:
    """The metrics without the :data:`WALL_CLOCK` ones."""
    return {k: v for k, v in metrics.items() if k not in WALL_CLOCK}


_LEVEL_SETS = ("level", "level_in", "level_out", "programs", "solve_time_s",
               "{name}0_min", "{name}0_max", "{name}_{which}_min", "{name}_{which}_max",
               "y_{which}_min", "y_{which}_max", "y_min", "y_max", "sup_abs_y", "norm_x")

DECLARED: Mapping[str, MetricNames] = {
    "structure": MetricNames.of(
        "n_states", "n_disturbances", "n_admitted", "max_relative_residual", "samples",
        "non_finite", "spectral_abscissa", "spectral_radius", "relative_margin", "n_poles",
        "n_unstable", "pole{index}_re", "pole{index}_im"),
    "incremental": MetricNames.of(
        # growth tables (simulated and sampled maps), unimodularity, the linear gain
        "p", "R_max", "delta", "omega_R_max", "time_growth", "horizon", "trajectories",
        "evaluations", "non_finite", "phi_tilde({number})", "incremental_gain",
        "superpolynomial", "growth_order", "lipschitz", "spread", "rule_of_three",
        "max_relative_residual", "samples", "radius", "spectral_abscissa"),
    "montecarlo": MetricNames.of(
        "samples", "failures", "worst_margin", "worst_escape_time", "worst_final_error",
        "worst_window_error", "l1_bound_y", "l1_bound_x", "kept_{kind}", "undecided",
        "failure_bound", "stiffness", "step", "fastest_mode",
        # sweeps: each point carries the swept parameter's value; the sweep's own target
        "{option:sweep.parameter}", "spectral_radius", "points", "passing", "limit",
        "first_failing",
        # bisection targets
        "threshold", "max_amplitude", "tolerance",
        # an adaptive loop's result (nlverify.falsify.adaptive)
        "peak_error", "frozen_peak_error", "peak_error_ratio", "peak_u", "frozen_peak_u",
        "peak_u_ratio", "window_error", "psi_error", "sup_psi_hat", "excitation",
        "excitation_ratio", "persistently_exciting", "bounded", "draws",
        "worst_peak_error_ratio"),
    "lyapunov": MetricNames.of(
        *_LEVEL_SETS, "rate", "rate_hz", "rho", "lyapunov_equation_rho",
        "lyapunov_equation_rate", "spectral_abscissa", "spectral_radius", "enclosure_radius",
        "pieces", "piece{index}_spectral_abscissa", "eigenvalue", "vertices", "boxes",
        "l2_gain", "incremental_gain", "overshoot", "rate_upper_bound"),
    "lambda": MetricNames.of(
        "lambda_l1", "small_gain", "iterations", "solve_time_s", "predicted_error",
        "predicted_error_c0", "measured_error", "measured_error_c0"),
    "requirements": MetricNames.of("value", "limit", "grid_step", "horizon", "peak",
                                   "peak_time", "final_value"),
    "harmonics": MetricNames.of(
        "fundamental_hz", "periods", "steady_change_db", "min_reduction_db",
        "harmonic{index}_db", "error_harmonic{index}_db", "baseline_harmonic{index}_db",
        "harmonic{index}_reduction_db", "error_harmonic{index}_reduction_db"),
}
"""Each registered check's metrics, by check name (tests/test_metric_names.py requires
one for every check)."""


__all__ = ["DECLARED", "MetricNames", "unknown_metric"]
