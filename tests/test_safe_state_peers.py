"""The safe state against the independent CiA 402 drive (tests/peers/cia402_drive.py) in another
process over udp_multicast, checked on the drives' own state file: a bench killed outright leaves
the drives to stop themselves (their heartbeat consumer, armed before enabling); a start-up that
fails part way (one drive slow to enable) leaves no drive enabled."""

import subprocess
import sys
import time
from pathlib import Path

import pytest

from peer_bench import PeerBench
from peers.process import DrivePeer

from arssp_hil.errors import DeviceTimeout

NODES = (1, 2, 3)
BENCH_CONSUMER = 0x7F << 16 | 100  # the bench's node, 2 × its 50 ms heartbeat


def drives(state) -> list[dict]:
    return [state["drives"][str(n)] for n in NODES] if state else []


@pytest.mark.slow  # two processes' start-up
def test_a_killed_bench_leaves_the_drives_to_stop_themselves(tmp_path):
    with DrivePeer(tmp_path, nodes=NODES) as peer:
        bench = subprocess.Popen([sys.executable, str(Path(__file__).with_name("peer_bench.py")),
                                  peer.group, str(peer.port), *map(str, NODES)],
                                 stdout=subprocess.PIPE, text=True)
        try:
            assert bench.stdout.readline().strip() == "enabled"
            before = peer.wait_for(lambda s: all(d["state"] == "OPERATION ENABLED" and d["nmt"] == "OPERATIONAL"
                                                 for d in drives(s)), "every drive enabled")
            assert all(d["heartbeat_consumers"][0] == BENCH_CONSUMER for d in drives(before))
            bench.kill()
            bench.wait(timeout=10)
            after = peer.wait_for(lambda s: all(d["state"] != "OPERATION ENABLED" for d in drives(s)),
                                  "every drive out of OPERATION ENABLED")
        finally:
            if bench.poll() is None:
                bench.kill()
                bench.wait(timeout=10)
    for d in drives(after):
        assert d["heartbeat_consumer_timeouts"] == 1 and 0x8130 in d["emcy_sent"], d
        assert d["state"] in ("FAULT REACTION ACTIVE", "FAULT"), d   # 0x6007 = 1: fault


@pytest.mark.slow
def test_a_start_up_failing_part_way_leaves_no_peer_drive_enabled(tmp_path):
    with DrivePeer(tmp_path, nodes=NODES, quirks=["2:slow-enable=0.8"]) as peer:
        bench = PeerBench(peer.group, peer.port, NODES, heartbeat_ms=50)
        try:
            with pytest.raises(DeviceTimeout, match=r"amplifier node 2 \(pitch\): controlword 0x000F"):
                bench.start()
            enabled = peer.state()
            report = bench.safe_state.stop()
            time.sleep(1.0)                   # beyond the 0.8 s enable: nothing completes it later
            end = peer.wait_for(lambda s: s is not None, "the peer's state")
        finally:
            bench.close()
    assert drives(enabled)[0]["state"] == "OPERATION ENABLED"   # roll was up when pitch timed out
    assert report.summary() == "motors stopped: roll, pitch, azimuth"
    for d in drives(end):
        assert d["state"] == "SWITCH ON DISABLED" and d["nmt"] == "PRE-OPERATIONAL", d
        assert d["target_torque_permille"] == 0, d
