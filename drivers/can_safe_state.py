"""`SafeState`: the one way the bench leaves the drives, whatever ends the run.

`BenchCan` owns one; every drive is registered (`touch`) before the bench first talks to it at
start-up, so a start-up that fails part way, a normal end, an exception, a signal and a safety trip
all end in the same `stop()`. For every registered drive, in phases so that no drive waits for
another's confirmation before its own demand is zero:

1. an RPDO with controlword Disable voltage and a zero demand (replacing the one the drive holds
   for its next SYNC), then NMT enter PRE-OPERATIONAL: no PDO is applied any more, and no RPDO
   deadline (0x1400:5) runs out while the slower steps below go on — every drive before them;
2. zero demand: the target object (0x2000 voltage, 0x6071 torque) = 0 by SDO, every drive before
   any of the slower steps below;
3. controlword 0x6040 = Disable voltage (0x00) by SDO: CiA 402 SWITCH ON DISABLED, the power stage
   off (a drive in FAULT stays in FAULT, also off);
4. statusword 0x6041 read back by SDO: the drive has confirmed when it shows a state whose power
   stage is off (`STOPPED_STATES`).

A drive that does not answer an SDO is not asked again (its NMT command is still sent). `stop()`
returns a `SafeStopReport` (`summary()` is the console line: the drives that confirmed, and each
that did not with what it showed); a second `stop()` with no drive touched since returns the same
report.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

from canopen.sdo import SdoCommunicationError

from arssp_hil.errors import BenchError, DeviceTimeout

from . import can_cia402 as cia402
from .can_amplifier import NMT_PRE_OPERATIONAL, AmplifierDriver

log = logging.getLogger(__name__)

STOPPED_STATES = (cia402.SWITCH_ON_DISABLED, cia402.READY_TO_SWITCH_ON, cia402.NOT_READY, cia402.FAULT)


@dataclass
class DriveEnd:
    """How one drive ended: its axis, node, the statusword read back (None: no answer) and why it
    did not confirm (None: it did)."""

    axis: str
    node_id: int
    statusword: int | None
    problem: str | None

    @property
    def confirmed(self) -> bool:
        return self.problem is None

    @property
    def state(self) -> str | None:
        return None if self.statusword is None else cia402.state_of(self.statusword)


@dataclass
class SafeStopReport:
    """Every touched drive's end (`drives`, in the order they were touched)."""

    drives: list[DriveEnd]

    @property
    def unconfirmed(self) -> list[DriveEnd]:
        return [d for d in self.drives if not d.confirmed]

    def summary(self) -> str:
        """`motors stopped: roll, pitch; azimuth did NOT confirm (statusword 0x0037 OPERATION
        ENABLED)`; `no motor had been started` when no drive was touched."""
        if not self.drives:
            return "no motor had been started"
        confirmed = [d.axis for d in self.drives if d.confirmed]
        parts = [f"motors stopped: {', '.join(confirmed)}"] if confirmed else ["no motor confirmed its stop"]
        parts += [f"{d.axis} did NOT confirm ({d.problem})" for d in self.unconfirmed]
        return "; ".join(parts)


class SafeState:
    """The drives touched so far and the sequence that stops them (module docstring)."""

    def __init__(self):
        self.drives: list[AmplifierDriver] = []
        self.report: SafeStopReport | None = None

    def touch(self, amp: AmplifierDriver) -> None:
        """Register `amp` before the bench first talks to it (idempotent)."""
        if amp not in self.drives:
            self.drives.append(amp)
        self.report = None   # touched again (a start-up after a stop): it must be stopped again

    @property
    def pending(self) -> bool:
        """Drives were touched and not stopped since."""
        return bool(self.drives) and self.report is None

    def stop(self) -> SafeStopReport:
        """Bring every touched drive to the safe state and read each one's statusword back."""
        if self.report is not None:
            return self.report
        dead: dict[int, str] = {}  # id(amp) -> why it is not asked again
        interrupted: list[BaseException] = []  # a second Ctrl-C or a signal: raised once all is done

        def each(action, drives=None, even_dead=False):
            for amp in self.drives if drives is None else drives:
                if id(amp) in dead and not even_dead:
                    continue
                try:
                    action(amp)
                except BenchError as exc:
                    log.error("safe state: %s", exc)
                    if isinstance(exc, DeviceTimeout) and isinstance(exc.__cause__, SdoCommunicationError):
                        dead[id(amp)] = f"node {amp.node_id}: no SDO answer within {amp.SDO_TIMEOUT_S} s"
                except Exception:  # noqa: BLE001 - a bug in one step must not keep the others from stopping
                    log.exception("safe state: node %s (%s)", amp.node_id, amp.axis)
                except BaseException as exc:  # noqa: BLE001 - KeyboardInterrupt, SystemExit: finish first
                    interrupted.append(exc)

        each(lambda amp: amp.zero_pending_rpdo(cia402.CW_DISABLE_VOLTAGE))
        each(lambda amp: amp.nmt(NMT_PRE_OPERATIONAL), even_dead=True)   # unconfirmed: every drive is told
        each(AmplifierDriver.zero_demand)
        each(AmplifierDriver.disable)
        ends = []
        for amp in self.drives:
            ends.append(self._read_back(amp, dead.get(id(amp))))
        self.report = SafeStopReport(ends)
        log.info("safe state: %s", self.report.summary())
        if interrupted:
            raise interrupted[0]
        return self.report

    @staticmethod
    def _read_back(amp: AmplifierDriver, dead: str | None) -> DriveEnd:
        if dead is not None:
            return DriveEnd(amp.axis, amp.node_id, None, dead)
        try:
            statusword = amp.statusword()
        except Exception as exc:  # noqa: BLE001 - not read is not confirmed, whatever the reason
            return DriveEnd(amp.axis, amp.node_id, None, f"statusword 0x6041 not read: {exc}")
        state = cia402.state_of(statusword)
        problem = None if state in STOPPED_STATES else f"statusword 0x{statusword:04X} {state}"
        return DriveEnd(amp.axis, amp.node_id, statusword, problem)
