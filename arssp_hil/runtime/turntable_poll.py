"""The turntable's instrument poll, spread over control cycles (docs/decisions/turntable-queue.md).

Every `every_cycles` cycles a poll reads both axes' angles, then both axes' status, then the interlock:
five queries through the session's `TurntableQueue` (`turntable_queue.py`), the run's one user of
the turntable's line, which writes at most one line a cycle once the cycle's frames are in (the
table has stepped with the plant) and takes each reply before a later cycle's SYNC — in realtime
whenever it has arrived, in lockstep before the next SYNC. The five are queued together in
`after_io`, before the queue's own hook writes the first; a poll not complete by its next slot (the
line slow, or a protocol's requests ahead of it) skips that slot.

The still-base interval ends where the angles were read: `on_angles_read` is called in the cycle
in which the last angle's reply is taken — in lockstep the cycle whose state it reports; in realtime
the latest the device can have read it (a device answers on receipt, so between the query's write
and this cycle) — then `on_report` with the completed poll. The status queries come after the angle
queries, so a motion that starts between an angle's read and the interval's end shows as `moving`.
"""

from __future__ import annotations

from typing import NamedTuple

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
    """The poll: `after_io` is the loop's hook (before the queue's)."""

    def __init__(self, queue, every_cycles: int, on_angles_read, on_report):
        self.queue = queue  # the session's TurntableQueue
        self.every_cycles = int(every_cycles)
        self.on_angles_read = on_angles_read  # callable(loop): the interval ends in this cycle
        self.on_report = on_report  # callable(loop, TurntableReport)
        self._replies = None  # the poll in progress: its queries' Replies, in QUERIES order
        self.polls = 0  # completed

    def after_io(self, loop) -> None:
        """Queue a poll's five queries when one is due and the last has completed."""
        if self._replies is not None or loop.cycle % self.every_cycles:
            return
        self._replies = [self.queue.query(what, axis, self._taken) for what, axis in QUERIES]

    def _taken(self, loop, reply) -> None:
        if reply is self._replies[LAST_ANGLE]:
            self.on_angles_read(loop)
        if reply is self._replies[-1]:
            replies, self._replies = self._replies, None
            self.polls += 1
            self.on_report(loop, self._report(loop, replies))

    @staticmethod
    def _report(loop, replies) -> TurntableReport:
        roll, pitch, roll_status, pitch_status, interlock = replies
        return TurntableReport((roll.value, pitch.value), (roll.cycle, pitch.cycle),
                               (roll_status.value["moving"], pitch_status.value["moving"]),
                               interlock.value == "closed", interlock.cycle * loop.dt_s)
