"""`nlverify incremental`: the incremental check alone, with the growth table's flags."""

from __future__ import annotations

import math
from collections.abc import Sequence

from nlverify.app.check import check_spec
from nlverify.errors import UsageError
from nlverify.pipeline import CheckRun
from nlverify.progress import Progress, no_progress
from nlverify.spec.overrides import Value


def incremental_spec(path: str, *, maps: Sequence[str] = (), radii: Sequence[float] = (),
                     deltas: Sequence[float] = (), overrides: Sequence[tuple[str, Value]] = (),
                     db_path: str, command: str, store_results: bool = True,
                     progress: Progress = no_progress, expect: bool = False) -> CheckRun:
    """Run the ``incremental`` check with the command's options over the spec's.

    Raises
    ------
    UsageError
        For fewer than two distinct radii or a non-finite radius or deviation.
    """
    if radii and len(set(radii)) < 2:
        raise UsageError("--radius: give at least two radii, not all equal, so that the growth "
                         "can be fitted")
    for flag, values in (("--radius", radii), ("--delta", deltas)):
        if any(not math.isfinite(v) for v in values):
            raise UsageError(f"{flag}: expected a finite number, got inf")
    options: dict[str, object] = {}
    if maps:
        options["maps"] = list(maps)
    if radii:
        options["radii"] = sorted(radii)
    if deltas:
        options["deltas"] = list(deltas)
    return check_spec(path, db_path=db_path, command=command, only="incremental",
                      overrides=overrides, only_options=options, progress=progress,
                      store_results=store_results, expect=expect)
