"""Writing to a database that other processes write too: the write lock taken up front,
and a bounded retry while another writer holds it.

SQLite lets one writer at a time. A transaction that starts by reading and then writes
(``BEGIN``, SQLite's default "deferred" kind) cannot wait for the lock once another writer
has committed since its read: it fails at once with "database is locked", whatever the
busy timeout. ``BEGIN IMMEDIATE`` takes the write lock before anything is read, so a
writer either waits for it (the busy timeout) or does nothing; on "locked" or "busy" the
whole transaction is rolled back and run again after a randomized, doubling pause, until
:data:`WRITE_WAIT_S` seconds have passed. Docs: docs/store.md#locking.
"""

from __future__ import annotations

import contextlib
import random
import sqlite3
import time
from collections.abc import Callable, Iterator
from typing import TypeVar

T = TypeVar("T")

WRITE_WAIT_S = 120.0
"""How long one write may wait, in all, for the other writers (then it fails, exit 4)."""
BUSY_TIMEOUT_S = 5.0
"""SQLite's own wait for the lock within one attempt (the connection's timeout)."""
_FIRST_PAUSE_S, _LONGEST_PAUSE_S = 0.01, 1.0


def is_busy(exc: sqlite3.Error) -> bool:
    """Whether the error is another connection holding a lock (SQLITE_BUSY or _LOCKED,
    extended codes included), which waiting can cure."""
    code = getattr(exc, "sqlite_errorcode", None)
    if code is not None:
        return code & 0xFF in (sqlite3.SQLITE_BUSY, sqlite3.SQLITE_LOCKED)
    text = str(exc)
    return "locked" in text or "busy" in text


@contextlib.contextmanager
def immediate(conn: sqlite3.Connection) -> Iterator[None]:
    """One transaction holding the write lock from its first statement; rolled back on
    any exception (an inner ``db.atomic()`` becomes a savepoint of it)."""
    conn.execute("BEGIN IMMEDIATE")
    try:
        yield
        conn.execute("COMMIT")
    except BaseException:
        if conn.in_transaction:
            conn.rollback()
        raise


def retrying(step: Callable[[], T], *, wait: float = WRITE_WAIT_S) -> T:
    """``step()``, run again while it fails because the database is locked, for at most
    ``wait`` seconds in all; ``step`` must do all of its work in one transaction, so a
    failed attempt leaves nothing behind.

    Raises
    ------
    sqlite3.Error
        The last error, when it is not a lock or the time is up.
    """
    deadline = time.monotonic() + wait
    pause = _FIRST_PAUSE_S
    while True:
        try:
            return step()
        except sqlite3.OperationalError as exc:
            if not is_busy(exc) or time.monotonic() + pause > deadline:
                raise
        # random, so writers that collided do not collide again in step
        time.sleep(pause * random.uniform(0.5, 1.0))
        pause = min(2 * pause, _LONGEST_PAUSE_S)


__all__ = ["BUSY_TIMEOUT_S", "WRITE_WAIT_S", "immediate", "is_busy", "retrying"]
