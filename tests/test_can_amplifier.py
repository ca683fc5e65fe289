"""Amplifiers: canopen's own BaseNode402 drives the virtual amplifier; our driver boots, configures,
enables, quick-stops and disables it; EMCY faults, RPDO timeout, heartbeat loss and a silent node
end in typed errors naming the node."""

import can
import canopen
import numpy as np
import pytest
from canopen.profiles.p402 import BaseNode402

from arssp_hil.drivers import can_cia402 as cia402
from arssp_hil.drivers import files
from arssp_hil.drivers.can_bench import BenchCan
from arssp_hil.drivers.can_errors import CommunicationFault, OvercurrentFault
from arssp_hil.errors import DeviceTimeout
from arssp_hil.model.base_motion import Still
from arssp_hil.model.plant import Plant, PlantParams
from arssp_hil.sim.can_rig import CanRig

pytestmark = pytest.mark.usefixtures("no_can_threads_left")


@pytest.fixture
def rig(can_profile):
    with CanRig(can_profile, Plant(PlantParams.from_profile(can_profile), Still())) as rig:
        yield rig


class StillPlant:
    """A plant that does not move: keeps the twin's SYNC handling cheap for the timer-driven client."""

    t_s = 0.0
    theta = theta_dot = current_A = np.zeros(3)

    def __init__(self):
        self.prescribed = {}

    def step(self, u_V):
        pass

    def encoder_angles(self):
        return np.zeros(3)

    def gyro_rates(self):
        return np.zeros(3)


@pytest.fixture
def bench(can_profile, rig):
    with BenchCan(can_profile) as bench:
        bench.start()
        yield bench


def run(bench, cycles, u_V=(0.0, 0.0, 0.0)):
    sample = None
    for _ in range(cycles):
        sample = bench.collect(bench.sync(), timeout_s=1.0)
        if u_V is not None:
            bench.send_voltages(u_V)
    return sample


class PatientNode402(BaseNode402):
    """BaseNode402 with timeouts for a shared, stalling build machine (same checks, more time)."""

    TIMEOUT_SWITCH_STATE_FINAL = 30.0
    TIMEOUT_SWITCH_STATE_SINGLE = 10.0
    TIMEOUT_CHECK_TPDO = 5.0
    TIMEOUT_SWITCH_OP_MODE = 10.0

    def __init__(self, node_id, object_dictionary):
        super().__init__(node_id, object_dictionary)
        # canopen's SDO client waits 0.3 s by default; BaseNode402 logs (does not raise) a failed
        # mode switch, so an SDO lost to an emulated VM's stall would only show as the wrong mode
        self.sdo.RESPONSE_TIMEOUT = 5.0


def test_canopen_base_node_402_drives_the_virtual_amplifier_to_operation_enabled_and_back(
        can_profile):
    cfg = can_profile["devices"]["can"]["actuators"]
    network = canopen.Network()
    network.connect(interface=cfg["interface"], channel=cfg["channel"], bitrate=cfg["bitrate"])
    rig = CanRig(can_profile, StillPlant()).start()
    try:
        node = PatientNode402(1, str(files.path("amplifier.eds")))
        network.add_node(node)
        node.nmt.state = "PRE-OPERATIONAL"
        node.setup_402_state_machine()
        node.nmt.state = "OPERATIONAL"
        network.sync.start(0.01)
        node.rpdo[1].start(0.01)
        node.state = "OPERATION ENABLED"
        assert rig.amplifiers["roll"].state == cia402.OPERATION_ENABLED
        node.op_mode = "CYCLIC SYNCHRONOUS TORQUE"
        assert node.op_mode == "CYCLIC SYNCHRONOUS TORQUE"
        node.state = "SWITCH ON DISABLED"
        assert rig.amplifiers["roll"].state == cia402.SWITCH_ON_DISABLED
        assert node.sdo[0x6041].raw & 0x4F == 0x40
    finally:
        network.sync.stop()
        node.rpdo[1].stop()
        network.disconnect()
        rig.stop()


def test_start_boots_configures_and_enables_every_amplifier_in_voltage_mode(bench, rig):
    sample = run(bench, 2)
    for axis, amp in rig.amplifiers.items():
        assert amp.state == cia402.OPERATION_ENABLED, axis
        assert amp.mode == cia402.MODE_VOLTAGE
        assert amp.rpdo_timeout_cycles == 20 and amp.current_limit_A == 12.0
    assert [cia402.state_of(int(sw)) for sw in sample.statusword] == [cia402.OPERATION_ENABLED] * 3
    assert bench.amplifiers[1].read(0x1017) == 100


def test_the_voltage_sent_after_cycle_k_is_applied_at_sync_k_plus_1_in_millivolts(bench, rig):
    run(bench, 1, u_V=(1.23456, -2.0, 0.0))
    assert [a.applied_V for a in rig.amplifiers.values()] == [0.0, 0.0, 0.0]
    run(bench, 1, u_V=None)
    assert [a.applied_V for a in rig.amplifiers.values()] == [1.235, -2.0, 0.0]


def test_voltage_beyond_the_limit_is_clamped_and_flagged_in_the_statusword(bench, rig):
    run(bench, 1, u_V=(30.0, 0.0, 0.0))
    sample = run(bench, 1)
    assert rig.amplifiers["roll"].applied_V == 24.0
    assert sample.statusword[0] & cia402.SW_INTERNAL_LIMIT
    assert not sample.statusword[1] & cia402.SW_INTERNAL_LIMIT


def test_quick_stop_then_disable_walks_the_state_machine_down(bench, rig):
    run(bench, 3, u_V=(1.0, 1.0, 1.0))
    bench.quick_stop()
    sample = run(bench, 1, u_V=(1.0, 1.0, 1.0))  # cyclic RPDOs now carry quick stop too
    assert [cia402.state_of(int(sw)) for sw in sample.statusword] == [cia402.QUICK_STOP_ACTIVE] * 3
    assert [a.applied_V for a in rig.amplifiers.values()] == [0.0, 0.0, 0.0]
    bench.disable()
    assert {a.state for a in rig.amplifiers.values()} == {cia402.SWITCH_ON_DISABLED}
    for amp in bench.amplifiers:
        amp.read(0x1000)                   # an SDO answer: the NMT command before it was handled
    assert {a.node.nmt.state for a in rig.amplifiers.values()} == {"PRE-OPERATIONAL"}


def test_an_emcy_fault_mid_run_raises_a_typed_fault_naming_the_node_then_quick_stop(bench, rig):
    run(bench, 5, u_V=(0.5, 0.5, 0.5))
    rig.inject_fault("pitch", "overcurrent")
    with pytest.raises(OvercurrentFault, match=r"amplifier node 2 \(pitch\): EMCY 0x2310") as err:
        run(bench, 1)
    assert (err.value.node_id, err.value.code) == (2, 0x2310)
    bench.quick_stop()
    sample = run(bench, 1)
    assert [cia402.state_of(int(sw)) for sw in sample.statusword] == [
        cia402.QUICK_STOP_ACTIVE, cia402.FAULT, cia402.QUICK_STOP_ACTIVE]
    assert bench.amplifiers[1].read(0x603F) == 0x2310
    assert len(bench.faults) == 1
    bench.amplifiers[1].enable()          # fault reset, then up again
    assert rig.amplifiers["pitch"].state == cia402.OPERATION_ENABLED


def test_no_rpdo_for_the_timeout_drops_the_amplifiers_to_quick_stop_with_an_emcy(bench, rig):
    run(bench, 3, u_V=(2.0, 2.0, 2.0))
    with pytest.raises(CommunicationFault, match=r"node 1 \(roll\): EMCY 0x8250 RPDO timeout"):
        run(bench, 25, u_V=None)
    assert {a.state for a in rig.amplifiers.values()} == {cia402.QUICK_STOP_ACTIVE}
    assert [a.applied_V for a in rig.amplifiers.values()] == [0.0, 0.0, 0.0]


def test_losing_the_bench_heartbeat_is_an_emcy_and_a_quick_stop(bench, rig):
    run(bench, 120)                        # the heartbeat at cycle 100 arms the consumers
    bench._heartbeat_cycles = 10 ** 9      # the bench stops its heartbeat
    with pytest.raises(CommunicationFault, match="EMCY 0x8130 bench heartbeat lost"):
        run(bench, 200)
    assert {a.state for a in rig.amplifiers.values()} == {cia402.QUICK_STOP_ACTIVE}


def test_amplifiers_send_their_heartbeat_every_100_syncs_of_virtual_time(bench, rig):
    beats = []
    bench.actuators.subscribe(0x702, lambda m: beats.append(bytes(m.data)))
    seen = []
    for cycles in (99, 1, 99, 1, 50):
        run(bench, cycles)
        bench.amplifiers[1].read(0x1000)   # SDO round trip: node 2's earlier frames are all in
        seen.append(len(beats))
    assert seen == [0, 1, 1, 2, 2]
    assert beats == [b"\x05", b"\x05"]   # NMT OPERATIONAL


def test_an_amplifier_that_never_answers_is_a_timeout_naming_its_node(can_profile, rig):
    can_profile["devices"]["amplifiers"]["boot_timeout_s"] = 0.3
    rig.inject_fault("azimuth", "mute")
    with BenchCan(can_profile) as bench:
        with pytest.raises(DeviceTimeout, match=r"amplifier node 3 \(azimuth\): no boot-up .* 0.3 s"):
            bench.start()
        assert rig.amplifiers["roll"].state == cia402.OPERATION_ENABLED


def test_an_amplifier_that_stops_mid_run_shows_as_missing_frames(bench, rig):
    run(bench, 2)
    rig.inject_fault("roll", "mute")
    sample = bench.collect(bench.sync(), timeout_s=0.3)
    assert sample.missing == ("amplifier:roll",)
    assert np.isnan(sample.current_A[0]) and not np.isnan(sample.current_A[1])
    assert bench.counters["missed_cycles"] == 1


def test_a_tpdo_of_the_wrong_length_is_a_counted_violation_not_a_crash(can_profile, bench):
    cfg = can_profile["devices"]["can"]["actuators"]
    run(bench, 1)
    with can.Bus(interface=cfg["interface"], channel=cfg["channel"]) as intruder:
        intruder.send(can.Message(arbitration_id=0x181, data=b"\x27\x02\x00", is_extended_id=False))
        bench.amplifiers[0].read(0x1000)   # the intruder's frame came before this SDO answer
    assert bench.counters["violations"] == 1
    assert "amplifier node 1 (roll): TPDO1 of 3 bytes, expected 6" in str(bench.boards.violations[-1])
    assert run(bench, 1).missing == ()
