"""The bench's CAN driver (`BenchCan`) against three independent standard CiA 402 drives
(tests/peers/cia402_drive.py) in another process over udp_multicast. What counts is the drives'
own end state, read from the peer's state file after the bench has closed the bus."""

import numpy as np
import pytest

from arssp_hil.control.nominal import axis_nominals
from arssp_hil.drivers.can_bench import BenchCan
from arssp_hil.errors import BenchError
from arssp_hil.profile import load_profile
from peers.process import DrivePeer
from peers.udp import unique_group

ENABLED = {"OPERATION ENABLED", "QUICK STOP ACTIVE", "FAULT REACTION ACTIVE"}


def bench_on(peer) -> BenchCan:
    """A BenchCan in CST with the actuators on the peer's group, the sensors on a group of their
    own (no boards there: every cycle misses their frames), the heartbeat on the wall clock."""
    group, port = unique_group()
    data = load_profile("vcan", [
        "devices.amplifiers.mode=cst", "devices.amplifiers.object_map=cia402",
        "devices.can.actuators.interface=udp_multicast", f"devices.can.actuators.channel={peer.group}",
        f"devices.can.actuators.bus_kwargs={{port: {peer.port}}}",
        "devices.can.sensors.interface=udp_multicast", f"devices.can.sensors.channel={group}",
        f"devices.can.sensors.bus_kwargs={{port: {port}}}"]).data
    return BenchCan(data, motors=axis_nominals(data), heartbeat_clock="wall")


def short_run(bench: BenchCan, cycles: int = 50) -> None:
    bench.open()
    try:
        bench.start()
        for _ in range(cycles):
            cycle = bench.sync()
            bench.collect(cycle, 0.005)
            bench.send_voltages(np.full(3, 2.0))
    finally:
        bench.close()


@pytest.mark.parametrize("quirks", [(), ("2:slow-enable=0.8",), ("3:sto-after=0.02",)],
                         ids=["standard", "slow-enable", "sto"])
def test_no_drive_is_left_enabled_or_operational_after_the_bench_closes(tmp_path, quirks):
    with DrivePeer(tmp_path, nodes=(1, 2, 3), quirks=quirks) as peer:
        try:
            short_run(bench_on(peer))
        except BenchError as exc:
            print(f"the bench stopped: {exc}")
        end = peer.stop()
    for node, drive in end["drives"].items():
        assert drive["powered"], node
        assert drive["state"] not in ENABLED, (node, drive["state"])
        assert drive["nmt"] != "OPERATIONAL", (node, drive["nmt"])
        assert drive["torque_actual_permille"] == 0, node


def test_the_bench_runs_standard_drives_in_cst(tmp_path):
    with DrivePeer(tmp_path, nodes=(1, 2, 3)) as peer:
        bench = bench_on(peer)
        bench.open()
        try:
            bench.start()
            enabled = peer.wait_for(lambda s: all(d["state"] == "OPERATION ENABLED"
                                                  for d in s["drives"].values()), "all enabled", 2.0)
        finally:
            bench.close()
    assert set(enabled["drives"]) == {"1", "2", "3"}
