"""The bench's drive side against the independent CiA 402 peer (tests/peers/cia402_drive.py) over
udp_multicast: `AmplifierDriver`s brought up in `BenchCan.start`'s order — registered with a
`SafeState`, booted, heartbeat producer and consumer (0x1017, 0x1016:1) written, mode CST, the bench
heartbeat started, NMT start, then enabled one by one — on the peer's standard objects only (the
bench's own configuration also writes manufacturer objects a standard drive does not have).

Run as a script it is a bench that enables its drives, prints `enabled`, then sends SYNC and its
heartbeat until it is killed: `python tests/peer_bench.py GROUP PORT NODE...`.
"""

from __future__ import annotations

import sys
import threading
import time

import can

from arssp_hil.drivers import can_cia402 as cia402
from arssp_hil.drivers.can_amplifier import NMT_START, AmplifierDriver
from arssp_hil.drivers.can_channel import CanChannel, CanopenNetwork
from arssp_hil.drivers.can_safe_state import SafeState

BENCH_NODE_ID = 0x7F
AXES = ("roll", "pitch", "azimuth")


class PeerBench:
    """Drivers for peer nodes `nodes` on udp_multicast `group`:`port`; the bench heartbeat every
    `heartbeat_ms` from a thread once `start()` has configured the drives (consumer 2 × that)."""

    def __init__(self, group: str, port: int, nodes, heartbeat_ms: int = 50):
        self.channel = CanChannel("actuators", "udp_multicast", group, 1_000_000, port=port).open()
        network = CanopenNetwork(self.channel)
        self.amps = [AmplifierDriver(network, self.channel, n, AXES[i], cia402.MODE_CYCLIC_SYNC_TORQUE)
                     for i, n in enumerate(nodes)]
        self.heartbeat_ms = heartbeat_ms
        self.safe_state = SafeState()
        self._stop = threading.Event()
        self._beating: threading.Thread | None = None

    def _beat(self) -> None:
        """One heartbeat at once, then every `heartbeat_ms`: a consumer starts monitoring at the first
        heartbeat it hears (CiA 301), so it must hear one before any drive is enabled."""
        msg = can.Message(arbitration_id=0x700 + BENCH_NODE_ID, data=b"\x05", is_extended_id=False)
        while True:
            self.channel.send(msg)
            if self._stop.wait(self.heartbeat_ms * 1e-3):
                return

    def start(self) -> None:
        for amp in self.amps:
            self.safe_state.touch(amp)
            amp.boot()
            amp.write(0x1017, 100)
            amp.write(0x1016, BENCH_NODE_ID << 16 | 2 * self.heartbeat_ms, subindex=1)
            amp.write(0x6060, cia402.MODE_CYCLIC_SYNC_TORQUE)
        self._beating = threading.Thread(target=self._beat, daemon=True)
        self._beating.start()
        time.sleep(2 * self.heartbeat_ms * 1e-3)   # the first heartbeats out before NMT start
        for amp in self.amps:
            amp.nmt(NMT_START)
        for amp in self.amps:
            amp.enable()

    def close(self) -> None:
        self._stop.set()
        if self._beating is not None:
            self._beating.join()
        self.channel.close()


def main(argv) -> int:
    group, port, *nodes = argv
    bench = PeerBench(group, int(port), [int(n) for n in nodes])
    bench.start()
    print("enabled", flush=True)
    sync = can.Message(arbitration_id=0x080, data=b"", is_extended_id=False)
    while True:  # until killed
        bench.channel.send(sync)
        time.sleep(0.01)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
