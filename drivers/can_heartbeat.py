"""The bench's CANopen heartbeat on the wall clock, independent of the control loop.

A daemon thread sends `0x700 + node` `[state]` every `period_s` on absolute monotonic deadlines
(a late wake-up sends once and keeps the phase, no burst), through `CanChannel.send` (thread-safe:
counted, recorded, and the echo filter's). This is acyclic traffic: the drives' heartbeat
consumers (0x1016) time it against their own clocks, so it must go on when a cycle is slow or the
loop stalls, and stop when the process does. Used on buses whose devices keep wall time; against
devices that count SYNCs (the in-process rig, `sim serve --clock sync`) the bench counts its
heartbeat in SYNCs instead (`BenchCan`).
"""

import logging
import threading
import time

import can

from .can_errors import CanBusError, TxBufferFull

log = logging.getLogger(__name__)

NMT_OPERATIONAL = 0x05


class HeartbeatProducer:
    """Heartbeat of node `node_id` on `channel` (a `CanChannel`) every `period_s` seconds."""

    def __init__(self, channel, node_id: int, period_s: float, state: int = NMT_OPERATIONAL):
        if period_s <= 0:
            raise ValueError(f"heartbeat period {period_s} s is not positive")
        self.channel, self.period_s = channel, period_s
        self._msg = can.Message(arbitration_id=0x700 + node_id, data=bytes([state]), is_extended_id=False)
        self.sent = 0
        self.send_errors = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> "HeartbeatProducer":
        """Send the first heartbeat now, then every period. Idempotent."""
        if self._thread is None:
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name="bench heartbeat", daemon=True)
            self._thread.start()
        return self

    def _run(self) -> None:
        deadline = time.monotonic()
        while not self._stop.is_set():
            try:
                self.channel.send(self._msg)
                self.sent += 1
            except (TxBufferFull, CanBusError) as exc:
                self.send_errors += 1
                log.warning("bench heartbeat not sent: %s", exc)
            deadline += self.period_s
            now = time.monotonic()
            if deadline < now:  # late: the next period from now, the phase kept
                deadline += (now - deadline) // self.period_s * self.period_s + self.period_s
            self._stop.wait(deadline - now)

    def stop(self) -> None:
        """Stop sending (joins the thread). Idempotent."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
