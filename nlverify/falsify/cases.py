"""Cases of a search: a disturbance signal and an initial state per trajectory, replayable.

A case is stored as JSON (``record``): its stage, family, seed and index, the disturbance
in the simulation engine's common form (``DisturbanceBatch.case``) and the full initial
state, so that ``nlverify replay`` rebuilds exactly the same trajectory.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from nlverify.model.system import ClosedLoop
from nlverify.sim.disturbances import DisturbanceBatch, constant, draw, from_cases
from nlverify.sim.registry import FAMILIES


@dataclasses.dataclass(frozen=True)
class CaseBatch:
    """N cases: ``batch`` (the free signals w), ``x0`` (N, n) and where they came from."""

    stage: str  # random | vertex | optimizer | bisect | replay
    batch: DisturbanceBatch
    x0: np.ndarray
    index: np.ndarray  # (N,) case numbers, unique within the stage
    seed: int | None = None
    labels: tuple[str, ...] = ()  # per-case family names where the batch is merged
    sources: tuple[dict[str, Any], ...] = ()  # per-case compact signal records, if merged

    def family(self, k: int) -> str:
        return self.labels[k] if self.labels else self.batch.family

    def signal(self, k: int) -> dict[str, Any]:
        """Case k's disturbance record (compact: its own family's keys only)."""
        return self.sources[k] if self.sources else self.batch.case(k)

    def __len__(self) -> int:
        return len(self.x0)

    def groups(self) -> list[tuple[np.ndarray, DisturbanceBatch]]:
        """The cases by family, each group as its own compact batch (a merged batch pays
        for the union of the families' terms, e.g. 32 sines of ``noise`` for every case)."""
        return list(self._groups)

    @functools.cached_property
    def _groups(self) -> tuple[tuple[np.ndarray, DisturbanceBatch], ...]:
        # built once per CaseBatch: a classification evaluates and runs its cases often.
        # One family is compact already, unless it was selected from a merged batch (the
        # escapes of one family among the random cases): rebuilt, it drops the others' terms.
        if not (self.labels and self.sources) or (len(set(self.labels)) == 1
                                                  and self.batch.family != "mixed"):
            return ((np.arange(len(self)), self.batch),)
        labels = np.array(self.labels)
        out = []
        for family in dict.fromkeys(self.labels):
            rows = np.flatnonzero(labels == family)
            out.append((rows, from_cases([dict(self.sources[k]) for k in rows])))
        return tuple(out)

    def evaluate(self, t: float) -> np.ndarray:
        """The free disturbance signals of every case at time t, shape (N, m)."""
        w = np.zeros((len(self), self.batch.n_channels))
        for rows, batch in self.groups():
            w[rows] = batch.evaluate(t)
        return w

    def record(self, k: int) -> dict[str, Any]:
        """Case k as JSON-able data (what is stored and replayed)."""
        return {"stage": self.stage, "family": self.family(k), "seed": self.seed,
                "index": int(self.index[k]), "disturbance": self.signal(k),
                "x0": [float(v) for v in self.x0[k]]}

    def select(self, which: Sequence[int] | np.ndarray) -> CaseBatch:
        which = np.asarray(which, dtype=int)
        labels = tuple(self.labels[k] for k in which) if self.labels else ()
        sources = tuple(self.sources[k] for k in which) if self.sources else ()
        return CaseBatch(self.stage, self.batch.select(which), self.x0[which],
                         self.index[which], self.seed, labels, sources)


def from_records(records: Sequence[dict[str, Any]], n_channels: int) -> CaseBatch:
    """Rebuild the cases of stored records, in their order (for replay)."""
    cases = [dict(r["disturbance"]) for r in records]
    for c in cases:
        c.setdefault("n_channels", n_channels)
    x0 = np.array([r["x0"] for r in records], dtype=float)
    return CaseBatch("replay", from_cases(cases), x0,
                     np.array([int(r["index"]) for r in records]), None,
                     tuple(str(r["family"]) for r in records), tuple(cases))


def concatenate(parts: Sequence[CaseBatch], stage: str) -> CaseBatch:
    """One batch of the cases of several (of any families), re-indexed 0..N-1."""
    records = [p.record(k) for p in parts for k in range(len(p))]
    n_channels = parts[0].batch.n_channels
    merged = from_records(records, n_channels)
    return CaseBatch(stage, merged.batch, merged.x0, np.arange(len(records)), None,
                     merged.labels, merged.sources)


def initial_states(loop: ClosedLoop, generated: np.ndarray) -> np.ndarray:
    """The loop's x0 for every case, with the generated-disturbance states set to the
    given values (N, g)."""
    generated = np.atleast_2d(np.asarray(generated, dtype=float))
    x0 = np.tile(loop.x0, (len(generated), 1))
    if loop.generated_states:
        x0[:, list(loop.generated_states)] = generated
    return x0


NYQUIST_FRACTION = 0.95  # a sampled loop's sinusoids and noise reach this of f_s / 2


def family_settings(families: Sequence[str], given: Mapping[Any, Mapping[str, float]],
                    rate_hz: float | None, horizon: float) -> dict[str, dict[str, float]]:
    """Each family's options for a campaign: the spec's ``family_options`` over defaults.

    A sampled loop is most fragile near the Nyquist frequency f_s / 2 (and at what
    aliases onto the loop's band), so for a controller sampled at ``rate_hz`` the
    sinusoids' ``fmax`` and the noise's ``bandwidth`` default to 0.95 f_s / 2 (when that
    is above the continuous defaults of 2 and 5 Hz); piecewise levels cover the horizon.
    """
    out: dict[str, dict[str, float]] = {}
    for family in families:
        options: dict[str, float] = {}
        if rate_hz is not None:
            top = NYQUIST_FRACTION * rate_hz / 2
            if family == "sinusoid":
                options["fmax"] = max(FAMILIES[family].options["fmax"], top)
            elif family == "noise":
                options["bandwidth"] = max(FAMILIES[family].options["bandwidth"], top)
        if family == "piecewise":
            options["horizon"] = horizon
        options.update(given.get(family, {}))
        out[family] = options
    return out


def random_cases(loop: ClosedLoop, families: Sequence[str], samples: int, seed: int,
                 horizon: float, settings: Mapping[str, Mapping[str, float]] | None = None
                 ) -> CaseBatch:
    """``samples`` cases split evenly over the families, each inside the bounds.

    ``settings`` are the families' options (:func:`family_settings`); by default the
    families' own, with piecewise levels over the horizon.

    Trajectory k's signal comes from ``SeedSequence([seed, k])`` (the engine's rule); the
    generated-disturbance initial values are uniform in their bounds (the corners for the
    ``vertex`` family) from ``SeedSequence([seed, 0x1D0, k])``.
    """
    counts = np.full(len(families), samples // len(families))
    counts[: samples % len(families)] += 1
    parts = []
    start = 0
    g_bound = np.asarray(loop.generated_initial_bound, dtype=float)
    for family, count in zip(families, counts, strict=True):
        if count == 0:
            continue
        options = dict((settings or family_settings(families, {}, None, horizon))[family])
        batch = draw(family, int(count), loop.w_bound, seed=seed, start=start, **options)
        index = start + np.arange(count)
        generated = np.empty((count, len(g_bound)))
        for row, k in enumerate(index):
            rng = np.random.default_rng(np.random.SeedSequence([seed, 0x1D0, int(k)]))
            u = rng.uniform(-1.0, 1.0, size=len(g_bound))
            generated[row] = (np.sign(u) if family == "vertex" else u) * g_bound
        parts.append(CaseBatch("random", batch, initial_states(loop, generated), index, seed))
        start += int(count)
    if len(parts) == 1:
        return parts[0]
    merged = concatenate(parts, "random")
    return CaseBatch("random", merged.batch, merged.x0,
                     np.concatenate([p.index for p in parts]), seed, merged.labels,
                     merged.sources)


def vertex_cases(loop: ClosedLoop, limit: int = 4096) -> CaseBatch:
    """Every corner of the box of constant biases and generated initial values (the
    channels with a nonzero bound), at most ``limit`` of them."""
    free = np.flatnonzero(loop.w_bound > 0)
    gen = np.flatnonzero(np.asarray(loop.generated_initial_bound) > 0)
    dims = len(free) + len(gen)
    count = min(2 ** dims, limit)
    bits = (np.arange(count)[:, None] >> np.arange(dims)) & 1
    signs = 1.0 - 2.0 * bits
    w = np.zeros((count, len(loop.w)))
    w[:, free] = signs[:, : len(free)] * loop.w_bound[free]
    generated = np.zeros((count, len(loop.generated_states)))
    generated[:, gen] = signs[:, len(free):] * np.asarray(loop.generated_initial_bound)[gen]
    return CaseBatch("vertex", constant(w), initial_states(loop, generated),
                     np.arange(count))
