"""Cycle pacing: `lockstep` (next SYNC as soon as the cycle is done) or `realtime` (absolute deadlines).

The default (`default_pacing`) follows the devices' clock: in-process devices step per SYNC, so
lockstep; external devices keep wall time unless the profile declares them SYNC-clocked
(`devices.clock: sync`, as `sim serve --clock sync` runs them), so realtime.

Realtime keeps the phase: deadlines are t0 + k·dt on the monotonic clock; the pacer sleeps until
shortly before a deadline, then spins. A cycle that overruns its deadline is counted as a miss and the
pacer skips to the next future deadline — no catch-up burst after a stall.
"""

from __future__ import annotations

import gc
import logging
import math
import os
import time

import numpy as np

log = logging.getLogger(__name__)

CLOCKS = ("wall", "sync")  # devices.clock: the devices keep wall time / advance one period per SYNC


def devices_clock(data: dict) -> str:
    """`wall` or `sync`: the clock the profile's external devices keep (`devices.clock`, default
    wall — what hardware does)."""
    return data["devices"].get("clock", "wall")


def default_pacing(data: dict, bare: bool = False) -> str:
    """Lockstep for in-process devices and SYNC-clocked external ones; realtime for external devices
    on the wall clock."""
    if bare or data["backend"] != "external" or devices_clock(data) == "sync":
        return "lockstep"
    return "realtime"

def lockstep_warning(data: dict, pacing: str, bare: bool = False) -> str | None:
    """The warning for lockstep against external devices on the wall clock (None: no warning)."""
    if pacing == "lockstep" and not bare and data["backend"] == "external" and devices_clock(data) == "wall":
        return ("--pacing lockstep against devices on the wall clock (devices.clock: wall): SYNC goes out "
                f"as fast as frames return, not every {data['sample_time_s'] * 1e3:g} ms")
    return None


SPIN_S = 0.0002  # the last 0.2 ms before a deadline are spun, not slept
JITTER_BIN_S = 1e-6  # jitter histogram resolution; fixed memory however long the run
JITTER_BINS = 100_000  # up to 100 ms; larger jitter lands in the last bin (its exact max is kept)


class JitterStats:
    """Period-jitter statistics in fixed memory: a 1 µs histogram of |period − nominal|."""

    def __init__(self, period_s: float | None):
        self.period_s = period_s
        self.counts = np.zeros(JITTER_BINS, dtype=np.int64)
        self.stamps = 0
        self.max_s = 0.0
        self._last = None
        self._sum_period = 0.0
        self._sum_period_sq = 0.0
        self._max_period = 0.0

    def stamp(self, t_s: float) -> None:
        self.stamps += 1
        if self._last is not None:
            period = t_s - self._last
            self._sum_period += period
            self._sum_period_sq += period * period
            self._max_period = max(self._max_period, period)
            jitter = abs(period - self.period_s) if self.period_s else period
            self.max_s = max(self.max_s, jitter)
            self.counts[min(int(jitter / JITTER_BIN_S), JITTER_BINS - 1)] += 1
        self._last = t_s

    def percentile(self, q: float) -> float:
        cum = np.cumsum(self.counts)
        index = int(np.searchsorted(cum, q / 100.0 * cum[-1]))
        return min((index + 0.5) * JITTER_BIN_S, self.max_s)

    def as_dict(self, misses: int) -> dict:
        """Realtime: `jitter_*` (|period − nominal|). Lockstep has no nominal period: its jitter is
        null and `cycle_time_*` says how long a cycle took on the wall clock instead. Either way
        `period_*_s` are the measured SYNC-to-SYNC periods: mean, standard deviation, max."""
        out = {"syncs_paced": self.stamps, "deadline_misses": misses,
               "jitter_p50_s": None, "jitter_p99_s": None, "jitter_max_s": None, "period_mean_s": None,
               "period_std_s": None, "period_max_s": None}
        if self.stamps < 2:
            return out
        prefix = "jitter" if self.period_s else "cycle_time"
        n = self.stamps - 1
        mean = self._sum_period / n
        std = math.sqrt(max(0.0, self._sum_period_sq / n - mean * mean))
        return {**out, f"{prefix}_p50_s": self.percentile(50), f"{prefix}_p99_s": self.percentile(99),
                f"{prefix}_max_s": self.max_s, "period_mean_s": mean, "period_std_s": std,
                "period_max_s": self._max_period}


class LockstepPacer:
    """No waiting: simulated time runs as fast as the cycle allows."""

    name = "lockstep"

    def __init__(self, dt_s: float):
        self.dt_s = dt_s
        self.deadline_misses = 0
        self.jitter = JitterStats(None)

    def prepare(self):
        """What may take long before the loop starts (nothing in lockstep): called before the
        drives are enabled, so no pause falls between enabling and the first SYNC."""

    def start(self):
        # lockstep has no nominal period: its "jitter" is the raw cycle time (how fast the bench runs)
        self.jitter = JitterStats(self.dt_s if self.name == "realtime" else None)

    def wait(self):
        """Called before each SYNC; records the send time for jitter statistics."""
        self.jitter.stamp(time.perf_counter())

    def stop(self):
        pass

    def stats(self) -> dict:
        return self.jitter.as_dict(self.deadline_misses)


class RealtimePacer(LockstepPacer):
    """SYNC on absolute monotonic deadlines, gc frozen, optional SCHED_FIFO and CPU affinity."""

    name = "realtime"

    def __init__(self, dt_s: float, fifo_priority: int | None = None, cpu: int | None = None):
        super().__init__(dt_s)
        self.fifo_priority = fifo_priority
        self.cpu = cpu
        self._next = 0.0
        self.sched = "other"
        self.cpu_set = None
        self._affinity = None  # the CPUs allowed before start, restored by stop
        self._frozen = False

    def prepare(self):
        """A full collection, then every object frozen (hundreds of ms holding the interpreter,
        which would also stall the bench's heartbeat thread): done before the drives are enabled."""
        if not self._frozen:
            gc.collect()
            gc.freeze()
            self._frozen = True

    def start(self):
        super().start()
        self.prepare()
        gc.disable()
        self._set_scheduling()
        self._next = time.monotonic()

    def _set_scheduling(self):
        if self.cpu is not None and hasattr(os, "sched_setaffinity"):
            try:
                before = os.sched_getaffinity(0)
                os.sched_setaffinity(0, {self.cpu})
                self._affinity = before
                self.cpu_set = self.cpu
            except OSError as exc:
                log.info("CPU affinity not set: %s", exc)
        if self.fifo_priority is not None and hasattr(os, "SCHED_FIFO"):
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.fifo_priority))
                self.sched = f"fifo:{self.fifo_priority}"
            except OSError as exc:
                log.info("SCHED_FIFO not permitted: %s", exc)

    def wait(self):
        now = time.monotonic()
        if now > self._next + self.dt_s:
            missed = int((now - self._next) // self.dt_s)
            self.deadline_misses += missed
            self._next += missed * self.dt_s
        remaining = self._next - now
        if remaining > SPIN_S:
            time.sleep(remaining - SPIN_S)
        while time.monotonic() < self._next:
            pass
        super().wait()
        self._next += self.dt_s

    def stats(self) -> dict:
        return {**super().stats(), "sched": self.sched, "cpu": self.cpu_set}

    def stop(self):
        gc.enable()
        gc.unfreeze()
        self._frozen = False
        if self.sched != "other":
            try:
                os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
            except OSError:
                pass
        if self._affinity is not None:
            os.sched_setaffinity(0, self._affinity)
            self._affinity = None


def make_pacer(name: str, dt_s: float, fifo_priority: int | None = None, cpu: int | None = None) -> LockstepPacer:
    """The pacer by name; SCHED_FIFO priority and CPU affinity apply to realtime pacing only
    (to the loop's own thread: the bus receive threads keep the default policy)."""
    if name == "lockstep":
        return LockstepPacer(dt_s)
    if name == "realtime":
        return RealtimePacer(dt_s, fifo_priority, cpu)
    raise ValueError(name)
