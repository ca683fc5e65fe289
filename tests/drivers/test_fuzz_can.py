"""Fuzzing the CAN decoders: sensor-board frames (DBC), TPDO1 and EMCY on the bench side, and the
virtual amplifier's RPDO/NMT/controlword handling. Any frame becomes a decoded sample, a counted
violation or nothing (SYNC, error frames); nothing raises out of a receive callback; the twin's
CiA 402 state machine always sits in a valid state (hypothesis, derandomized)."""

import copy
import math
import struct
import time
import uuid

import can
import canopen
import cantools
import pytest
from canopen.sdo import SdoAbortedError
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from arssp_hil import AXES
from arssp_hil.drivers import can_cia402 as cia402
from arssp_hil.drivers import files
from arssp_hil.drivers.can_amplifier import PDO_MAPPINGS, AmplifierDriver, mapping_entry, pdo_struct
from arssp_hil.drivers.can_bench import BenchCan
from arssp_hil.drivers.can_channel import CanChannel, _Dispatcher
from arssp_hil.drivers.can_errors import AmplifierFault
from arssp_hil.drivers.can_sensor_boards import SYNC_COB_ID, SensorBoardDriver, next_counter
from arssp_hil.errors import ProtocolViolation
from arssp_hil.model.motor import MotorParams
from arssp_hil.profile import load_profile
from arssp_hil.sim.can_amplifier import VirtualAmplifier
from arssp_hil.sim.can_network import VirtualTimeNetwork

pytestmark = pytest.mark.usefixtures("no_can_threads_left")

# Fixtures that own a bus are made once per test function (so `no_can_threads_left` can check it).
PURE = settings(max_examples=300, derandomize=True, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
BUS = settings(PURE, max_examples=40)
WAIT_S = 10.0  # bound for frames to cross the virtual bus; reaching it means the receive thread hung

SIM = load_profile("sim").data
BOARD_IDS = {axis: int(SIM["devices"]["sensor_boards"]["board_ids"][axis]) for axis in AXES}
NODE_IDS = {axis: int(SIM["devices"]["amplifiers"]["node_ids"][axis]) for axis in AXES}
DB = cantools.database.load_file(str(files.path("sensor_boards.dbc")))
BOARD_FRAMES = {0x100 + b: axis for axis, b in BOARD_IDS.items()}
TPDO_IDS = {0x180 + n: axis for axis, n in NODE_IDS.items()}
EMCY_IDS = {0x80 + n: axis for axis, n in NODE_IDS.items()}
_OD = canopen.import_od(str(files.path("amplifier.eds")), 1)
RPDO, TPDO = (pdo_struct(_OD, objects) for objects in PDO_MAPPINGS[cia402.MODE_VOLTAGE])  # cw + mV; sw + mA


def frame(can_id, data, *, remote=False, error=False):
    """A classic, FD-sized or remote (no data, DLC only) frame; extended ID above 0x7FF."""
    return can.Message(arbitration_id=can_id, data=b"" if remote else data, dlc=len(data),
                       is_extended_id=can_id > 0x7FF, is_fd=len(data) > 8, is_remote_frame=remote,
                       is_error_frame=error)


can_id = st.one_of(st.sampled_from(sorted({*BOARD_FRAMES, *TPDO_IDS, *EMCY_IDS, SYNC_COB_ID, 0x0, 0x700 + 1})),
                   st.integers(0, 0x7FF), st.integers(0x800, 0x1FFFFFFF))
payload = st.one_of(st.binary(max_size=8), st.binary(min_size=8, max_size=8), st.binary(min_size=6, max_size=6),
                    st.sampled_from([12, 16, 20, 24, 32, 48, 64]).flatmap(lambda n: st.binary(min_size=n, max_size=n)))
frames = st.builds(frame, can_id, payload, remote=st.booleans(), error=st.booleans())


@pytest.fixture(scope="module")
def boards():
    """A SensorBoardDriver on an unopened channel, fed through the channel's real dispatcher."""
    channel = CanChannel("sensors", "virtual", "fuzz-unused", 1_000_000)
    samples = []
    driver = SensorBoardDriver(channel, BOARD_IDS, lambda i, sample: samples.append((i, sample)))
    return channel, _Dispatcher(channel), driver, samples


@PURE
@given(st.lists(frames, min_size=1, max_size=20))
@pytest.mark.slow
def test_any_frame_on_the_sensors_channel_is_a_sample_a_violation_or_ignored(boards, batch):
    channel, dispatcher, driver, samples = boards
    for msg in batch:
        before = (len(samples), driver.violation_count, channel.error_frames)
        last = dict(driver._last_counter)
        dispatcher.on_message_received(msg)
        assert channel.callback_errors == 0, channel.last_callback_error
        new_samples = len(samples) - before[0]
        new_violations = driver.violation_count - before[1]
        if msg.is_error_frame:
            assert (new_samples, new_violations, channel.error_frames - before[2]) == (0, 0, 1)
        elif msg.arbitration_id in BOARD_FRAMES and len(msg.data) == 8:
            axis = BOARD_FRAMES[msg.arbitration_id]
            index, sample = samples[-1]
            values = DB.get_message_by_frame_id(msg.arbitration_id).decode(msg.data, decode_choices=False)
            assert (new_samples, new_violations, AXES[index], sample.axis) == (1, 0, axis, axis)
            assert sample.counter == values["Counter"]
            assert math.isfinite(sample.angle_rad) and abs(sample.angle_rad - values["EncoderAngle"]) < 1e-12
            assert math.isfinite(sample.rate_rad_s) and abs(sample.rate_rad_s - values["GyroRate"]) < 1e-12
            assert sample.counter_jump == (last[axis] is not None and sample.counter != next_counter(last[axis]))
        elif msg.arbitration_id in BOARD_FRAMES or msg.arbitration_id != SYNC_COB_ID:
            assert (new_samples, new_violations) == (0, 1)
            assert isinstance(driver.violations[-1], ProtocolViolation)
            assert f"0x{msg.arbitration_id:X}" in str(driver.violations[-1])
        else:
            assert (new_samples, new_violations) == (0, 0)


@pytest.fixture(scope="module")
def amplifier_side():
    """One AmplifierDriver per axis on a canopen Network that is never connected: frames are fed
    with `network.notify`, as canopen's MessageListener does in the receive thread."""
    network = canopen.Network()
    amps = {axis: AmplifierDriver(network, None, NODE_IDS[axis], axis) for axis in AXES}
    return network, amps


@PURE
@given(data=st.binary(max_size=16))
def test_decode_tpdo_gives_statusword_and_current_or_a_protocol_violation(amplifier_side, data):
    amp = amplifier_side[1]["pitch"]
    try:
        statusword, current_A = amp.decode_tpdo(data)
    except ProtocolViolation as exc:
        assert len(data) != amp.tpdo_struct.size and "node 2" in str(exc)
        return
    assert len(data) == TPDO.size
    assert statusword == int.from_bytes(data[:2], "little")
    assert current_A == int.from_bytes(data[2:], "little", signed=True) * 1e-3


@PURE
@given(can_id=st.sampled_from(sorted({*EMCY_IDS, *(0x700 + n for n in NODE_IDS.values())})),
       data=st.binary(min_size=1, max_size=8))
def test_emcy_and_heartbeat_frames_become_typed_faults_or_nothing(amplifier_side, can_id, data):
    network, amps = amplifier_side
    if can_id in EMCY_IDS and len(data) != 8:
        data = data.ljust(8, b"\0")  # canopen itself unpacks exactly 8 EMCY bytes
    amp = amps[EMCY_IDS.get(can_id) or next(a for a, n in NODE_IDS.items() if 0x700 + n == can_id)]
    before = len(amp.faults)
    network.notify(can_id, bytearray(data), time.time())
    code = int.from_bytes(data[:2], "little")
    if can_id in EMCY_IDS and code & 0xFF00:
        assert len(amp.faults) == before + 1
        fault = amp.faults[-1]
        assert isinstance(fault, AmplifierFault) and fault.code == code and fault.node_id == amp.node_id
    else:
        assert len(amp.faults) == before


# --- the virtual amplifier ------------------------------------------------------------------------

@pytest.fixture
def twin():
    channel = CanChannel("twin-actuators", "virtual", f"fuzz-twin-{uuid.uuid4().hex[:8]}", 1_000_000).open()
    network = VirtualTimeNetwork(channel, float(SIM["sample_time_s"]))
    yield network
    channel.close()


rpdo_payload = st.one_of(
    st.binary(max_size=8),
    st.builds(RPDO.pack,
              st.one_of(st.sampled_from([0x00, 0x02, 0x06, 0x07, 0x0F, 0x80, 0x8F, 0x0B, 0x1F]),
                        st.integers(0, 0xFFFF)),
              st.one_of(st.integers(-40_000, 40_000), st.integers(-(2**31), 2**31 - 1))),
    st.builds(struct.Struct("<ll").pack, st.integers(-(2**31), 2**31 - 1), st.integers(-(2**31), 2**31 - 1)),
    st.builds(struct.Struct("<Hh").pack, st.sampled_from([0x00, 0x02, 0x06, 0x07, 0x0F]),
              st.integers(-2**15, 2**15 - 1)))
twin_event = st.one_of(
    st.tuples(st.just("remap"), st.sampled_from(sorted(PDO_MAPPINGS))),
    st.tuples(st.just("rpdo"), rpdo_payload),
    st.tuples(st.just("sdo-controlword"), st.integers(0, 0xFFFF)),
    st.tuples(st.just("sdo-mode"), st.sampled_from([-1, 0, 8, 10, 1, 127, -128])),
    st.tuples(st.just("nmt-any"), st.binary(max_size=3)),
    st.tuples(st.just("nmt"), st.tuples(st.sampled_from([0x01, 0x02, 0x80, 0x81, 0x82]),
                                        st.sampled_from([0, 1, 2])).map(bytes)),
    st.tuples(st.just("cycle"), st.floats(-40.0, 40.0)),
    st.tuples(st.just("fault"), st.sampled_from(["overcurrent", "overvoltage", "overtemperature"])),
)


@PURE
@given(st.lists(twin_event, min_size=1, max_size=30))
@pytest.mark.slow
def test_the_twin_s_cia402_state_machine_stays_valid_under_any_rpdo_and_controlword(twin, events):
    network = twin
    if 1 in network:
        del network[1]
    network.subscribers.clear()
    network.tasks.clear()
    amp = VirtualAmplifier(network, 1, "roll", MotorParams(**SIM["plant"]["motors"]["roll"]))
    amp.boot()
    network.notify(0, bytearray([0x01, 1]), 0.0)  # NMT start: PDOs are processed
    for kind, value in events:
        if kind == "rpdo":
            network.notify(0x200 + 1, bytearray(value), 0.0)
        elif kind == "sdo-controlword":
            amp.node.sdo[0x6040].raw = value
        elif kind == "sdo-mode":
            try:
                amp.node.sdo[0x6060].raw = value
            except SdoAbortedError:
                assert value not in (-1, 0, 8, 10)
        elif kind == "remap":  # the CiA 301 procedure for another mode's RPDO1 mapping
            sdo, objects = amp.node.sdo, PDO_MAPPINGS[value][0]
            sdo[0x1400][1].raw = 0x80000201
            sdo[0x1600][0].raw = 0
            for sub, index in enumerate(objects, 1):
                sdo[0x1600][sub].raw = mapping_entry(_OD, index)
            sdo[0x1600][0].raw = len(objects)
            sdo[0x1400][1].raw = 0x201
        elif kind == "nmt":
            network.notify(0, bytearray(value), 0.0)
        elif kind == "nmt-any":  # the twin's own NMT handler (canopen's NmtSlave wants 2 bytes itself)
            amp._on_nmt(0, bytearray(value), 0.0)
        elif kind == "fault":
            amp.inject_fault(value)
        else:
            u_V = amp.begin_cycle(0.0, 0.01, value / 40.0)
            assert math.isfinite(u_V) and abs(u_V) <= amp.voltage_limit_V
            if amp.state != cia402.OPERATION_ENABLED:
                assert u_V == 0.0
            csp = amp.state == cia402.OPERATION_ENABLED and amp.mode == cia402.MODE_CYCLIC_SYNC_POSITION
            assert (amp.trajectory is not None) == csp
            if csp:
                assert amp.trajectory(0.0)[:2] == (0.01, value / 40.0) and u_V == 0.0
                assert all(math.isfinite(x) for x in amp.trajectory(amp.network.dt_s))
            amp.end_cycle(value)
        assert amp.state in cia402.STATE_BITS and amp.state != cia402.NOT_READY
        assert cia402.state_of(amp.statusword) == amp.state


# --- on the bus -----------------------------------------------------------------------------------

@pytest.fixture
def bench():
    data = copy.deepcopy(SIM)
    tag = uuid.uuid4().hex[:8]
    data["devices"]["can"]["actuators"] = {"interface": "virtual", "channel": f"fuzz-act-{tag}", "bitrate": 1_000_000}
    data["devices"]["can"]["sensors"] = {"interface": "virtual", "channel": f"fuzz-sen-{tag}", "bitrate": 1_000_000}
    with BenchCan(data) as bench:
        senders = {name: can.Bus(interface="virtual", channel=data["devices"]["can"][name]["channel"])
                   for name in ("actuators", "sensors")}
        yield bench, senders
        for bus in senders.values():
            bus.shutdown()


def _expected_violations(channel, msg):
    if channel == "sensors":
        if msg.arbitration_id in BOARD_FRAMES:
            return int(len(msg.data) != 8)
        return int(msg.arbitration_id != SYNC_COB_ID)
    return int(msg.arbitration_id in TPDO_IDS and len(msg.data) != TPDO.size)


bus_frames = st.builds(frame, can_id, payload, remote=st.booleans())


@BUS
@given(st.lists(st.tuples(st.sampled_from(["actuators", "sensors"]), bus_frames), min_size=1, max_size=30))
def test_random_frames_over_the_bus_never_kill_or_hang_the_receive_threads(bench, batch):
    bench, senders = bench
    channels = {"actuators": bench.actuators, "sensors": bench.sensors}
    rx_before = {name: channels[name].rx_frames for name in channels}
    violations_before = bench.counters["violations"]
    for name, msg in batch:
        senders[name].send(msg)
    deadline = time.monotonic() + WAIT_S
    for name, channel in channels.items():
        sent = sum(n == name for n, _ in batch)
        while channel.rx_frames < rx_before[name] + sent:
            assert time.monotonic() < deadline, f"{name}: receive thread stopped taking frames"
            time.sleep(0.002)
    for channel in channels.values():
        assert channel.callback_errors == 0, channel.last_callback_error
        channel.check()
    assert bench.counters["violations"] - violations_before == sum(_expected_violations(n, m) for n, m in batch)
    assert all(isinstance(f, AmplifierFault) for f in bench.faults)
