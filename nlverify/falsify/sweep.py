"""What a parameter sweep concludes from its per-point verdicts."""

from __future__ import annotations

from collections.abc import Sequence


def largest_passing(values: Sequence[float], passed: Sequence[bool]) -> float | None:
    """The largest grid value up to which every point passes, walking the grid in
    increasing order from its smallest value; None when the smallest already fails.

    Example
    -------
    >>> largest_passing([1.0, 1.5, 2.0, 3.0], [True, True, False, True])
    1.5
    """
    best = None
    for value, ok in sorted(zip(values, passed, strict=True)):
        if not ok:
            break
        best = value
    return best
