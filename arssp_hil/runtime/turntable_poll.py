"""The turntable's instrument poll, spread over control cycles (docs/control.md "The turntable poll").

Every `every_cycles` cycles a poll reads both axes' angles, then both axes' status, then the interlock:
five queries, at most one written in any cycle. Each is written once the cycle's frames are in
(`after_io`: the table has stepped with the plant), and its reply taken before a later cycle's SYNC
(`before_sync`); the next query goes out only after it. In realtime a reply is taken whenever it has
arrived — no cycle waits for the line (≈ 1–3 ms a transaction at 115200 baud) — and one that is late
just holds the poll back. In lockstep (`wait`) each reply is waited for before the next SYNC, so the
table answers from the state the cycle left whatever the host load, as the autocollimator's
catch-up does; blocking is harmless there, lockstep has no deadlines.

The still-base interval ends where the angles were read: `on_angles_read` is called in the cycle
in which the last angle's reply is taken — in lockstep the cycle whose state it reports; in realtime
the latest the device can have read it (a device answers on receipt, so between the query's write
and this cycle) — then `on_report` with the completed poll. The status queries come after the angle
queries, so a motion that starts between an angle's read and the interval's end shows as `moving`.
"""

from __future__ import annotations

from typing import NamedTuple

AXES = ("roll", "pitch")
QUERIES = (("position", "roll"), ("position", "pitch"), ("status", "roll"), ("status", "pitch"),
           ("interlock", None))
LAST_ANGLE = 1  # the index in QUERIES of the last angle query


class TurntableReport(NamedTuple):
    """One completed poll: everything from the same poll."""

    angles_rad: tuple[float, float]  # roll, pitch, as reported
    read_cycles: tuple[int, int]     # the cycles each angle's reply was taken in (module doc)
    moving: tuple[bool, bool]        # each axis's status bit `moving`
    interlock_closed: bool
    t_s: float                       # bench time at which the interlock was read


class TurntablePoll:
    """The poll's state machine: `after_io` and `before_sync` are the loop's hooks."""

    def __init__(self, driver, every_cycles: int, wait: bool, on_angles_read, on_report):
        self.driver = driver
        self.every_cycles = int(every_cycles)
        self.wait = bool(wait)
        self.on_angles_read = on_angles_read  # callable(loop): the interval ends in this cycle
        self.on_report = on_report  # callable(loop, TurntableReport)
        self._index = None  # the query of the poll in progress (its place in QUERIES); None between polls
        self._in_flight = False  # a query written, its reply not yet taken
        self._values = []
        self._cycles = []
        self.polls = 0  # completed

    def after_io(self, loop) -> None:
        """Write the poll's next query, if none is in flight and a poll is in progress or due."""
        if self._in_flight:
            return
        if self._index is None:
            if loop.cycle % self.every_cycles:  # a realtime poll late past its slot waits for the next
                return
            self._index, self._values, self._cycles = 0, [], []
        what, axis = QUERIES[self._index]
        self.driver.send_query(what, axis)
        self._in_flight = True

    def before_sync(self, loop) -> None:
        """Take the reply to the query in flight if it is there (lockstep: wait for it)."""
        if not self._in_flight:
            return
        value = self.driver.take_query(wait=self.wait)
        if value is None:
            return
        self._values.append(value)
        self._cycles.append(loop.cycle)
        self._in_flight = False
        if self._index == LAST_ANGLE:
            self.on_angles_read(loop)
        self._index += 1
        if self._index == len(QUERIES):
            self._index = None
            self.polls += 1
            self.on_report(loop, self._report(loop))

    def _report(self, loop) -> TurntableReport:
        roll, pitch, roll_status, pitch_status, interlock = self._values
        return TurntableReport((roll, pitch), (self._cycles[0], self._cycles[1]),
                               (roll_status["moving"], pitch_status["moving"]), interlock == "closed",
                               self._cycles[4] * loop.dt_s)
