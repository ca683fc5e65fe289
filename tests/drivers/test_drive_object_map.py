"""The standard CiA 402 object map against the independent drive (tests/peers/cia402_drive.py) in
another process over udp_multicast: what the bench wrote is read from the drives' own state file,
and the drives' quirks a real drive has (forced TPDO COB-ID bit 30, slow enable, mode display lag)
are accepted; the profile's object map keys and their checks."""

import math
import struct

import can
import canopen
import numpy as np
import pytest

from arssp_hil import AXES
from arssp_hil.control.nominal import axis_nominals
from arssp_hil.drivers import can_cia402 as cia402
from arssp_hil.drivers.can_amplifier import AmplifierDriver
from arssp_hil.drivers.can_bench import BenchCan
from arssp_hil.drivers.can_object_map import ARSSP_TWIN, CIA402, DriveSettings
from arssp_hil.errors import DeviceError, DeviceTimeout, ProfileError
from arssp_hil.profile import Profile, load_profile
from arssp_hil.runtime.devices import check_devices
from peers.process import DrivePeer, sdo
from peers.udp import unique_group

ENABLED = "OPERATION ENABLED"


def standard_profile(peer, *overrides) -> dict:
    """vcan with the actuators on the peer's group, the standard map in CST, the sensors on a group
    of their own (no boards: every cycle misses their frames)."""
    group, port = unique_group()
    return load_profile("vcan", [
        "devices.amplifiers.mode=cst", "devices.amplifiers.object_map=cia402",
        "devices.amplifiers.rpdo_timeout_ms=200",  # the RPDO deadline 0x1400:5, above a loaded host's stalls
        "devices.can.actuators.interface=udp_multicast", f"devices.can.actuators.channel={peer.group}",
        f"devices.can.actuators.bus_kwargs={{port: {peer.port}}}",
        "devices.can.sensors.interface=udp_multicast", f"devices.can.sensors.channel={group}",
        f"devices.can.sensors.bus_kwargs={{port: {port}}}", *overrides]).data


def wall_clock_bench(data: dict, **options) -> BenchCan:
    """A BenchCan on `data` with the heartbeat on the wall clock, its CST torques by the profile's
    controller model."""
    return BenchCan(data, motors=axis_nominals(data), heartbeat_clock="wall", **options)


def torque_demanded(state) -> bool:
    return state is not None and all(d["state"] == ENABLED and d["target_torque_permille"]
                                     for d in state["drives"].values())


def run_and_read(peer, data, cycles: int = 20, max_cycles: int = 2000):
    """Start the bench on `data` and run it at 2 V for at least `cycles` cycles, until the peer's
    state file shows every drive enabled with a torque demand (read while the bench runs); then
    disable and close, and wait for the drives to leave OPERATION ENABLED and NMT operational.
    (The drives' state while running, the number of cycles each axis's TPDO1 came in, the bench.)"""
    bench = wall_clock_bench(data)
    bench.open()
    running, tpdos = None, dict.fromkeys(AXES, 0)
    try:
        bench.start()
        for n in range(max_cycles):
            cycle = bench.sync()
            sample = bench.collect(cycle, 0.005)
            for axis in AXES:
                tpdos[axis] += f"amplifier:{axis}" not in sample.missing and math.isfinite(
                    sample.current_A[AXES.index(axis)])
            bench.send_voltages(np.full(3, 2.0))
            if n >= cycles and n % 10 == 0 and torque_demanded(state := peer.state()):
                running = state
                break
        bench.safe_stop()
    finally:
        bench.close()
    assert running is not None, f"no torque demand reached the drives in {max_cycles} cycles"
    peer.wait_for(lambda s: all(d["state"] != ENABLED and d["nmt"] != "OPERATIONAL"
                                for d in s["drives"].values()), "every drive stopped", 2.0)
    return running, tpdos, bench


def test_standard_drives_run_cst_with_the_profiles_limits_and_standard_feedback(tmp_path):
    with DrivePeer(tmp_path, nodes=(1, 2, 3)) as peer:
        data = standard_profile(peer, "devices.amplifiers.max_torque_permille=400",
                                "devices.amplifiers.abort_connection_option=1")
        running, tpdos, bench = run_and_read(peer, data)
        with can.Bus(interface="udp_multicast", channel=peer.group, port=peer.port) as bus:
            written = {(index, sub): struct.unpack_from("<I", sdo(bus, 2, index, sub), 4)[0]
                       for index, sub in ((0x1019, 0), (0x1006, 0), (0x605A, 0), (0x6073, 0), (0x1400, 5))}
        peer.stop()
    # SYNC counter 1..240, the 1 ms period, ramp then SWITCH ON DISABLED, 12 A of the peer's 5 A
    # rated current, the RPDO deadline
    assert written == {(0x1019, 0): 240, (0x1006, 0): 1000, (0x605A, 0): 2, (0x6073, 0): 2400,
                       (0x1400, 5): 200}
    for node, drive in running["drives"].items():
        assert drive["mode_display"] == 10, node
        assert drive["max_torque_permille"] == 400, node
        assert drive["abort_connection_option"] == 1, node
        assert 0 < abs(drive["target_torque_permille"]) <= 400, node
    assert all(tpdos.values()), tpdos
    for amp in bench.amplifiers:  # 0x6077 ‰ of 0x6076 (the peer: 500 mN·m) in N·m
        assert amp.rated_torque_Nm == pytest.approx(0.5)
        assert amp.feedback is not None and math.isfinite(amp.feedback)


@pytest.mark.parametrize("quirk", ["tpdo-no-rtr", "slow-enable=0.8", "mode-lag=0.05"])
def test_a_drive_quirk_a_real_drive_has_is_accepted(tmp_path, quirk):
    with DrivePeer(tmp_path, nodes=(1, 2, 3), quirks=(f"2:{quirk}",)) as peer:
        running, tpdos, _ = run_and_read(peer, standard_profile(peer))
        peer.stop()
    assert all(d["state"] == ENABLED for d in running["drives"].values())
    assert tpdos["pitch"] > 0


def test_the_enable_timeout_is_the_profiles(tmp_path):
    with DrivePeer(tmp_path, nodes=(1, 2, 3), quirks=("2:slow-enable=0.8",)) as peer:
        bench = wall_clock_bench(standard_profile(peer, "devices.amplifiers.enable_timeout_s=0.3"))
        bench.open()
        try:
            with pytest.raises(DeviceTimeout, match=r"node 2 \(pitch\).*OPERATION ENABLED within 0.3 s"):
                bench.start()
        finally:
            bench.close()


def test_the_mode_display_timeout_is_the_profiles(tmp_path):
    with DrivePeer(tmp_path, nodes=(1, 2, 3), quirks=("3:mode-lag=0.5",)) as peer:
        bench = wall_clock_bench(standard_profile(peer, "devices.amplifiers.mode_timeout_s=0.1"))
        bench.open()
        try:
            with pytest.raises(DeviceError, match=r"node 3 \(azimuth\): mode of operation 10 requested, "
                                                  r"0x6061 shows 0 after 0.1 s"):
                bench.start()
        finally:
            bench.close()


def test_profile_object_maps_per_drive_and_their_defaults():
    data = load_profile("lab", ["devices.amplifiers.per_axis={azimuth: {object_map: arssp-twin}}",
                                "devices.amplifiers.position_counts_per_rev=4096"]).data
    roll, azimuth = (DriveSettings.from_profile(data, axis) for axis in ("roll", "azimuth"))
    assert (roll.object_map, azimuth.object_map) == (CIA402, ARSSP_TWIN)
    assert roll.enable_timeout_s == 2.0 and roll.mode_timeout_s == 1.0
    assert roll.cycle_period_us == 1000 and roll.counts_per_rad(None) == pytest.approx(4096 / (2 * math.pi))
    assert [DriveSettings.from_profile(load_profile("sim").data, a).object_map for a in AXES] == [ARSSP_TWIN] * 3


def test_the_standard_map_has_no_voltage_mode():
    with pytest.raises(ProfileError, match="voltage is not a mode of roll's object map cia402"):
        load_profile("lab", ["devices.amplifiers.mode=voltage"])


def test_the_drive_position_unit_is_read_from_0x608f_and_0x6091():
    values = {(0x608F, 1): 1 << 20, (0x608F, 2): 1, (0x6091, 1): 3, (0x6091, 2): 1}
    read = lambda index, sub, optional=False: values.get((index, sub))  # noqa: E731
    assert DriveSettings().counts_per_rad(read) == pytest.approx(3 * (1 << 20) / (2 * math.pi))
    del values[(0x6091, 1)], values[(0x6091, 2)]
    assert DriveSettings().counts_per_rad(read) == pytest.approx((1 << 20) / (2 * math.pi))
    assert DriveSettings(object_map=ARSSP_TWIN).counts_per_rad(read) == 1e6


@pytest.mark.parametrize("object_map", ["cia402", "arssp-twin"])
def test_devices_check_dry_run_names_every_object_a_drive_lacks(tmp_path, capsys, monkeypatch, object_map):
    monkeypatch.setenv("COLUMNS", "2000")  # one table row per line
    with DrivePeer(tmp_path, nodes=(1, 2, 3)) as peer:
        data = standard_profile(peer, f"devices.amplifiers.object_map={object_map}",
                                f"devices.turntable.port={tmp_path / 'no-table'}",
                                f"devices.autocollimator.port={tmp_path / 'no-ac'}")
        if object_map == "arssp-twin":
            data["devices"]["amplifiers"]["mode"] = "voltage"
        assert check_devices(Profile("peer", "test", data)) == 3  # no boards, no serial devices
        end = peer.stop()
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines() if "amplifier node" in line]
    assert len(rows) == 3
    for row in rows:
        if object_map == "cia402":
            assert "object map cia402 complete" in row and "INCOMPLETE" not in row
        else:  # the manufacturer objects and the twins' µrad unit, all named in one row
            assert "INCOMPLETE" in row
            for index in ("0x2010:0", "0x2002:0", "0x2003:0", "0x2000:0", "0x2001:0", "0x60A8:0", "0x60A9:0"):
                assert index in row
            assert "0x6040:0" not in row and "0x1016:1" not in row
    for node, drive in end["drives"].items():  # a dry run: nothing enabled, no mode set
        assert drive["state"] == "SWITCH ON DISABLED" and drive["mode_display"] == 0, node
        assert drive["heartbeat_consumers"] == [0, 0, 0, 0], node


def test_csp_targets_reach_a_standard_drive_in_its_own_position_unit(tmp_path):
    """The peer counts 2^20 per revolution (0x608F), not µrad: a 0.01 rad target lands at 0.01 rad."""
    with DrivePeer(tmp_path, nodes=(1, 2, 3)) as peer:
        bench = wall_clock_bench(standard_profile(peer), csp_axes=("roll",))
        bench.open()
        try:
            bench.start()
            targets = (np.array([0.01, 0.0, 0.0]), np.zeros(3))
            roll, settled = bench.amplifiers[0], 0
            for _ in range(4000):  # until 0x6064 (TPDO1) has held the target for 100 cycles
                cycle = bench.sync()
                bench.collect(cycle, 0.002)
                bench.send_voltages(np.zeros(3), targets)
                settled = settled + 1 if abs(roll.feedback - 0.01) < 1e-4 else 0
                if settled == 100:
                    break
            held = peer.wait_for(lambda s: s["drives"]["1"]["state"] == ENABLED, "roll enabled", 2.0)
            bench.safe_stop()
        finally:
            bench.close()
        peer.stop()
    assert roll.counts_per_rad == pytest.approx((1 << 20) / (2 * math.pi))
    assert held["drives"]["1"]["mode_display"] == 8
    assert held["drives"]["1"]["position_rad"] == pytest.approx(0.01, abs=1e-4)
    assert roll.feedback == pytest.approx(0.01, abs=1e-4)  # 0x6064 in TPDO1, in rad


@pytest.mark.parametrize("key, value", [("abort_connection_option", 0), ("quick_stop_option", 9),
                                        ("max_torque_permille", 0), ("object_map", "epos4"),
                                        ("enable_timeout_s", -1)])
def test_drive_keys_out_of_range_are_refused_naming_the_key(key, value):
    with pytest.raises(ProfileError, match=f"devices.amplifiers.{key}"):
        load_profile("lab", [f"devices.amplifiers.{key}={value}"])


@pytest.mark.parametrize("forced, accepted", [(1 << 30, True), (1 << 29, False), (1 << 31, False), (0x2, False)])
def test_pdo_read_back_ignores_only_the_cob_id_bit_a_device_may_fix(forced, accepted):
    """A device forcing COB-ID bit 30 (RTR not allowed) is accepted; one showing a 29-bit frame, an
    invalid PDO or another identifier is refused, naming the object."""
    amp = AmplifierDriver(canopen.Network(), None, 1, "roll", cia402.MODE_CYCLIC_SYNC_TORQUE)
    store = {}

    def fake_sdo(index, subindex=None, value=None):
        if value is None:
            return store[(index, subindex)]
        store[(index, subindex)] = value | forced if (index, subindex) == (0x1800, 1) else value
        return value

    amp._sdo = fake_sdo
    amp._map_pdo(0x1400, 0x1600, amp.rpdo_cob_id, amp.rpdo_objects)
    if accepted:
        amp._map_pdo(0x1800, 0x1A00, amp.tpdo_cob_id, amp.tpdo_objects)
    else:
        with pytest.raises(DeviceError, match=r"node 1 \(roll\): 0x1800:1 reads back"):
            amp._map_pdo(0x1800, 0x1A00, amp.tpdo_cob_id, amp.tpdo_objects)


def test_devices_check_names_the_standard_objects_a_drive_lacks(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "2000")
    quirks = ("2:no-object=0x605A", "2:no-object=0x1019", "2:no-object=0x608F")
    with DrivePeer(tmp_path, nodes=(1, 2, 3), quirks=quirks) as peer:
        data = standard_profile(peer, f"devices.turntable.port={tmp_path / 'no-table'}",
                                f"devices.autocollimator.port={tmp_path / 'no-ac'}")
        assert check_devices(Profile("peer", "test", data)) == 3
        peer.stop()
    rows = {line.split("amplifier node ")[1][0]: line for line in capsys.readouterr().out.splitlines()
            if "amplifier node" in line}
    assert "complete" in rows["1"] and "complete" in rows["3"]
    assert "INCOMPLETE" in rows["2"] and "2 objects" in rows["2"]
    assert "0x608F:1 (Position encoder resolution: encoder increments, needed only in mode 8)" in rows["2"]
    assert "0x608F:2" in rows["2"]
    for optional in ("0x605A (Quick stop option code, optional) absent", "0x1019 (Synchronous counter "
                     "overflow value, optional) absent"):  # named, not counted as missing
        assert optional in rows["2"]
