"""The command that reproduces one campaign unit with ``nlverify check``.

A unit is its spec, its ``--set`` overrides (dotted ones such as ``u2.initial_bound``
included), its check with the options the campaign entry and the grid's option axes set,
and its seed; the command names each (``--only CHECK --option NAME=JSON --seed N``), with
numbers written so that they read back as the same double. A chunked montecarlo unit
reproduces as the whole check: its chunks together are the check's one draw.
"""

from __future__ import annotations

import json
import shlex
from collections.abc import Iterable

from nlverify.units import WorkUnit


def check_command(work: WorkUnit, option_names: Iterable[str]) -> str:
    """``nlverify check SPEC --only CHECK [--set ...] [--option ...] --seed N``;
    ``option_names``: the options the campaign set (the others are the spec's)."""
    words = ["nlverify", "check", work.spec_file, "--only", work.check]
    for name, value in work.overrides:
        words += ["--set", f"{name}={repr(value) if isinstance(value, float) else value}"]
    for name in sorted(set(option_names) & set(work.options)):
        words += ["--option", f"{name}={json.dumps(work.options[name], allow_nan=False)}"]
    words += ["--seed", str(work.seed)]
    return shlex.join(words)


__all__ = ["check_command"]
