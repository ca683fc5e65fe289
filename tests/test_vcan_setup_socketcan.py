"""`tools/vcan-setup` (root, in the VM): creates a vcan interface with txqueuelen 1000 and is
idempotent on interfaces that exist."""

import os
import subprocess
from pathlib import Path

import pytest

SETUP = Path(__file__).resolve().parents[1] / "tools" / "vcan-setup"

pytestmark = [pytest.mark.socketcan,
              pytest.mark.skipif(not os.path.exists("/sys/class/net/vcan0"), reason="no vcan0 here (run tools/vcan-vm)")]


def test_vcan_setup_creates_and_is_idempotent():
    iface = Path("/sys/class/net/vcan7")
    try:
        for _ in range(2):  # the second run finds it there and only brings it up again
            done = subprocess.run(["bash", str(SETUP), "vcan0", "vcan7"], capture_output=True, text=True, timeout=60)
            assert done.returncode == 0, done.stderr
            assert (iface / "tx_queue_len").read_text().strip() == "1000"
            assert (iface / "type").read_text().strip() == "280"  # ARPHRD_CAN
            assert "vcan7 up, txqueuelen 1000" in done.stderr
    finally:
        subprocess.run(["ip", "link", "del", "vcan7"], capture_output=True)
