"""The safe state on every exit path, checked on the devices: after a normal end, a start-up that
fails part way, an exception, a safety trip and a drive that drops out of OPERATION ENABLED without
an EMCY, every twin the bench touched shows SWITCH ON DISABLED (statusword 0x6041) and NMT
PRE-OPERATIONAL, with a zero demand; and the console names what confirmed."""

import contextlib
import json

import pytest

from arssp_hil import AXES
from arssp_hil.cli import main
from arssp_hil.control.law import ControlLaw
from arssp_hil.drivers import can_cia402 as cia402
from arssp_hil.drivers.can_bench import BenchCan
from arssp_hil.drivers.can_errors import DriveStateFault
from arssp_hil.drivers.can_safe_state import SafeState
from arssp_hil.model.base_motion import Still
from arssp_hil.model.plant import Plant, PlantParams
from arssp_hil.sim.can_rig import CanRig

pytestmark = pytest.mark.usefixtures("no_can_threads_left")

SHORT = ["paper-sim", "--controller", "smc", "--decoupling", "on",
         "--set", "protocols.paper-sim.duration_s=0.6", "--set", "protocols.paper-sim.coupling_window_s=[0.45,0.6]"]


@pytest.fixture
def twins(amplifier_twins):
    """The in-process rigs the runs build (their amplifier twins by axis), and the quirks to set on
    them before the bench starts (`quirks[axis] = {attribute: value}`)."""
    return amplifier_twins, amplifier_twins.quirks


def run(tmp_path, capsys, *args):
    out = tmp_path / "run"
    code = main(["run", *SHORT, *args, "--quiet", "--out", str(out)])
    record = json.loads((out / "record.json").read_text())
    return code, record, capsys.readouterr().err


def assert_safe(amplifiers):
    for axis, amp in amplifiers.items():
        assert cia402.state_of(amp.statusword) == cia402.SWITCH_ON_DISABLED, (axis, amp.state)
        assert amp.node.nmt.state == "PRE-OPERATIONAL", axis
        assert amp.target_mV == amp.target_torque_permille == 0, axis


def test_a_normal_end_leaves_every_drive_disabled_and_pre_operational(tmp_path, capsys, twins):
    rigs, _ = twins
    code, record, _ = run(tmp_path, capsys)
    assert code == 0, record["faults"]
    assert_safe(rigs[-1])
    assert record["variants"][0]["motors_stopped"] == "motors stopped: roll, pitch, azimuth"


def test_a_start_up_failing_part_way_leaves_no_drive_enabled(tmp_path, capsys, twins):
    rigs, quirks = twins
    quirks["azimuth"] = {"slow_enable": True}   # roll and pitch are enabled when azimuth times out
    code, record, err = run(tmp_path, capsys)
    assert code == 3
    assert "amplifier node 3 (azimuth)" in record["faults"][0]["message"]
    assert_safe(rigs[-1])
    assert "motors stopped: roll, pitch, azimuth; data in" in err


def test_an_exception_mid_run_leaves_every_drive_disabled(tmp_path, capsys, twins, monkeypatch):
    rigs, _ = twins
    step, calls = ControlLaw.step, []

    def failing(self, *args):
        calls.append(1)
        if len(calls) == 50:
            raise RuntimeError("a bug in the law")
        return step(self, *args)
    monkeypatch.setattr(ControlLaw, "step", failing)
    code, record, _ = run(tmp_path, capsys)
    assert code == 4 and record["faults"][0]["kind"] == "InternalError"
    assert_safe(rigs[-1])


def test_a_safety_trip_leaves_every_drive_disabled(tmp_path, capsys, twins):
    rigs, _ = twins
    code, record, err = run(tmp_path, capsys, "--set", "axes.pitch.limits_deg=[-0.05, 0.05]")
    assert code == 3 and "outside its limits" in record["faults"][0]["message"]
    assert_safe(rigs[-1])
    assert "motors stopped: roll, pitch, azimuth" in err


@pytest.mark.parametrize("mode", ["voltage", "cst"])
def test_a_drive_dropping_out_without_emcy_stops_the_run_naming_drive_and_state(tmp_path, capsys, twins, mode):
    rigs, _ = twins
    code, record, err = run(tmp_path, capsys, "--set", f"devices.amplifiers.mode={mode}",
                            "--fault", "amplifier-sto:at_s=0.2,axis=pitch")
    assert code == 3
    fault = record["faults"][0]
    assert fault["kind"] == "DriveStateFault"
    assert fault["message"].startswith("pitch drive (node 2): SWITCH ON DISABLED (statusword 0x0240, 0x6041) "
                                       "without EMCY — STO or enable input lost")
    # the fault acts at SYNC 201; that cycle's TPDO shows it and the cycle is not completed
    assert record["variants"][0]["cycles_recorded"] == 200
    assert_safe(rigs[-1])
    assert "pitch drive (node 2)" in err


@contextlib.contextmanager
def running(can_profile, cycles):
    """(rig, bench): the twins and a started bench that has run `cycles` cycles at ±3 V."""
    plant = Plant(PlantParams.from_profile(can_profile), Still())
    with CanRig(can_profile, plant) as rig, BenchCan(can_profile) as bench:
        bench.start()
        for _ in range(cycles):
            bench.collect(bench.sync(), timeout_s=1.0)
            bench.send_voltages([3.0, -3.0, 3.0])
        yield rig, bench


def test_the_other_drives_apply_zero_in_the_cycle_after_a_drive_drops_out(can_profile):
    with running(can_profile, 5) as (rig, bench):
        rig.inject_fault("pitch", "sto")
        with pytest.raises(DriveStateFault, match=r"pitch drive \(node 2\): SWITCH ON DISABLED"):
            bench.collect(bench.sync(), timeout_s=1.0)
        report = bench.safe_stop()
        bench.sync()                           # one more period: what would the drives apply?
        bench.amplifiers[0].read(0x1000)       # an SDO round trip: the twins have handled that SYNC
        assert [amp.applied_V for amp in rig.amplifiers.values()] == [0.0, 0.0, 0.0]
        assert_safe(rig.amplifiers)
        assert report.summary() == "motors stopped: roll, pitch, azimuth"


def test_a_drive_that_does_not_confirm_is_named_with_its_state(can_profile):
    with running(can_profile, 1) as (rig, bench):
        stuck = rig.amplifiers["azimuth"]
        stuck._controlword = lambda controlword: None   # a drive that ignores every controlword
        report = bench.safe_stop()
        assert stuck.state == cia402.OPERATION_ENABLED
        assert report.summary() == ("motors stopped: roll, pitch; azimuth did NOT confirm "
                                    "(statusword 0x0237 OPERATION ENABLED)")
        del stuck._controlword
        bench.amplifiers[2].disable()          # the test leaves no drive enabled


def test_a_drive_missing_mid_cycle_zeroes_the_others_before_the_wait_ends(can_profile):
    """External lockstep waits long for a cycle's frames; a drive whose TPDO is missing for
    `zero_after_s` of that wait gets the others' demand zeroed at once, not held until it ends."""
    if can_profile["devices"]["can"]["actuators"]["interface"] == "arssp_rig":
        pytest.skip("the rig bus has every frame in when SYNC's send returns: nothing is waited for")
    with running(can_profile, 3) as (rig, bench):
        rig.inject_fault("pitch", "mute")
        sample = bench.collect(bench.sync(), timeout_s=0.5, zero_after_s=0.05)
        assert "amplifier:pitch" in sample.missing
        bench.amplifiers[0].read(0x1000)       # an SDO round trip: the twins have handled the zeroed RPDOs
        assert [rig.amplifiers[a].target_mV for a in ("roll", "azimuth")] == [0, 0]


def _until_tripped(bench, cycles):
    for _ in range(cycles):
        bench.collect(bench.sync(), timeout_s=1.0)
        bench.send_voltages([0.0, 0.0, 0.0])


# these count cycles exactly: on the rig bus only, where the drives keep time in SYNCs
ON_THE_RIG = pytest.mark.parametrize("can_interface", ["arssp_rig"])


@pytest.fixture
def rig_profile(can_profile):
    return can_profile


@ON_THE_RIG
def test_a_drive_heartbeat_missing_beyond_its_consumer_time_trips(rig_profile):
    with running(rig_profile, 150) as (rig, bench):   # pitch's heartbeat came at cycle 100
        rig.amplifiers["pitch"].node.nmt.stop_heartbeat()
        with pytest.raises(DriveStateFault, match=r"pitch drive \(node 2\): no heartbeat \(0x702\) for 201 cycles"):
            _until_tripped(bench, 400)
        assert bench.cycle == 301  # 2 × heartbeat_ms (200 cycles) after the last one, plus one


@ON_THE_RIG
def test_a_drive_leaving_nmt_operational_trips_at_its_next_heartbeat(rig_profile):
    rig_profile["devices"]["amplifiers"]["rpdo_timeout_ms"] = 1000   # not its RPDO timeout first
    with running(rig_profile, 50) as (rig, bench):
        bench.amplifiers[1].nmt(0x80)                   # pitch to PRE-OPERATIONAL: its TPDOs stop
        with pytest.raises(DriveStateFault, match=r"pitch drive \(node 2\): NMT PRE-OPERATIONAL "
                                                  r"\(heartbeat 0x702 \[0x7F\]\)"):
            _until_tripped(bench, 200)
        assert bench.cycle == 100


@ON_THE_RIG
def test_a_warning_bit_in_the_statusword_trips(rig_profile, monkeypatch):
    with running(rig_profile, 5) as (rig, bench):
        warned = rig.amplifiers["azimuth"]
        shown = type(warned).statusword
        monkeypatch.setattr(type(warned), "statusword",
                            property(lambda amp: shown.fget(amp) | (0x80 if amp is warned else 0)))
        with pytest.raises(DriveStateFault, match=r"azimuth drive \(node 3\): warning bit 7 set in OPERATION "
                                                  r"ENABLED \(statusword 0x02B7, 0x6041\)"):
            _until_tripped(bench, 1)


class _Drive:
    """Just enough of an AmplifierDriver for SafeState: it records what it was told."""

    mode, SDO_TIMEOUT_S = cia402.MODE_VOLTAGE, 0.5

    def __init__(self, node_id, interrupt_on_nmt=False):
        self.node_id, self.axis, self.told = node_id, AXES[node_id - 1], []
        self.interrupt_on_nmt = interrupt_on_nmt

    def zero_pending_rpdo(self, controlword):
        self.told.append("zero rpdo")

    def write(self, index, value, subindex=None):
        self.told.append(f"0x{index:04X}={value}")

    def state(self):
        return cia402.SWITCH_ON_DISABLED

    def nmt(self, command):
        self.told.append("nmt")
        if self.interrupt_on_nmt:
            raise KeyboardInterrupt

    def statusword(self):
        return 0x0250


def test_a_drive_touched_again_after_a_stop_is_stopped_again():
    safe, drive = SafeState(), _Drive(1)
    safe.touch(drive)
    safe.stop()
    drive.told.clear()
    safe.touch(drive)          # a second start-up on the same drivers
    assert safe.pending
    safe.stop()
    assert "nmt" in drive.told and "zero rpdo" in drive.told


def test_a_second_ctrl_c_during_the_stop_still_stops_every_drive():
    safe = SafeState()
    drives = [_Drive(1, interrupt_on_nmt=True), _Drive(2), _Drive(3)]
    for d in drives:
        safe.touch(d)
    with pytest.raises(KeyboardInterrupt):
        safe.stop()
    assert all(d.told.count("nmt") == 1 and "zero rpdo" in d.told for d in drives)
    assert safe.report is not None and safe.report.summary() == "motors stopped: roll, pitch, azimuth"


def test_only_wall_clocked_devices_get_the_others_zeroed_while_external_lockstep_waits():
    """SYNC-clocked devices do not move while the bench waits: zeroing there would let the wall
    clock decide a lockstep run's data."""
    from arssp_hil.runtime.backend import CanIO

    assert CanIO(None, 10.0, strict=True, zero_others=True)._zero_after_s == CanIO.ZERO_AFTER_S
    assert CanIO(None, 10.0, strict=True, zero_others=False)._zero_after_s is None
    assert CanIO(None, None, strict=False, zero_others=True)._zero_after_s is None
