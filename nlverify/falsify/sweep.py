"""What a parameter sweep concludes from its per-point verdicts.

The grid is read in the order the spec writes it, which starts at the nominal design and
moves away from it (θ̂ = 1, 1.005, … 3; θ̂ = −1, −2, −3; a sampling rate 400, 20, 5 Hz):
robustness need not grow with the parameter's value, and a sweep assumes nothing about
it. The passing set is reported as intervals of consecutive passing grid points.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence


@dataclasses.dataclass(frozen=True)
class SweepOutcome:
    """The passing set and the limit of a sweep, in the grid's written order.

    ``intervals`` are (first, last) grid values of each run of consecutive passing points;
    ``limit`` is the last value of the passing run that starts at the grid's first value
    (None when that first value fails); ``first_failing`` the grid value right after it
    (None when the whole grid passes).
    """

    intervals: tuple[tuple[float, float], ...]
    limit: float | None
    first_failing: float | None

    def passing_text(self) -> str:
        """The passing set in words: ``1 to 1.25, 2.5`` or ``none``."""
        if not self.intervals:
            return "none"
        return ", ".join(f"{a:g}" if a == b else f"{a:g} to {b:g}" for a, b in self.intervals)


def sweep_outcome(values: Sequence[float], passed: Sequence[bool]) -> SweepOutcome:
    """The passing intervals and the limit moving away from the first grid value.

    Example
    -------
    >>> sweep_outcome([-1.0, -2.0, -3.0], [True, True, False])
    SweepOutcome(intervals=((-1.0, -2.0),), limit=-2.0, first_failing=-3.0)
    >>> sweep_outcome([1.0, 1.5, 2.0, 3.0], [True, False, True, True]).passing_text()
    '1, 2 to 3'
    """
    intervals: list[tuple[float, float]] = []
    start: float | None = None
    previous: float | None = None
    for value, ok in zip(values, passed, strict=True):
        if ok and start is None:
            start = value
        elif not ok and start is not None:
            assert previous is not None
            intervals.append((start, previous))
            start = None
        previous = value
    if start is not None:
        assert previous is not None
        intervals.append((start, previous))
    failing = [v for v, ok in zip(values, passed, strict=True) if not ok]
    first = values[0] if values else None
    limit = intervals[0][1] if intervals and intervals[0][0] == first else None
    return SweepOutcome(tuple(intervals), limit, failing[0] if failing else None)


def monotone(values: Sequence[float]) -> bool:
    """Whether the grid is strictly increasing or strictly decreasing as written."""
    steps = [b - a for a, b in zip(values, values[1:], strict=False)]
    return all(s > 0 for s in steps) or all(s < 0 for s in steps)
