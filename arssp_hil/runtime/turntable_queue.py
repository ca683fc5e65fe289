"""The turntable's line during a run: every query and setting in the order asked, one in flight at a
time, none waited for in a realtime cycle (docs/decisions/turntable-queue.md).

All of a session's turntable traffic goes through its one `TurntableQueue`: the instrument poll's
five queries (`turntable_poll.py`), a protocol's own reads (isolation's base angle, a move's start
angle and in-position status) and its settings (modes, moves, sines, the interlock). A request is
queued (`query`, `setting`) and returns a `Reply` at once. The queue writes the head request's line in
the loop's `after_io` hook, when none is in flight — one line a cycle at most — and takes its reply
in the `before_sync` hook of a later cycle: in realtime once it has arrived (no cycle waits for the
line, ≈ 1–3 ms a transaction at 115200 baud), in lockstep (`wait`) before the next SYNC, so the table
answers from the state the cycle left, and a setting acts before the next plant step, whatever the
host load. The taken reply fills its `Reply` — the value, and `cycle`, the cycle it was taken in (in
lockstep the cycle whose state it reports; in realtime the latest the device can have read it: it
answers on receipt) — and calls its `on_reply(loop, reply)`.

The interlock is the operator's: `arm_interlock(remote)`, queued before any motion line, reads it and
ends the run (`InterlockOpen`, exit 3) while it is open; only a profile that allows remote arming
(`devices.turntable.remote_arming: true`, the twins' profiles) has the bench close it instead, and a
table that refuses to close (its door open: error 201) ends the run the same way.

Between `loop.run` calls nothing is written or waited for: a protocol asks, runs cycles, and reads
the `Reply` once it is `done`. A setting is checked when it is queued (`DemandOutOfRange` at once);
an error reply, a timeout or an unusable reply raises from the cycle that takes it, as the blocking
command did between cycles. Requests still queued when the session closes are never written (the
session's stop opens the interlock and stops every axis).
"""

from __future__ import annotations

from collections import deque
from functools import partial

from arssp_hil.drivers.turntable import CommandRefused
from arssp_hil.errors import SafetyTrip

INTERLOCK_OPEN = ("turntable interlock open: close the enclosure door and arm the interlock at the "
                  "turntable controller, then run again")


class InterlockOpen(SafetyTrip):
    """The turntable's interlock is open before a motion: the operator arms it (exit 3)."""


def remote_arming(data: dict) -> bool:
    """Whether the profile lets the bench close the turntable's interlock itself."""
    return bool(data["devices"]["turntable"].get("remote_arming", False))


def _require_closed(loop, reply) -> None:
    if reply.value != "closed":
        raise InterlockOpen(INTERLOCK_OPEN)


class Reply:
    """A queued request's outcome: `done` once its reply is taken; `value` (a setting's is `{}`) and
    `cycle`, the loop's cycle when it was taken."""

    __slots__ = ("value", "cycle", "on_reply", "on_refused")

    def __init__(self, on_reply=None, on_refused=None):
        self.value = None
        self.cycle = None
        self.on_reply = on_reply  # callable(loop, reply) or None
        self.on_refused = on_refused  # CommandRefused -> the error raised instead, or None

    @property
    def done(self) -> bool:
        return self.cycle is not None


class TurntableQueue:
    """One driver's requests during the loop; `after_io` and `before_sync` are the loop's hooks."""

    def __init__(self, driver, wait: bool):
        self.driver = driver
        self.wait = bool(wait)
        self._queue = deque()  # (write the line, its Reply), in the order asked
        self._in_flight = None  # the Reply of the line written, its reply not yet taken

    def query(self, what: str, axis: str | None = None, on_reply=None) -> Reply:
        """Queue a query (`Turntable.send_query`: interlock, an axis's position or status)."""
        reply = Reply(on_reply)
        self._queue.append((partial(self.driver.send_query, what, axis), reply))
        return reply

    def setting(self, what: str, *args) -> Reply:
        """Queue a setting (`Turntable.setting_lines`: one of SETTINGS, the blocking method's arguments), checked now;
        its Reply is done once the table has acknowledged its last line."""
        lines = self.driver.setting_lines(what, *args)
        replies = [Reply() for _ in lines]
        self._queue.extend((partial(self.driver.send_setting, line), reply) for line, reply in zip(lines, replies))
        return replies[-1]

    def arm_interlock(self, remote: bool) -> Reply:
        """Queue what makes the interlock closed before any motion queued after it: with `remote`
        `ILK CLOSE` (its `OK` the table's word that it closed; refused → `InterlockOpen`), else `ILK?`
        (open → `InterlockOpen`). The instrument poll reads it again every poll."""
        if not remote:
            return self.query("interlock", on_reply=_require_closed)
        replies = []
        for line in self.driver.setting_lines("interlock", "close"):
            replies.append(Reply(on_refused=lambda exc: InterlockOpen(f"{INTERLOCK_OPEN} ({exc})")))
            self._queue.append((partial(self.driver.send_setting, line), replies[-1]))
        return replies[-1]

    @property
    def idle(self) -> bool:
        """Nothing queued and nothing in flight."""
        return self._in_flight is None and not self._queue

    def after_io(self, loop) -> None:
        """Write the head request's line, if none is in flight."""
        if self._in_flight is not None or not self._queue:
            return
        send, reply = self._queue.popleft()
        send()
        self._in_flight = reply

    def before_sync(self, loop) -> None:
        """Take the reply to the line in flight if it is there (lockstep: wait for it)."""
        if self._in_flight is None:
            return
        reply = self._in_flight
        try:
            value = self.driver.take_reply(wait=self.wait)
        except CommandRefused as exc:
            self._in_flight = None
            if reply.on_refused is not None:
                raise reply.on_refused(exc) from None
            raise
        except BaseException:
            self._in_flight = None  # the driver has let the line go: its error ends the run
            raise
        if value is None:
            return
        self._in_flight = None
        reply.value, reply.cycle = value, loop.cycle
        if reply.on_reply is not None:
            reply.on_reply(loop, reply)
