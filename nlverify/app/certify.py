"""`nlverify certify`: the lyapunov check alone, its certificates shown in full."""

from __future__ import annotations

from collections.abc import Sequence

from nlverify.app.check import check_spec
from nlverify.pipeline import CheckRun
from nlverify.progress import Progress, no_progress
from nlverify.spec.overrides import Value


def certify_spec(path: str, *, certificates: Sequence[str] = (),
                 overrides: Sequence[tuple[str, Value]] = (), db_path: str, command: str,
                 store_results: bool = True, progress: Progress = no_progress,
                 expect: bool = False) -> CheckRun:
    """Run the ``lyapunov`` check (the spec's options, ``certificates`` over them) and
    store the run as ``check`` does."""
    options: dict[str, object] = {"certificates": list(certificates)} if certificates else {}
    return check_spec(path, db_path=db_path, command=command, only="lyapunov",
                      overrides=overrides, only_options=options, progress=progress,
                      store_results=store_results, expect=expect)
