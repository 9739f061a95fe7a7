"""The declarations of the simulation layer: disturbance families and engines.

Each family and each engine is declared here once; the option models of the checks
(Literal types), the CLI's choices and help text, the JSON Schema and the documentation
are derived from these tables. The module imports nothing heavy, so that the CLI can
build its help from it without importing numpy.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping


@dataclasses.dataclass(frozen=True)
class FamilyDecl:
    """One disturbance family: its options with their defaults, what it draws, whether
    the ``montecarlo`` check draws from it by default, and whether its draws depend on
    the seed (``random``)."""

    name: str
    description: str
    options: Mapping[str, float]
    in_campaign: bool = True
    random: bool = True


_FAMILIES = (
    FamilyDecl("zero", "no disturbance (the nominal loop)", {}, in_campaign=False,
               random=False),
    FamilyDecl("constant", "a constant bias, uniform in the bound box", {}),
    FamilyDecl("vertex", "a constant bias at a vertex of the bound box (vertex k: bit i of "
               "k gives the sign of channel i)", {}, random=False),
    FamilyDecl("sinusoid", "one sine per channel, frequency log-uniform in [fmin, fmax] Hz, "
               "random amplitude and phase", {"fmin": 0.01, "fmax": 2.0}),
    FamilyDecl("multisine", "a sum of `components` sines at the harmonics of f0 Hz, random "
               "weights summing to the bound", {"components": 5, "f0": 0.1}),
    FamilyDecl("piecewise", "random levels held for `hold` seconds over `horizon`",
               {"hold": 1.0, "horizon": 20.0}),
    FamilyDecl("noise", "band-limited noise: `components` sines at random frequencies "
               "below `bandwidth` Hz", {"bandwidth": 5.0, "components": 32}),
    FamilyDecl("decaying", "a decaying bias d(t) = d(0) e^(-rate t), |d(0)| within the "
               "bound (an L2 signal such as d' = -d)", {"rate": 1.0}),
    FamilyDecl("periodic", "a periodic signal: fundamental f0 log-uniform in [fmin, fmax] Hz "
               "(fixed when equal), its first `harmonics` harmonics with random amplitudes "
               "summing to the bound and random phases", {"fmin": 1.0, "fmax": 1.0,
                                                          "harmonics": 7}, in_campaign=False),
)

FAMILIES: dict[str, FamilyDecl] = {f.name: f for f in _FAMILIES}
"""Every disturbance family, by name; every family also takes ``scale`` (the fraction of
the bound used, default 1)."""

FAMILY_NAMES: tuple[str, ...] = tuple(FAMILIES)
CAMPAIGN_FAMILIES: tuple[str, ...] = tuple(f.name for f in _FAMILIES if f.in_campaign)

ENGINES: dict[str, str] = {
    "fast": "fixed-step RK4 in a numba kernel compiled from the model (numpy where numba "
            "cannot compile an expression)",
    "numpy": "the same fixed-step scheme, vectorized in numpy",
    "reference": "scipy solve_ivp (adaptive, tight tolerances), one trajectory at a time",
}
"""Every simulation engine, by name, with what it is."""

ENGINE_NAMES: tuple[str, ...] = tuple(ENGINES)


def family_help() -> str:
    """The families and their options, in one line (the CLI's help text)."""
    parts = []
    for f in _FAMILIES:
        opts = ",".join(f"{k}={v:g}" for k, v in f.options.items())
        parts.append(f"{f.name}" + (f" ({opts})" if opts else ""))
    return "; ".join(parts)


def engine_help() -> str:
    """The engines and what each is, in one line (the CLI's help text)."""
    return "; ".join(f"{name}: {text}" for name, text in ENGINES.items())
