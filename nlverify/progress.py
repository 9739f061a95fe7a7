"""The progress callback that long work takes: ``progress(message, fraction)``."""

from __future__ import annotations

from collections.abc import Callable

Progress = Callable[[str, float], None]


def no_progress(message: str, fraction: float) -> None:
    """The default progress callback: does nothing."""
