"""The safe state against the independent CiA 402 drive (tests/peers/cia402_drive.py) in another
process over udp_multicast, checked on the drives' own state file: a bench killed outright leaves
the drives to stop themselves (their heartbeat consumer, armed before enabling); a start-up that
fails part way (one drive slow to enable) leaves no drive enabled. And the whole bench against the
twins served in another process: a killed run leaves them to stop themselves."""

import subprocess
import sys
import time
from pathlib import Path

import pytest

from peer_bench import PeerBench
from peers.process import DrivePeer
from test_external_udp_multicast import served  # noqa: F401 - the fixture

from arssp_hil.drivers import can_cia402 as cia402
from arssp_hil.drivers.can_amplifier import AmplifierDriver
from arssp_hil.drivers.can_channel import CanChannel, CanopenNetwork
from arssp_hil.errors import DeviceTimeout

NODES = (1, 2, 3)
BENCH_CONSUMER = 0x7F << 16 | 100  # the bench's node, 2 × its 50 ms heartbeat


def drives(state) -> list[dict]:
    return [state["drives"][str(n)] for n in NODES] if state else []


@pytest.mark.slow  # two processes' start-up
def test_a_killed_bench_leaves_the_drives_to_stop_themselves(tmp_path):
    with DrivePeer(tmp_path, nodes=NODES) as peer:
        bench = subprocess.Popen([sys.executable, str(Path(__file__).parents[1] / "peer_bench.py"),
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
    with DrivePeer(tmp_path, nodes=NODES, quirks=["2:slow-enable=3.0"]) as peer:   # beyond the 2 s enable timeout
        bench = PeerBench(peer.group, peer.port, NODES, heartbeat_ms=50)
        try:
            with pytest.raises(DeviceTimeout, match=r"amplifier node 2 \(pitch\): controlword 0x000F"):
                bench.start()
            enabled = peer.state()
            report = bench.safe_state.stop()
            time.sleep(1.5)                   # beyond the 3.0 s enable: nothing completes it later
            end = peer.wait_for(lambda s: s is not None, "the peer's state")
        finally:
            bench.close()
    assert drives(enabled)[0]["state"] == "OPERATION ENABLED"   # roll was up when pitch timed out
    assert report.summary() == "motors stopped: roll, pitch, azimuth"
    for d in drives(end):
        assert d["state"] == "SWITCH ON DISABLED" and d["nmt"] == "PRE-OPERATIONAL", d
        assert d["target_torque_permille"] == 0, d


@pytest.mark.slow  # sim serve's start-up, then a realtime run until it has recorded 300 cycles
@pytest.mark.parametrize("served", ["wall"], indirect=True)
def test_a_killed_run_leaves_the_served_twins_to_stop_themselves(tmp_path, served):
    """The whole bench (`arssp-hil run`, external backend) against the twins served in another
    process on the wall clock: SIGKILL it mid-run; each drive's heartbeat consumer, armed before it
    was enabled, stops it — read back from the drives themselves (statusword 0x6041, error code
    0x603F) over the bus afterwards."""
    args = served.bench_sets
    out = tmp_path / "run"
    run = subprocess.Popen([sys.executable, "-m", "arssp_hil", "run", "paper-sim", "--profile", "vcan",
                            "--controller", "smc", "--decoupling", "on", "--quiet",
                            "--set", "protocols.paper-sim.duration_s=60",
                            "--set", "devices.sensor_boards.frame_deadline_ms=200",
                            "--set", "devices.amplifiers.rpdo_timeout_ms=5000",  # the heartbeat (200 ms) stops them first
                            *args, "--out", str(out)],
                           cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        csv = out / "data" / "smc-decoupling-on.csv"
        end = time.monotonic() + 120
        while not (csv.exists() and len(csv.read_text().splitlines()) > 300):
            assert run.poll() is None, run.stderr.read()
            assert time.monotonic() < end, "the run recorded no 300 cycles"
            time.sleep(0.05)
    finally:
        run.kill()
        run.wait(timeout=10)
    sets = dict(a.split("=", 1) for a in args[1::2])
    for axis, (state, error_code) in _drive_states_once_stopped(sets).items():
        assert state == cia402.QUICK_STOP_ACTIVE and error_code == 0x8130, (axis, state, hex(error_code))


def _drive_states_once_stopped(sets: dict, timeout_s: float = 10.0) -> dict:
    """Each served drive's (CiA 402 state, 0x603F) read by SDO, once none is OPERATION ENABLED."""
    port = int(sets["devices.can.actuators.bus_kwargs"].split(": ")[1].rstrip("}"))
    channel = CanChannel("actuators", "udp_multicast", sets["devices.can.actuators.channel"], 1_000_000,
                         port=port).open()
    try:
        network = CanopenNetwork(channel)
        amps = [AmplifierDriver(network, channel, n, axis) for n, axis in zip(NODES, ("roll", "pitch", "azimuth"))]
        end = time.monotonic() + timeout_s
        while True:
            states = {amp.axis: amp.state() for amp in amps}
            if cia402.OPERATION_ENABLED not in states.values() or time.monotonic() > end:
                return {amp.axis: (states[amp.axis], int(amp.read(0x603F))) for amp in amps}
            time.sleep(0.05)
    finally:
        channel.close()
