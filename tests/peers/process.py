"""Starting the independent drive as a separate process and reading its state file."""

import json
import os
import pathlib
import subprocess
import sys
import time

from .udp import unique_group

REPO = pathlib.Path(__file__).resolve().parents[2]


class DrivePeer:
    """`python -m tests.peers.cia402_drive` on a fresh udp_multicast group, its state in
    `state_file`; a context manager that ends the process (SIGTERM) on exit."""

    def __init__(self, tmp_path, nodes=(1,), quirks=()):
        self.group, self.port = unique_group()
        self.state_file = pathlib.Path(tmp_path) / "drives.json"
        cmd = [sys.executable, "-m", "tests.peers.cia402_drive", "--interface", "udp_multicast",
               "--channel", self.group, "--port", str(self.port), "--state-file", str(self.state_file)]
        cmd += [a for n in nodes for a in ("--node", str(n))]
        cmd += [a for q in quirks for a in ("--quirk", q)]
        env = {**os.environ, "PYTHONPATH": str(REPO)}
        self.proc = subprocess.Popen(cmd, cwd=REPO, env=env)
        self.wait_for(lambda s: s is not None, "the peer's first state file")

    def state(self) -> dict | None:
        try:
            return json.loads(self.state_file.read_text())
        except (FileNotFoundError, json.JSONDecodeError):
            return None

    def wait_for(self, predicate, what: str, timeout_s: float = 10.0) -> dict:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            state = self.state()
            if predicate(state):
                return state
            if self.proc.poll() is not None:
                raise AssertionError(f"the drive peer exited ({self.proc.returncode}) waiting for {what}")
            time.sleep(0.02)
        raise AssertionError(f"the drive peer: no {what} within {timeout_s} s")

    def stop(self) -> dict:
        """End the process; its last state (written on SIGTERM)."""
        if self.proc.poll() is None:
            self.proc.terminate()
        assert self.proc.wait(timeout=10) == 0
        return self.state()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(timeout=10)


def sdo(bus, node: int, index: int, sub: int, raw: bytes | None = None, timeout_s: float = 2.0) -> bytes:
    """One expedited SDO exchange on `bus` (python-can): read when `raw` is None, else write `raw`
    (1, 2 or 4 bytes); the server's 8-byte answer (byte 0 = 0x80: an abort)."""
    import struct

    import can

    cmd = 0x40 if raw is None else 0x23 | (4 - len(raw)) << 2
    bus.send(can.Message(arbitration_id=0x600 + node, is_extended_id=False,
                         data=bytes([cmd]) + struct.pack("<HB", index, sub) + (raw or b"").ljust(4, b"\0")))
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        msg = bus.recv(timeout=max(0.0, end - time.monotonic()))
        if msg is not None and msg.arbitration_id == 0x580 + node:
            return bytes(msg.data)
    raise AssertionError(f"no SDO answer from node {node} for 0x{index:04X}:{sub}")
