"""``--set NAME=VALUE`` as typed: the pairs, parsed without the spec's models.

Every command with ``--set`` parses it at the command line, so this module imports
nothing heavy (the spec's pydantic models are for :mod:`nlverify.spec.overrides`, which
applies the pairs to a spec).
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence

from nlverify.errors import UsageError

Value = float | str
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")
_NUMBER = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")


def parse_sets(items: Sequence[str]) -> tuple[tuple[str, Value], ...]:
    """``NAME=VALUE`` strings as (name, value) pairs: a value that reads as a number is a
    float, any other is text (a method name, an expression).

    Raises
    ------
    UsageError
        For an item without ``=``, a malformed name, or a non-finite number.
    """
    out: list[tuple[str, Value]] = []
    for item in items:
        name, sep, text = item.partition("=")
        name, text = name.strip(), text.strip()
        if not sep or not _NAME.match(name) or not text:
            raise UsageError(f"--set {item}: expected NAME=VALUE, e.g. --set theta_hat=1.5, "
                             "--set rate_hz=50 or --set u2.bound=0.4")
        value: Value = float(text) if _NUMBER.match(text) else text
        if text.lower().lstrip("+-") in ("nan", "inf", "infinity") or (
                isinstance(value, float) and not math.isfinite(value)):
            raise UsageError(f"--set {item}: the value must be a finite number")
        out.append((name, value))
    return tuple(out)
