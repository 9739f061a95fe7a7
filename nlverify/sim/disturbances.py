"""Batches of bounded disturbance signals w_k(t), one per trajectory, replayable.

Every family is written in one common form, so that one evaluator (numpy here, numba in
the compiled kernel) serves them all::

    w_j(t) = offset_j + decay_j e^(-rate t) + sum_i amplitude_ij sin(2 pi frequency_ij t
             + phase_ij) + levels[floor(t / hold), j]

Each family fills only the keys it needs; the others are zero. Each family's draw keeps
|w_j(t)| <= bounds_j for all t (amplitudes of sums of sines add up to at most the bound).
Trajectory k is drawn from ``np.random.SeedSequence([seed, start + k])``, so it is the
same whatever batch it is computed in.

The levels jump at the multiples of ``hold`` (the signal is right-continuous there; an
instant within ``LEVEL_EPS`` hold of a multiple counts as the multiple, so rounding in
``step * h`` never picks the wrong level). A fixed-step integrator that evaluated the
right-hand side at a step's end with the level after a jump would be only first-order
accurate: the engines take each step's levels at its midpoint and split a step at a
jump inside it (:meth:`DisturbanceBatch.next_jump`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from nlverify.errors import UsageError
from nlverify.sim.registry import FAMILIES

if TYPE_CHECKING:
    from nlverify.model.system import Channel

#: The keys of the common form, with the trailing shape of each after the leading N:
#: "m" channels, "km" components by channels, "" a scalar per trajectory.
KEYS: dict[str, str] = {
    "offset": "m", "decay": "m", "rate": "", "amplitude": "km", "frequency": "km",
    "phase": "km", "levels": "km", "hold": "",
}
LEVEL_EPS = 1e-9  # in units of the hold time
MAX_COMPONENTS = 1000  # sines per channel: memory N x components x channels
MAX_LEVELS = 1_000_000  # piecewise levels per channel (horizon / hold)


def level_index(t: np.ndarray, hold: np.ndarray, count: int) -> np.ndarray:
    """Index of the level in force at time t (right-continuous, clipped to the levels)."""
    return np.clip(np.floor(t / hold + LEVEL_EPS).astype(int), 0, max(count - 1, 0))


@dataclasses.dataclass(frozen=True)
class DisturbanceBatch:
    """N disturbance signals w_k(t) (shape (N, m) at each t), each inside the sup-norm
    bounds system.loop.w_bound, with a replayable description per trajectory.

    Parameters
    ----------
    family
        The family name (``zero``, ``constant``, ``sinusoid``, ...; ``mixed`` after
        :func:`from_cases` of several families).
    params
        Arrays of the common form (see the module docstring), leading dimension N.
    """

    family: str
    params: dict[str, np.ndarray]
    n_channels: int = 0

    def __post_init__(self) -> None:
        if self.params:
            sizes = {len(v) for v in self.params.values()}
            if len(sizes) != 1:
                raise ValueError(f"disturbance parameters disagree on N: {sorted(sizes)}")

    def __len__(self) -> int:
        return len(next(iter(self.params.values()))) if self.params else 0

    def full(self) -> dict[str, np.ndarray]:
        """Every key of the common form, zero-filled, as float arrays (for the kernels)."""
        n, m = len(self), self.n_channels
        k = self.params["amplitude"].shape[1] if "amplitude" in self.params else 0
        lv = self.params["levels"].shape[1] if "levels" in self.params else 0
        shapes = {"m": (n, m), "km": (n, k, m), "": (n,)}
        out = {}
        for key, kind in KEYS.items():
            shape = (n, lv, m) if key == "levels" else shapes[kind]
            default = 1.0 if key in ("rate", "hold") else 0.0
            value = self.params.get(key)
            out[key] = (np.full(shape, default) if value is None else
                        np.ascontiguousarray(value, dtype=float))
        return out

    def evaluate(self, t: float | np.ndarray, level_at: float | np.ndarray | None = None
                 ) -> np.ndarray:
        """The N signal values at time t (a float, or one time per trajectory), (N, m).

        ``level_at`` (default t) is the instant whose piecewise-constant level is used:
        an integrator passes the midpoint of its step so that a step ending on a jump
        uses the level the step lies in.
        """
        p = self.params
        n, m = len(self), self.n_channels
        tt = np.broadcast_to(np.asarray(t, dtype=float), (n,))
        w = np.zeros((n, m))
        if "offset" in p:
            w += p["offset"]
        if "decay" in p:
            rate = p.get("rate", np.ones(n))
            w += p["decay"] * np.exp(-rate * tt)[:, None]
        if "amplitude" in p:
            w += np.sum(p["amplitude"] * np.sin(2 * np.pi * p["frequency"] * tt[:, None, None]
                                                + p["phase"]), axis=1)
        if "levels" in p and p["levels"].shape[1]:  # a batch's full form may hold none
            levels = p["levels"]
            at = tt if level_at is None else np.broadcast_to(
                np.asarray(level_at, dtype=float), (n,))
            w += levels[np.arange(n), level_index(at, p["hold"], levels.shape[1])]
        return w

    @property
    def has_jumps(self) -> bool:
        """Whether some signal is piecewise constant with more than one level."""
        return "levels" in self.params and self.params["levels"].shape[1] > 1

    def next_jump(self, t: float | np.ndarray) -> np.ndarray:
        """(N,) the first jump of each signal strictly after t (inf when none is left)."""
        n = len(self)
        tt = np.broadcast_to(np.asarray(t, dtype=float), (n,))
        if not self.has_jumps:
            return np.full(n, np.inf)
        hold = np.broadcast_to(self.params["hold"], (n,))
        j = np.floor(tt / hold + LEVEL_EPS) + 1
        return np.where(j <= self.params["levels"].shape[1] - 1, j * hold, np.inf)

    def case(self, k: int) -> dict[str, Any]:
        """Trajectory k as JSON-able data: ``{"family": ..., "params": {...}}``."""
        return {"family": self.family, "n_channels": self.n_channels,
                "params": {key: np.asarray(v[k]).tolist() for key, v in self.params.items()}}

    def select(self, index: slice | Sequence[int] | np.ndarray) -> DisturbanceBatch:
        """The sub-batch of the given trajectories."""
        return DisturbanceBatch(self.family, {k: v[index] for k, v in self.params.items()},
                                self.n_channels)

    def sup_norm(self, t: np.ndarray) -> np.ndarray:
        """max over the given times of |w_k(t)|, shape (N, m) (for tests and reports)."""
        return np.max([np.abs(self.evaluate(float(s))) for s in t], axis=0)


def _uniform(rng: np.random.Generator, bounds: np.ndarray) -> np.ndarray:
    return rng.uniform(-1.0, 1.0, size=bounds.shape) * bounds


def _split(rng: np.random.Generator, k: int, m: int) -> np.ndarray:
    """k nonnegative weights per channel summing to 1 (so sums of sines stay bounded)."""
    weights = rng.exponential(size=(k, m))
    return weights / weights.sum(axis=0, keepdims=True)


def _sines(rng: np.random.Generator, bounds: np.ndarray, freqs: np.ndarray,
           weights: np.ndarray) -> dict[str, np.ndarray]:
    return {"amplitude": weights * bounds, "frequency": freqs,
            "phase": rng.uniform(0.0, 2 * np.pi, size=freqs.shape)}


def _constant(rng: np.random.Generator, bounds: np.ndarray, options: dict[str, float]
              ) -> dict[str, np.ndarray]:
    return {"offset": _uniform(rng, bounds)}


def _sinusoid(rng: np.random.Generator, bounds: np.ndarray, options: dict[str, float]
              ) -> dict[str, np.ndarray]:
    channels = len(bounds)
    # Frequencies log-uniform between fmin and fmax (Hz): slow and fast both get drawn.
    frequencies = np.exp(rng.uniform(math.log(options["fmin"]), math.log(options["fmax"]),
                                     size=(1, channels)))
    return _sines(rng, bounds, frequencies, rng.uniform(0.0, 1.0, size=(1, channels)))


def _harmonics(rng: np.random.Generator, bounds: np.ndarray, f0: float, count: int
               ) -> dict[str, np.ndarray]:
    """The first ``count`` harmonics of f0 on every channel, random weights summing to the
    bound and random phases."""
    frequencies = np.outer(np.arange(1, count + 1), np.ones(len(bounds))) * f0
    return _sines(rng, bounds, frequencies, _split(rng, count, len(bounds)))


def _multisine(rng: np.random.Generator, bounds: np.ndarray, options: dict[str, float]
               ) -> dict[str, np.ndarray]:
    return _harmonics(rng, bounds, options["f0"], int(options["components"]))


def _periodic(rng: np.random.Generator, bounds: np.ndarray, options: dict[str, float]
              ) -> dict[str, np.ndarray]:
    # One fundamental per trajectory, shared by its channels: the signal has one period.
    f0 = math.exp(rng.uniform(math.log(options["fmin"]), math.log(options["fmax"])))
    return _harmonics(rng, bounds, f0, int(options["harmonics"]))


def _noise(rng: np.random.Generator, bounds: np.ndarray, options: dict[str, float]
           ) -> dict[str, np.ndarray]:
    # Band-limited noise: many sines at random frequencies below the bandwidth.
    components, channels = int(options["components"]), len(bounds)
    frequencies = rng.uniform(0.0, options["bandwidth"], size=(components, channels))
    return _sines(rng, bounds, frequencies, _split(rng, components, channels))


def _piecewise(rng: np.random.Generator, bounds: np.ndarray, options: dict[str, float]
               ) -> dict[str, np.ndarray]:
    count = int(math.ceil(options["horizon"] / options["hold"])) + 1
    return {"levels": rng.uniform(-1.0, 1.0, size=(count, len(bounds))) * bounds,
            "hold": np.asarray(options["hold"])}


def _decaying(rng: np.random.Generator, bounds: np.ndarray, options: dict[str, float]
              ) -> dict[str, np.ndarray]:
    return {"decay": _uniform(rng, bounds), "rate": np.asarray(options["rate"])}


Draw = Callable[[np.random.Generator, np.ndarray, dict[str, float]], dict[str, np.ndarray]]

_DRAW: dict[str, Draw] = {"constant": _constant, "sinusoid": _sinusoid,
                          "multisine": _multisine, "piecewise": _piecewise, "noise": _noise,
                          "decaying": _decaying, "periodic": _periodic}
"""The random draw of each family declared in :data:`FAMILIES` (``zero`` and ``vertex``
are deterministic and drawn in :func:`draw` itself)."""


def family_options(family: str, given: dict[str, Any]) -> tuple[dict[str, float], float]:
    """A family's options with its defaults filled in, and the scale; checked.

    Raises
    ------
    UsageError
        For an unknown family or option, or values out of range.
    """
    if family not in FAMILIES:
        raise UsageError(f"unknown disturbance family '{family}' (families: "
                         f"{', '.join(FAMILIES)})")
    defaults = FAMILIES[family].options
    unknown = sorted(set(given) - set(defaults) - {"scale"})
    if unknown:
        allowed = ", ".join([*defaults, "scale"])
        raise UsageError(f"disturbance family '{family}' has no option '{unknown[0]}' "
                         f"(options: {allowed})")
    options = {**defaults, **{k: float(v) for k, v in given.items() if k != "scale"}}
    scale = float(given.get("scale", 1.0))
    positive = [k for k in ("fmin", "fmax", "components", "f0", "hold", "horizon",
                            "bandwidth", "harmonics") if k in options and not options[k] > 0]
    if positive or not 0 <= scale <= 1 or options.get("fmin", 0) > options.get("fmax", 1) \
            or not all(math.isfinite(v) for v in options.values()):
        raise UsageError(f"disturbance family '{family}': options must be positive and "
                         "finite, fmin <= fmax and 0 <= scale <= 1")
    for count in ("components", "harmonics"):
        value = options.get(count)
        if value is not None and (value != int(value) or value > MAX_COMPONENTS):
            raise UsageError(f"disturbance family '{family}': {count} must be a whole number "
                             f"from 1 to {MAX_COMPONENTS}, got {value:g}")
    if "hold" in options and options["horizon"] / options["hold"] > MAX_LEVELS:
        raise UsageError(f"disturbance family '{family}': horizon / hold must be at most "
                         f"{MAX_LEVELS} levels, got {options['horizon'] / options['hold']:.3g}")
    return options, scale


def draw(family: str, n: int, bounds: np.ndarray, *, seed: int, start: int = 0,
         **options: Any) -> DisturbanceBatch:
    """Draw n signals of a family inside the sup-norm bounds (one per channel).

    Parameters
    ----------
    family
        One of :data:`nlverify.sim.registry.FAMILIES`.
    n
        Number of trajectories.
    bounds
        Sup-norm bound of each channel, shape (m,).
    seed, start
        Trajectory k uses ``SeedSequence([seed, start + k])``.
    **options
        Family options (see :data:`nlverify.sim.registry.FAMILIES`), and ``scale``.

    Example
    -------
    >>> batch = draw("sinusoid", 4, np.array([0.5]), seed=1)
    >>> batch.evaluate(0.3).shape
    (4, 1)
    """
    opts, scale = family_options(family, options)
    if seed < 0 or start < 0:
        raise UsageError(f"the seed must be a whole number >= 0, got {seed}")
    b = np.asarray(bounds, dtype=float).reshape(-1) * scale
    m = len(b)
    if family == "zero":
        return DisturbanceBatch(family, {"offset": np.zeros((n, m))}, m)
    if family == "vertex":
        # Vertex j of the box: bit i of j chooses the sign of channel i (deterministic).
        index = (start + np.arange(n))[:, None] % (2 ** m) if m else np.zeros((n, 0), int)
        signs = 1.0 - 2.0 * ((index >> np.arange(m)) & 1)
        return DisturbanceBatch(family, {"offset": signs * b}, m)
    make = _DRAW[family]
    rows = [make(np.random.default_rng(np.random.SeedSequence([seed, start + k])), b, opts)
            for k in range(n)]
    if not rows:
        return DisturbanceBatch(family, {key: np.zeros((0,)) for key in ("offset",)}, m)
    params = {key: np.stack([np.asarray(r[key], dtype=float) for r in rows])
              for key in rows[0]}
    return DisturbanceBatch(family, params, m)


def declared(channels: Sequence[Channel]) -> DisturbanceBatch:
    """One trajectory: the spec's declared periodic signal on each free channel that has
    one, zero on the others (the columns of ``ClosedLoop.w``: the free channels' symbols in
    order), in the common form, so every engine evaluates it as it does the sines."""
    free = [c for c in channels if not c.generated]
    width = sum(len(c.symbols) for c in free)
    count = max((len(c.periodic.amplitudes) for c in free if c.periodic), default=0)
    params = {key: np.zeros((1, count, width)) for key in ("amplitude", "frequency", "phase")}
    column = 0
    for c in free:
        if c.periodic is not None:
            k = len(c.periodic.amplitudes)
            params["amplitude"][0, :k, column] = c.periodic.amplitudes
            params["frequency"][0, :k, column] = c.periodic.f0 * np.arange(1, k + 1)
            params["phase"][0, :k, column] = c.periodic.phases or 0.0
        column += len(c.symbols)
    return DisturbanceBatch("periodic", params, width)


def constant(values: np.ndarray) -> DisturbanceBatch:
    """Explicit constant biases, one row per trajectory, shape (N, m)."""
    v = np.atleast_2d(np.asarray(values, dtype=float))
    return DisturbanceBatch("constant", {"offset": v}, v.shape[1])


def from_cases(cases: list[dict[str, Any]]) -> DisturbanceBatch:
    """Rebuild a batch from :meth:`DisturbanceBatch.case` records (for replay).

    Cases of different families are merged into one ``mixed`` batch in the common form.
    """
    if not cases:
        raise UsageError("no disturbance cases to replay")
    m = {int(c.get("n_channels", np.size(c["params"].get("offset", [])))) for c in cases}
    if len(m) != 1:
        raise UsageError("the disturbance cases have different numbers of channels")
    n_channels = m.pop()
    batches = [DisturbanceBatch(str(c["family"]), {k: np.asarray(v, dtype=float)[None]
                                                   for k, v in c["params"].items()},
                                n_channels) for c in cases]
    families = {b.family for b in batches}
    keys = {tuple(sorted(b.params)) for b in batches}
    shapes = {tuple((k, v.shape) for k, v in sorted(b.params.items())) for b in batches}
    if len(families) == 1 and len(keys) == 1 and len(shapes) == 1:
        return DisturbanceBatch(families.pop(), {k: np.concatenate([b.params[k] for b in
                                                                    batches]) for k in
                                                 batches[0].params}, n_channels)
    return _merge(batches, n_channels)


def _merge(batches: list[DisturbanceBatch], m: int) -> DisturbanceBatch:
    """Several single-trajectory batches of any families as one batch in the common form."""
    full = [b.full() for b in batches]
    k = max(f["amplitude"].shape[1] for f in full)
    lv = max(f["levels"].shape[1] for f in full)
    params: dict[str, list[np.ndarray]] = {key: [] for key in KEYS}
    for f in full:
        for key in KEYS:
            value = f[key]
            if key in ("amplitude", "frequency", "phase"):
                value = np.pad(value, ((0, 0), (0, k - value.shape[1]), (0, 0)))
            elif key == "levels":
                # Pad with the last level (or zeros): the signal holds its final level.
                pad = lv - value.shape[1]
                value = (np.concatenate([value, np.repeat(value[:, -1:], pad, axis=1)], axis=1)
                         if value.shape[1] else np.zeros((1, lv, m)))
            params[key].append(value)
    return DisturbanceBatch("mixed", {key: np.concatenate(v) for key, v in params.items()}, m)


def parse_family(text: str) -> tuple[str, dict[str, float]]:
    """Parse ``FAMILY[:k=v,...]`` (the CLI's ``--disturbance``).

    Example
    -------
    >>> parse_family("sinusoid:fmax=1,scale=0.5")
    ('sinusoid', {'fmax': 1.0, 'scale': 0.5})
    """
    family, _, rest = text.partition(":")
    options: dict[str, float] = {}
    for item in filter(None, (s.strip() for s in rest.split(","))):
        key, sep, value = item.partition("=")
        try:
            if not sep:
                raise ValueError
            options[key.strip()] = float(value)
        except ValueError:
            raise UsageError(f"--disturbance {text}: expected FAMILY[:key=number,...], e.g. "
                             "sinusoid:fmax=1,scale=0.5") from None
    family_options(family.strip(), options)
    return family.strip(), options
