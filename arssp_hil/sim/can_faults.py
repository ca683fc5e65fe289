"""Link faults on the twins' side of one CAN channel: frame loss, frame delay and bus-off.

They act on the process data the devices send each cycle (the amplifiers' TPDO1s on `actuators`,
the boards' frames on `sensors`) — what a loss costs a control loop. SDO and NMT are confirmed
services with their own timeouts and are left alone, so the bench's quick stop on the way out is
not itself a victim of the injected loss (except on bus-off, which silences the devices entirely).

Every fault is a window of rig cycles [start, end), armed from the bench's thread between cycles
and evaluated where the twins handle the SYNC (inside the bench's send on the rig bus, a receive
thread elsewhere) by SYNC count, so when it starts does not depend on thread timing. Loss draws from a numpy generator seeded from (run seed, channel), only while a loss
window is open: a run with the same seed and schedule drops the same frames. Each window counts
what it did in its `stats` dict (the fault's entry in the record).
"""

from __future__ import annotations

import copy
import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

CHANNEL_STREAMS = {"actuators": 1, "sensors": 2}


@dataclass
class Window:
    """One fault window on a link: loss (rate, burst), delay (cycles) or bus-off."""

    kind: str  # loss | delay | bus-off
    start: int
    end: float  # math.inf: until the run ends
    rate: float = 0.0
    burst: int = 1
    delay_cycles: int = 0
    stats: dict = field(default_factory=dict)

    def open_at(self, cycle: int) -> bool:
        return self.start <= cycle < self.end


class LinkFaults:
    """The faults on the twins' transmit side of channel `name` (actuators | sensors)."""

    def __init__(self, name: str, seed: int):
        self.name = name
        self._rng = np.random.default_rng([int(seed), CHANNEL_STREAMS[name]])
        self.windows: list[Window] = []
        self._burst_left = 0
        self._queue: deque = deque()  # (due cycle, send, frame copy, window)

    def add(self, window: Window) -> Window:
        self.windows.append(window)
        return window

    def release(self, cycle: int) -> None:
        """Send every delayed frame due by `cycle`, and once no delay window is open all that are
        still queued, before this cycle's own frames: a CAN link is FIFO, nothing overtakes."""
        if not self._queue:
            return
        catch_up = not any(w.kind == "delay" and w.open_at(cycle) for w in self.windows)
        while self._queue and (catch_up or self._queue[0][0] <= cycle):
            _, send, frame, window = self._queue.popleft()
            window.stats["frames_sent_late"] = window.stats.get("frames_sent_late", 0) + 1
            send(frame)

    def transmit(self, cycle: int, send, frame) -> None:
        """Send `frame` for rig cycle `cycle` through the link's open windows."""
        if not self.windows:  # no fault on this link (the common case: every cycle, every frame)
            self._burst_left = 0
            send(frame)
            return
        active = [w for w in self.windows if w.open_at(cycle)]
        if not active:
            self._burst_left = 0
            send(frame)
            return
        for window in active:
            if window.kind == "bus-off":
                _count(window, "frames_blocked")
                return
        for window in active:
            if window.kind == "loss" and self._lost(window):
                _count(window, "frames_dropped")
                return
        for window in active:
            if window.kind == "delay":
                _count(window, "frames_delayed")
                self._queue.append((cycle + window.delay_cycles, send, copy.copy(frame), window))
                return
        send(frame)

    def _lost(self, window: Window) -> bool:
        if self._burst_left:
            self._burst_left -= 1
            return True
        if window.rate and self._rng.random() < window.rate:
            self._burst_left = window.burst - 1
            return True
        return False


def _count(window: Window, key: str) -> None:
    window.stats[key] = window.stats.get(key, 0) + 1


def cycles_for(duration_s: float, dt_s: float) -> float:
    """A window length in cycles; 0 s means until the run ends."""
    return math.inf if duration_s <= 0 else max(1, round(duration_s / dt_s))
