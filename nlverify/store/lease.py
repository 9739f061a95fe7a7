"""One runner per campaign: the lease a running campaign holds in the store.

The process that runs a campaign writes a ``campaign_leases`` row (its pid, host, when it
took the lease, and a heartbeat it renews every :data:`BEAT_S` seconds from a thread) and
deletes it when the campaign finishes or is interrupted. ``--resume`` takes the lease in
one transaction with the write lock held, so of two resumes at once one wins; it is
refused while the holder is alive, and taken over when the holder has died: on this host
its pid is not alive (kill -9), on another host its heartbeat is older than
:data:`STALE_S`. Docs: docs/store.md#the-campaign-lease.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import os
import socket
import sqlite3
import threading

from nlverify.errors import UsageError
from nlverify.store.db import Store, now
from nlverify.store.locking import BUSY_TIMEOUT_S, immediate, retrying

BEAT_S = 5.0
"""How often the holder renews its heartbeat."""
STALE_S = 60.0
"""A heartbeat older than this is a dead holder's, whatever its pid."""


@dataclasses.dataclass(frozen=True)
class Lease:
    """A row of ``campaign_leases``: who runs the campaign, since when, last seen when."""

    campaign_id: str
    pid: int
    host: str
    started: str
    heartbeat: str

    @classmethod
    def mine(cls, campaign_id: str) -> Lease:
        stamp = now()
        return cls(campaign_id, os.getpid(), socket.gethostname(), stamp, stamp)

    def age(self) -> float:
        """Seconds since the last heartbeat."""
        return (dt.datetime.now(dt.UTC) - dt.datetime.fromisoformat(self.heartbeat)
                ).total_seconds()

    def live(self) -> bool:
        """Whether the holder may still be running the campaign: on this host, whether its
        pid is alive (a heartbeat can lag while a unit holds the interpreter); on another,
        whether its heartbeat is recent."""
        if self.host == socket.gethostname():
            return pid_alive(self.pid)
        return self.age() <= STALE_S

    def describe(self) -> str:
        return (f"pid {self.pid} on {self.host}, since {self.started}, last heartbeat "
                f"{max(self.age(), 0.0):.0f} s ago")


def pid_alive(pid: int) -> bool:
    """Whether a process with this pid exists on this host (a reaped one does not)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process: it exists
        return True
    return True


def current_lease(store: Store, campaign_id: str) -> Lease | None:
    row = store.db.execute("select campaign_id, pid, host, started, heartbeat from "
                           "campaign_leases where campaign_id = ?", [campaign_id]).fetchone()
    return None if row is None else Lease(*row)


def refuse_live(store: Store, campaign_id: str, option: str) -> None:
    """Refuse the campaign while a live holder has its lease (a read: it waits for no
    lock, so a resume is refused at once even while the holder writes).

    Raises
    ------
    UsageError
        One line naming the holder (``option`` is what the user gave, e.g.
        ``--resume 0534``).
    """
    held = current_lease(store, campaign_id)
    if held is not None and held.live():
        raise UsageError(f"{option}: campaign {campaign_id} is running ({held.describe()}); "
                         "wait for it to finish or stop it (a lease whose holder died is "
                         f"taken over: at once on this host, after {STALE_S:.0f} s without "
                         "a heartbeat from another)")


def take_lease(store: Store, campaign_id: str, option: str) -> Lease:
    """Take the campaign's lease within the caller's write transaction (taking over a dead
    holder's); refused as :func:`refuse_live` says."""
    refuse_live(store, campaign_id, option)
    lease = Lease.mine(campaign_id)
    store.db.execute("insert or replace into campaign_leases (campaign_id, pid, host, "
                     "started, heartbeat) values (?, ?, ?, ?, ?)",
                     dataclasses.astuple(lease))
    return lease


def release_lease(store: Store, lease: Lease) -> None:
    """Delete our lease within the caller's write transaction (not one taken over)."""
    store.db.execute("delete from campaign_leases where campaign_id = ? and pid = ? and "
                     "host = ? and started = ?",
                     [lease.campaign_id, lease.pid, lease.host, lease.started])


class Heartbeat:
    """A thread renewing ``lease`` every :data:`BEAT_S` seconds on its own connection,
    until :meth:`stop`; a beat that cannot be written is tried at the next one."""

    def __init__(self, path: str, lease: Lease) -> None:
        self._path, self._lease = path, lease
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="campaign-lease", daemon=True)

    def __enter__(self) -> Heartbeat:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()

    def _run(self) -> None:
        conn = sqlite3.connect(self._path, timeout=BUSY_TIMEOUT_S)
        lease = self._lease
        try:
            while not self._stop.wait(BEAT_S):
                def beat() -> None:
                    with immediate(conn):
                        conn.execute("update campaign_leases set heartbeat = ? where "
                                     "campaign_id = ? and pid = ? and host = ? and started = ?",
                                     [now(), lease.campaign_id, lease.pid, lease.host,
                                      lease.started])
                try:
                    retrying(beat, wait=BEAT_S)
                except sqlite3.Error:
                    continue  # the next beat tries again; STALE_S spans many beats
        finally:
            conn.close()


__all__ = ["BEAT_S", "STALE_S", "Heartbeat", "Lease", "current_lease", "pid_alive",
           "refuse_live", "release_lease", "take_lease"]
