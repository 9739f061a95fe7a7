"""How a campaign stops: SIGTERM handled as Ctrl-C, and pool workers that die with the
campaign process.

A CI runner cancels a job with SIGTERM (then SIGKILL after a grace period). The campaign
process turns SIGTERM into :class:`Terminated`, a ``KeyboardInterrupt``, so it stops its
workers, marks the campaign interrupted and prints the ``--resume`` command exactly as on
Ctrl-C (exit 143 instead of 130). A worker must not outlive the campaign process, even one
killed with SIGKILL: on Linux the kernel kills it with its parent (``PR_SET_PDEATHSIG``);
everywhere a thread of the worker sees its parent change and exits at once.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator
from types import FrameType

from nlverify.errors import Terminated

PARENT_POLL_S = 0.2
"""How often a worker looks whether its parent is still there (where prctl is not)."""
_PR_SET_PDEATHSIG = 1  # linux/prctl.h


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Within the block, SIGTERM raises :class:`Terminated` (in the main thread only,
    where Python runs signal handlers; elsewhere the block runs unchanged)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: FrameType | None) -> None:
        # once: a second SIGTERM must not break the cleanup the first one started
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        raise Terminated

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def worker_started(parent: int) -> None:
    """A pool worker's initializer: Ctrl-C is the parent's to handle (it reaches the whole
    process group), and the worker ends when ``parent`` does."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform == "linux":
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    threading.Thread(target=_exit_with, args=(parent,), name="parent-watch",
                     daemon=True).start()


def _exit_with(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(PARENT_POLL_S)
    os._exit(1)  # no cleanup: nothing the worker holds is worth a traceback


__all__ = ["PARENT_POLL_S", "sigterm_as_interrupt", "worker_started"]
