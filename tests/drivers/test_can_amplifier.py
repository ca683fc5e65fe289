"""Amplifiers: canopen's own BaseNode402 drives the virtual amplifier; our driver boots, configures,
enables, quick-stops and disables it; EMCY faults, RPDO timeout, heartbeat loss and a silent node
end in typed errors naming the node. The PDO mapping of each mode is written and read back (a drive
that refuses or keeps another stops start-up); CST reproduces voltage mode up to the ‰ step; a CSP
axis follows its targets to a microradian as prescribed motion of the plant."""

import math

import can
import canopen
import numpy as np
import pytest
from canopen.profiles.p402 import BaseNode402
from canopen.sdo import SdoAbortedError

from arssp_hil.control.nominal import axis_nominals
from arssp_hil.drivers import can_cia402 as cia402
from arssp_hil.drivers import files
from arssp_hil.drivers.can_bench import BenchCan
from arssp_hil.drivers.can_errors import CommunicationFault, OvercurrentFault
from arssp_hil.errors import DeviceError, DeviceTimeout
from arssp_hil.model.base_motion import Still
from arssp_hil.model.plant import Plant, PlantParams
from arssp_hil.sim.hermite_segment import HermiteSegment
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

    gyro_mean_rates = gyro_rates


@pytest.fixture
def bench(can_profile, rig):
    with BenchCan(can_profile) as bench:
        bench.start()
        yield bench


def quick_stop(bench):
    """Quick stop every amplifier by SDO (the drive watch off: the test checks the drives)."""
    bench.watch.disarm()
    for amp in bench.amplifiers:
        amp.quick_stop()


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


@pytest.mark.slow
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


def test_a_second_start_up_begins_at_zero_volts_not_at_the_last_run_s_demand(can_profile, bench, rig):
    """A drive keeps its target through NMT reset communication: the next bench's start-up zeroes
    it by SDO, so its first period is 0 V whatever the previous run last sent."""
    run(bench, 2, u_V=(3.0, -4.0, 5.0))
    quick_stop(bench)
    bench.close()
    with BenchCan(can_profile) as second:
        second.start()
        assert [a.target_mV for a in rig.amplifiers.values()] == [0, 0, 0]
        run(second, 1, u_V=None)
        assert [a.applied_V for a in rig.amplifiers.values()] == [0.0, 0.0, 0.0]


def test_voltage_beyond_the_limit_is_clamped_and_flagged_in_the_statusword(bench, rig):
    run(bench, 1, u_V=(30.0, 0.0, 0.0))
    sample = run(bench, 1)
    assert rig.amplifiers["roll"].applied_V == 24.0
    assert sample.statusword[0] & cia402.SW_INTERNAL_LIMIT
    assert not sample.statusword[1] & cia402.SW_INTERNAL_LIMIT


def test_quick_stop_then_disable_walks_the_state_machine_down(bench, rig):
    run(bench, 3, u_V=(1.0, 1.0, 1.0))
    quick_stop(bench)
    sample = run(bench, 1, u_V=(1.0, 1.0, 1.0))  # cyclic RPDOs now carry quick stop too
    assert [cia402.state_of(int(sw)) for sw in sample.statusword] == [cia402.QUICK_STOP_ACTIVE] * 3
    assert [a.applied_V for a in rig.amplifiers.values()] == [0.0, 0.0, 0.0]
    bench.safe_stop()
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
    quick_stop(bench)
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
        assert rig.amplifiers["roll"].state == cia402.SWITCH_ON_DISABLED  # enabling comes last
    # the bench's close brought the drives it had touched to the safe state
    assert [rig.amplifiers[a].node.nmt.state for a in ("roll", "pitch")] == ["PRE-OPERATIONAL"] * 2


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


# --- PDO mapping ----------------------------------------------------------------------------------

def quiet(profile):
    profile["sensors"] = {"gyro_noise_rad_s": 0.0, "gyro_bias_rad_s": 0.0, "encoder_noise_rad": 0.0}
    return profile


def _mapping(amp, index):
    return [amp.read(index, sub) for sub in range(amp.read(index, 0) + 1)]


def test_start_writes_each_mode_s_pdo_mapping_reads_it_back_and_sends_pdos_of_that_length(
        can_profile, rig):
    can_profile["devices"]["amplifiers"]["mode"] = "cst"
    cfg = can_profile["devices"]["can"]["actuators"]
    with BenchCan(can_profile, motors=axis_nominals(can_profile), csp_axes=("azimuth",)) as bench:
        bench.start()
        roll, _, azimuth = bench.amplifiers
        assert _mapping(roll, 0x1600) == [2, 0x60400010, 0x60710010]    # controlword, torque ‰
        assert _mapping(azimuth, 0x1600) == [2, 0x607A0020, 0x60B10020]  # position µrad, µrad/s
        assert _mapping(azimuth, 0x1A00) == [2, 0x60410010, 0x20010020]  # statusword, current mA
        assert [roll.read(0x1400, 1), roll.read(0x1800, 1)] == [0x201, 0x181]  # valid again
        assert [a.mode for a in rig.amplifiers.values()] == [10, 10, 8]
        with can.Bus(interface=cfg["interface"], channel=cfg["channel"],
                     can_filters=[{"can_id": 0x200, "can_mask": 0x780}]) as spy:
            run(bench, 1, u_V=None)
            bench.send_voltages([1.0, 1.0, 0.0], targets=([0.0] * 3, [0.0] * 3))
            lengths = {}
            while len(lengths) < 3:
                msg = spy.recv(timeout=5.0)
                assert msg is not None, f"RPDOs seen: {lengths}"
                lengths[msg.arbitration_id] = len(msg.data)
        assert lengths == {0x201: 4, 0x202: 4, 0x203: 8}
        run(bench, 1, u_V=None)
        assert [a.bad_rpdos for a in rig.amplifiers.values()] == [0, 0, 0]
        assert rig.amplifiers["roll"].applied_V == pytest.approx(1.0, abs=1e-9)   # at rest: no back-EMF


def test_a_drive_that_refuses_the_mapping_stops_start_up_naming_node_and_object(can_profile, rig):
    rig.amplifiers["pitch"].pdo_mapping = "read-only"
    with BenchCan(can_profile) as bench:
        with pytest.raises(DeviceError, match=r"amplifier node 2 \(pitch\): SDO 0x1600:0 aborted: "
                                              r"Code 0x06010002, Attempt to write a read only object"):
            bench.start()
    assert {a.state for a in rig.amplifiers.values()} == {cia402.SWITCH_ON_DISABLED}  # none was enabled
    assert {a.node.nmt.state for a in rig.amplifiers.values()} <= {"PRE-OPERATIONAL"}


def test_a_drive_that_keeps_another_mapping_is_caught_on_read_back(can_profile, rig):
    can_profile["devices"]["amplifiers"]["mode"] = "cst"
    rig.amplifiers["pitch"].pdo_mapping = "ignores-writes"      # acknowledges, keeps the EDS one
    with BenchCan(can_profile, motors=axis_nominals(can_profile)) as bench:
        with pytest.raises(DeviceError, match=r"amplifier node 2 \(pitch\): 0x1600:2 reads back "
                                              r"0x20000020 after 0x60710010 was written"):
            bench.start()
    assert rig.amplifiers["pitch"].state == cia402.SWITCH_ON_DISABLED


def _remap(sdo, comm_index, map_index, cob_id, entries):
    """The CiA 301 procedure, by hand."""
    sdo[comm_index][1].raw = cob_id | 0x80000000
    sdo[map_index][0].raw = 0
    for sub, entry in enumerate(entries, 1):
        sdo[map_index][sub].raw = entry
    sdo[map_index][0].raw = len(entries)
    sdo[comm_index][1].raw = cob_id


@pytest.mark.slow
def test_the_twin_sends_and_reads_pdos_by_the_mapping_in_its_object_dictionary(bench, rig):
    run(bench, 2)
    _remap(bench.amplifiers[0].node.sdo, 0x1800, 0x1A00, 0x181, [0x60410010])   # statusword only
    _remap(bench.amplifiers[1].node.sdo, 0x1400, 0x1600, 0x202, [0x60400010, 0x60710010])
    sample = run(bench, 3, u_V=(1.0, 1.0, 1.0))
    assert sample.missing == ("amplifier:roll",)
    assert "amplifier node 1 (roll): TPDO1 of 2 bytes, expected 6" in str(bench.boards.violations[-1])
    bench.amplifiers[1].read(0x1000)    # an SDO answer: the twin has handled the RPDOs before it
    assert rig.amplifiers["pitch"].bad_rpdos == 3                    # 6-byte RPDOs, 4 mapped
    assert rig.amplifiers["pitch"].applied_V == 0.0 and rig.amplifiers["azimuth"].applied_V == 1.0


@pytest.mark.parametrize("can_interface", ["virtual"])
def test_the_twin_enforces_the_cia301_mapping_procedure(bench):
    sdo = bench.amplifiers[0].node.sdo

    def abort_code(index, subindex, value):
        with pytest.raises(SdoAbortedError) as err:
            sdo[index][subindex].raw = value
        return err.value.code

    assert abort_code(0x1600, 1, 0x60400010) == 0x08000022   # the PDO is valid
    assert abort_code(0x1400, 1, 0x210) == 0x06090030        # another COB-ID while valid
    assert abort_code(0x1400, 2, 0xFE) == 0x06090030         # only synchronous PDOs
    sdo[0x1400][1].raw = 0x80000201
    assert abort_code(0x1600, 1, 0x60400010) == 0x08000022   # sub0 is not 0
    sdo[0x1600][0].raw = 0
    assert abort_code(0x1600, 1, 0x10000020) == 0x06040041   # device type: not mappable
    assert abort_code(0x1600, 1, 0x60410010) == 0x06040041   # statusword: not an RPDO object
    assert abort_code(0x1600, 1, 0x20000010) == 0x06040041   # 16 bits of a 32-bit object
    assert abort_code(0x1600, 1, 0x30000020) == 0x06020000   # no such object
    assert abort_code(0x1600, 0, 3) == 0x06040042            # only two entries exist
    sdo[0x1600][0].raw = 2
    sdo[0x1400][1].raw = 0x201
    run(bench, 2, u_V=(0.5, 0.0, 0.0))
    assert not bench.boards.violations and bench.counters["violations"] == 0


# --- cyclic synchronous torque ----------------------------------------------------------------------

def _voltages(k):
    return np.array([2.0 * np.sin(0.02 * k), -1.5 * np.cos(0.03 * k), 0.7])


def _open_loop(profile, cycles, check=None):
    """Encoder angles of `cycles` cycles of `_voltages`; `check(rig, plant, bench, k)` after each."""
    plant = Plant(PlantParams.from_profile(profile), Still())
    with CanRig(profile, plant) as rig, BenchCan(profile, motors=axis_nominals(profile)) as bench:
        bench.start()
        angles = []
        for k in range(cycles):
            angles.append(bench.collect(bench.sync(), timeout_s=1.0).encoder_rad)
            if check is not None:
                check(rig, plant, bench, k)
            bench.send_voltages(_voltages(k))
    return np.array(angles), bench


@pytest.mark.slow
def test_cst_reproduces_voltage_mode_up_to_the_permille_step(can_profile):
    motor = can_profile["plant"]["motors"]["roll"]
    back_emf = motor["k_e"] * motor["n"]
    half_step_V = 0.5e-3 * 1.0 * motor["R_ohm"] / motor["k_t"]   # ½ ‰ of the 1 N·m rated torque
    sent = []

    def check(rig, plant, bench, k):
        applied = np.array([a.applied_V for a in rig.amplifiers.values()])
        if sent:   # the twin's current loop adds the back-EMF of the true rate at that SYNC
            u, rate_bench, rate_true = sent[-1]
            assert np.abs(applied - (u - back_emf * (rate_bench - rate_true))).max() <= half_step_V + 1e-9
            if k >= 3:  # and the bench's encoder rate is close to the true one
                assert np.abs(applied - u).max() <= half_step_V + 1e-3
        sent.append((_voltages(k), bench.encoder_rate_rad_s.copy(), plant.theta_dot.copy()))

    voltage_mode, _ = _open_loop(quiet(can_profile), 250)
    can_profile["devices"]["amplifiers"]["mode"] = "cst"
    torque_mode, bench = _open_loop(can_profile, 250, check)
    assert len(sent) == 250 and bench.counters["torque_clips"] == 0
    assert np.abs(voltage_mode).max(axis=0).min() > 0.01       # every axis moved
    np.testing.assert_allclose(torque_mode, voltage_mode, atol=3e-4, rtol=0)


def test_cst_clips_to_the_rated_torque_the_drive_reports_and_counts_it(can_profile, rig):
    can_profile["devices"]["amplifiers"]["mode"] = "cst"
    rig.amplifiers["pitch"].node.sdo[0x6076].raw = 500      # this drive's motor: 0.5 N·m rated
    with BenchCan(can_profile, motors=axis_nominals(can_profile)) as bench:
        bench.start()
        assert [amp.rated_torque_Nm for amp in bench.amplifiers] == [1.0, 0.5, 1.0]
        run(bench, 1, u_V=(24.0, -24.0, 1.0))
        run(bench, 1)
        motor = can_profile["plant"]["motors"]["roll"]
        full_V = motor["R_ohm"] / motor["k_t"]            # volts per N·m at rest
        assert [a.applied_V for a in rig.amplifiers.values()] == pytest.approx(
            [full_V * 1.0, -full_V * 0.5, 1.0], abs=1e-9)
        assert bench.counters["torque_clips"] == 2


# --- cyclic synchronous position --------------------------------------------------------------------

def test_a_hermite_segment_joins_position_and_rate_with_a_linear_acceleration():
    seg = HermiteSegment(0.25, 0.001, 0.1, 2.0, 0.1021, 2.5)
    assert seg(0.25)[:2] == pytest.approx((0.1, 2.0), abs=1e-12)
    assert seg(0.251)[:2] == pytest.approx((0.1021, 2.5), abs=1e-12)
    a0, a_mid, a1 = (seg(t)[2] for t in (0.25, 0.2505, 0.251))
    assert a_mid == pytest.approx(0.5 * (a0 + a1), rel=1e-9) and a0 != a1
    for t in (0.2502, 0.2507):
        h = 1e-7
        assert (seg(t + h)[0] - seg(t - h)[0]) / (2 * h) == pytest.approx(seg(t)[1], rel=1e-6)
        assert (seg(t + h)[1] - seg(t - h)[1]) / (2 * h) == pytest.approx(seg(t)[2], rel=1e-5)


def test_a_hermite_segments_samples_are_its_own_values_bit_for_bit():
    """`samples(times)` (the plant's one call a step) gives exactly the floats calling it gives, flat."""
    rng = np.random.default_rng(5)
    for _ in range(500):
        t0 = float(rng.uniform(0.0, 30.0))
        seg = HermiteSegment(t0, 0.001, *(float(x) for x in rng.uniform(-3.0, 3.0, 4)))
        times = [t0 + 0.001 * float(f) for f in (0.0, *rng.uniform(0.0, 1.0, 7), 1.0)]
        assert seg.samples(times) == [x for t in times for x in seg(t)]


def _bump(amplitude_rad, frequency_hz):
    """A(1 − cos ωt)²: starts at rest with zero acceleration; (θ, θ') at t."""
    w = 2 * math.pi * frequency_hz

    def at(t_s):
        c, s = math.cos(w * t_s), math.sin(w * t_s)
        return amplitude_rad * (1 - c) ** 2, 2 * amplitude_rad * (1 - c) * w * s
    return at


def test_csp_axes_follow_their_trajectories_to_a_microradian_and_the_plant_agrees_with_a_bare_one(
        can_profile):
    quiet(can_profile)
    dt = can_profile["sample_time_s"]
    paths = {0: _bump(0.02, 2.0), 2: _bump(-0.03, 3.0)}            # roll, azimuth
    plant = Plant(PlantParams.from_profile(can_profile), Still())
    samples, sent = [], []
    with CanRig(can_profile, plant) as rig, BenchCan(can_profile, csp_axes=("roll", "azimuth")) as bench:
        bench.start()
        for k in range(250):
            samples.append(bench.collect(bench.sync(), timeout_s=1.0))
            assert set(plant.prescribed) == {0, 2}
            end = (k + 2) * dt                                     # the coming period ends there
            position, velocity = np.zeros(3), np.zeros(3)
            for j, path in paths.items():
                position[j], velocity[j] = path(end)
            u = np.array([0.0, 1.5 * math.sin(0.02 * k), 0.0])
            bench.send_voltages(u, targets=(position, velocity))
            sent.append((u, position, velocity))
        assert rig.amplifiers["pitch"].mode == cia402.MODE_VOLTAGE
    for k, sample in enumerate(samples):                       # sample k shows the state at (k + 1) dt
        for j, path in paths.items():
            assert abs(sample.encoder_rad[j] - path((k + 1) * dt)[0]) <= 1e-6, (k, j)
    assert np.abs([s.encoder_rad[1] for s in samples]).max() > 1e-3   # pitch moved (coupling + voltage)
    bare = Plant(PlantParams.from_profile(can_profile), Still())
    u = np.zeros(3)
    for k, sample in enumerate(samples):                       # the same steps, prescribed by hand
        for j in paths:
            end = (round(sent[k - 1][1][j] * 1e6) * 1e-6, round(sent[k - 1][2][j] * 1e6) * 1e-6) if k else (
                bare.theta[j], 0.0)                               # the first SYNC holds the axis
            bare.prescribed[j] = HermiteSegment(bare.t_s, dt, bare.theta[j], bare.theta_dot[j], *end)
        bare.step(u)
        np.testing.assert_allclose(sample.encoder_rad, bare.encoder_angles(), atol=0.5e-8, rtol=0)
        np.testing.assert_allclose(sample.gyro_rad_s, bare.gyro_mean_rates(), atol=0.5e-6, rtol=0)
        u = np.round(sent[k][0] * 1000.0) / 1000.0


def test_a_csp_drive_not_enabled_ignores_targets_and_holds_its_position_when_enabled(can_profile, rig):
    quiet(can_profile)
    dt = can_profile["sample_time_s"]
    path = _bump(0.005, 5.0)

    def cycle(position_rad, velocity_rad_s=0.0):
        sample = bench.collect(bench.sync(), timeout_s=1.0)
        bench.send_voltages(np.zeros(3), targets=([position_rad, 0, 0], [velocity_rad_s, 0, 0]))
        return sample.encoder_rad[0]

    with BenchCan(can_profile, csp_axes=("roll",)) as bench:
        bench.start()
        for k in range(50):                                   # halfway up the bump, at 0.31 rad/s
            last = cycle(*path((k + 2) * dt))
        assert last == pytest.approx(path(0.05)[0], abs=1e-6)
        quick_stop(bench)                                    # the axis coasts, 0 V: back-EMF brakes it
        coast = [cycle(0.02) for _ in range(30)]              # targets while QUICK STOP ACTIVE
        assert rig.amplifiers["roll"].state == cia402.QUICK_STOP_ACTIVE
        assert 0 not in rig.plant.prescribed and rig.amplifiers["roll"].trajectory is None
        steps = np.diff([last, *coast])
        assert np.all(steps > 0) and np.all(np.diff(steps) < 0) and coast[-1] < 0.019   # a braked coast
        bench.amplifiers[0].enable()                          # the target sent in QUICK STOP is void
        assert cycle(0.02) == pytest.approx(coast[-1], abs=1e-8)   # holds where it is
        assert cycle(0.0101) == pytest.approx(0.02, abs=1e-6)      # the first target after enabling
        assert cycle(0.0102) == pytest.approx(0.0101, abs=1e-6)
        assert 0 in rig.plant.prescribed
        quick_stop(bench)                                    # and between two SYNCs: up again at once
        bench.amplifiers[0].enable()
        assert cycle(0.0103) == pytest.approx(0.0101, abs=1e-6)   # holds: the pending 0.0102 is void
        assert cycle(0.0103) == pytest.approx(0.0103, abs=1e-6)


def test_each_amplifier_reports_its_cia301_identity_by_sdo(bench, rig):
    ids = bench.identities()["amplifiers"]
    for axis, node_id in (("roll", 1), ("pitch", 2), ("azimuth", 3)):
        identity = ids[axis]
        assert (identity["node_id"], identity["vendor_id"], identity["product_code"], identity["revision"]) \
            == (node_id, 0, 1, 1)
        assert identity["serial"] == rig.amplifiers[axis].TWIN_SERIAL_BASE + node_id  # the twin's own
        assert identity["device_name"] == "ARSSP axis amplifier"  # 0x1008, > 4 bytes: segmented SDO
        assert identity["software_version"].startswith("arssp-hil ")


def test_a_drive_without_the_optional_name_and_version_objects_reports_none(bench, rig):
    for amp in rig.amplifiers.values():  # a drive whose dictionary lacks 0x1008/0x100A
        del amp.od[0x1008], amp.od[0x100A]
    identity = bench.amplifiers[0].identity()
    assert identity["device_name"] is None and identity["software_version"] is None
    assert identity["serial"] == rig.amplifiers["roll"].TWIN_SERIAL_BASE + 1
