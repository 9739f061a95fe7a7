"""What a parameter sweep concludes from its per-point verdicts."""

from __future__ import annotations

from collections.abc import Sequence


def passing_run(values: Sequence[float], passed: Sequence[bool], *, downward: bool = False
                ) -> tuple[float | None, float | None]:
    """Walk the grid from its smallest value up (``downward``: from its largest down, as
    for a sampling rate) and return (the last value of the passing run, the first failing
    value); None where there is none.

    Example
    -------
    >>> passing_run([1.0, 1.5, 2.0, 3.0], [True, True, False, True])
    (1.5, 2.0)
    >>> passing_run([400.0, 20.0, 3.0], [True, True, False], downward=True)
    (20.0, 3.0)
    """
    best = None
    for value, ok in sorted(zip(values, passed, strict=True), reverse=downward):
        if not ok:
            return best, value
        best = value
    return best, None
