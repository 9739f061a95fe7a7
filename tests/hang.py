"""A hang guard for inputs whose unguarded cost is minutes or hours.

This is not a speed test: the limit is far above the milliseconds a guarded input takes, so a
loaded CI machine does not trip it, and far below what an unguarded input would cost.
"""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

import pytest

HANG_LIMIT_S = 20.0


@contextmanager
def no_hang(what: str, seconds: float = HANG_LIMIT_S) -> Iterator[None]:
    """Fail the test if the block runs longer than ``seconds`` (SIGALRM; main thread only)."""

    def interrupt(signum: int, frame: FrameType | None) -> None:
        pytest.fail(f"{what} ran for more than {seconds:g} s: it was computed, not refused")

    previous = signal.signal(signal.SIGALRM, interrupt)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
