"""`DriveWatch`: every cycle, what each drive says about itself (SPEC §12 "Safe state").

Checked by `BenchCan.collect` in the control loop's thread, after the cycle's EMCYs (an EMCY is the
more specific report and is raised first), from `arm()` (the end of start-up) until `disarm()`
(any stop the bench commands):

- the TPDO1 statusword 0x6041 of every drive whose TPDO came this cycle: its CiA 402 state must be
  OPERATION ENABLED and its warning bit 7 clear (fault bit 3 is part of the FAULT states);
- each drive's heartbeat 0x700+node (producer time 0x1017 = `heartbeat_ms`): the NMT state it
  reports must be OPERATIONAL, and one must have come within the consumer time, twice the producer
  time, counted in cycles — and, on a bus with receive threads, on the monotonic clock too (a loop
  faster than real time counts cycles faster than the drive produces heartbeats; the in-process
  rig's drives keep time in SYNCs, so there the cycles alone count and lockstep stays exact).

Anything else raises `DriveStateFault` naming drive, node, state and object. Bounds: a statusword
or an NMT state in the cycle whose frame shows it (before that cycle's RPDOs go out); a missing
heartbeat at the first cycle beyond the consumer time. A missing TPDO is a missing frame
(`CycleSample.missing`): the supervisor stops the run at the 6th cycle in a row without it.
"""

from __future__ import annotations

import time

from . import can_cia402 as cia402
from .can_errors import DriveStateFault

NMT_OPERATIONAL = 0x05
NMT_NAMES = {0x00: "BOOT-UP", 0x04: "STOPPED", 0x05: "OPERATIONAL", 0x7F: "PRE-OPERATIONAL"}
SW_WARNING = 0x0080
_WHY = {
    cia402.SWITCH_ON_DISABLED: " without EMCY — STO or enable input lost",
    cia402.READY_TO_SWITCH_ON: " without EMCY — STO or enable input lost",
    cia402.SWITCHED_ON: " without EMCY — STO or enable input lost",
    cia402.NOT_READY: " without EMCY — drive power lost or restarting",
    cia402.QUICK_STOP_ACTIVE: " without EMCY — quick stop by the drive (its input or its own reaction)",
    cia402.FAULT: " without EMCY — the error code is in 0x603F",
    cia402.FAULT_REACTION_ACTIVE: " without EMCY — the error code is in 0x603F",
}


class DriveWatch:
    """The per-cycle checks for drives with control period `dt_s` and heartbeat producer time
    `heartbeat_s` (module docstring)."""

    def __init__(self, dt_s: float, heartbeat_s: float):
        self.consumer_s = 2.0 * heartbeat_s
        self.consumer_cycles = max(1, round(self.consumer_s / dt_s))
        self.armed = False
        self._seen: list[int] = []
        self._since: list[int] = []
        self._heard_s: list[float] = []

    def arm(self, amplifiers) -> None:
        """Start watching `amplifiers` (AmplifierDrivers): the drives are enabled."""
        now = time.monotonic()
        for amp in amplifiers:
            amp.heartbeat_state = None  # what it reported before NMT start does not count
        self._seen = [amp.heartbeats for amp in amplifiers]
        self._since = [0] * len(amplifiers)
        self._heard_s = [now] * len(amplifiers)
        self.armed = True

    def disarm(self) -> None:
        """Stop watching: the bench is stopping the drives itself."""
        self.armed = False

    def check(self, amplifiers, have, statuswords, synchronous: bool) -> None:
        """One cycle: `have[i]` whether drive i's TPDO came, `statuswords[i]` its statusword;
        `synchronous`: the drives keep time in SYNCs (the in-process rig bus)."""
        if not self.armed:
            return
        for i, amp in enumerate(amplifiers):
            if have[i]:
                self._check_statusword(amp, int(statuswords[i]))
            self._check_heartbeat(i, amp, synchronous)

    def _check_statusword(self, amp, statusword: int) -> None:
        state = cia402.state_of(statusword)
        if state != cia402.OPERATION_ENABLED:
            raise DriveStateFault(amp.node_id, amp.axis, f"{_where(amp)}: {state} (statusword 0x{statusword:04X}, "
                                                         f"0x6041){_WHY.get(state, '')}")
        if statusword & SW_WARNING:
            raise DriveStateFault(amp.node_id, amp.axis, f"{_where(amp)}: warning bit 7 set in OPERATION ENABLED "
                                                         f"(statusword 0x{statusword:04X}, 0x6041)")

    def _check_heartbeat(self, i: int, amp, synchronous: bool) -> None:
        if amp.heartbeats != self._seen[i]:
            self._seen[i], self._since[i], self._heard_s[i] = amp.heartbeats, 0, amp.heartbeat_at_s
            state = amp.heartbeat_state
            if state is not None and state != NMT_OPERATIONAL:
                raise DriveStateFault(amp.node_id, amp.axis, (
                    f"{_where(amp)}: NMT {NMT_NAMES.get(state, f'state 0x{state:02X}')} (heartbeat "
                    f"0x{0x700 + amp.node_id:03X} [0x{state:02X}]) — it left OPERATIONAL"))
            return
        self._since[i] += 1
        if self._since[i] > self.consumer_cycles and (
                synchronous or time.monotonic() - self._heard_s[i] > self.consumer_s):
            raise DriveStateFault(amp.node_id, amp.axis, (
                f"{_where(amp)}: no heartbeat (0x{0x700 + amp.node_id:03X}) for {self._since[i]} cycles, beyond "
                f"its consumer time {self.consumer_s * 1e3:.0f} ms (twice heartbeat_ms, 0x1017)"))


def _where(amp) -> str:
    """The drive as a message names it (built only when a check fails)."""
    return f"{amp.axis} drive (node {amp.node_id})"
