"""Harmonic amplitudes of a periodic steady state: the DFT over an integer number of periods.

A signal sampled uniformly, M samples spanning exactly P periods T0 of its fundamental
(the window's end excluded), has harmonic k of the fundamental on DFT bin P·k: a steady
state periodic in T0 leaks into no other bin, and the bins between the harmonics (spacing
f0/P) hold only what is not periodic in T0 (a transient not yet decayed, a subharmonic).
The peak amplitude of harmonic k is 2|Y[P·k]|/M.
"""

from __future__ import annotations

import dataclasses

import numpy as np

AMPLITUDE_FLOOR = 1e-15  # amplitudes below are shown as this (-300 dB): rounding, not signal
ALIGNED = 1e-9  # in periods: a trace instant this close to a window instant is that instant


def harmonic_amplitudes(values: np.ndarray, periods: int, count: int) -> np.ndarray:
    """Peak amplitudes of harmonics 1 … ``count`` of ``values``, uniform samples spanning
    exactly ``periods`` periods of the fundamental (the endpoint excluded).

    Example
    -------
    >>> t = np.arange(400) / 400 * 2.0  # 2 periods of a 1 Hz fundamental
    >>> harmonic_amplitudes(0.5 * np.sin(2 * np.pi * 3 * t + 1.0) + 2.0, 2, 3).round(12)
    array([0. , 0. , 0.5])
    """
    spectrum = np.fft.rfft(np.asarray(values, dtype=float)) / len(values)
    bins = periods * np.arange(1, count + 1)
    if bins[-1] >= len(values) / 2:
        raise ValueError(f"harmonic {count} is at or above the Nyquist frequency of "
                         f"{len(values)} samples over {periods} periods")
    return 2.0 * np.abs(spectrum[bins])


def decibels(amplitudes: np.ndarray) -> np.ndarray:
    """20 log10 of the amplitudes, floored at :data:`AMPLITUDE_FLOOR` (finite values)."""
    return 20.0 * np.log10(np.maximum(np.asarray(amplitudes, dtype=float), AMPLITUDE_FLOOR))


@dataclasses.dataclass(frozen=True)
class Window:
    """``periods`` periods of ``period`` from ``start``, ``per_period`` samples each."""

    start: float
    period: float
    periods: int
    per_period: int

    def times(self) -> np.ndarray:
        n = self.periods * self.per_period
        return self.start + np.arange(n) * (self.period / self.per_period)


def sample(window: Window, t: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, bool]:
    """``values`` (given at the increasing instants ``t``) at the window's instants, and
    whether those are instants of ``t`` (else linearly interpolated between them)."""
    at = window.times()
    index = np.clip(np.searchsorted(t, at), 1, len(t) - 1)
    nearest = np.where(at - t[index - 1] < t[index] - at, index - 1, index)
    aligned = bool(np.max(np.abs(t[nearest] - at)) <= ALIGNED * window.period)
    return (values[nearest] if aligned else np.interp(at, t, values)), aligned
