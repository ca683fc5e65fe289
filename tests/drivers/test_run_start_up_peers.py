"""A run's start-up against the independent CiA 402 drives (tests/peers/cia402_drive.py) in another
process over udp_multicast, checked on the drives' own state file: the dry run refuses drives that
lack objects the run needs, naming every one of every drive, before anything is written or enabled;
the optional objects a drive may lack are skipped with a note in the record (without 0x1019 the
actuators' SYNC carries no counter); a Ctrl-C during a slow enable stops the start-up at once."""

import signal
import subprocess

import pytest

from arssp_hil import AXES
from arssp_hil.errors import DeviceError
from peer_run import run_args, run_on
from peers.process import DrivePeer
from test_drive_object_map import run_and_read, standard_profile, wall_clock_bench

NODES = (1, 2, 3)
EMCY_SYNC_LENGTH = 0x8240


@pytest.mark.slow  # a run's start-up in its own process
def test_a_run_refuses_every_missing_object_of_every_drive_in_one_message_and_enables_none(tmp_path):
    quirks = ("1:no-object=0x608F", "2:no-object=0x6072", "2:no-object=0x6076", "3:no-object=0x60B1")
    with DrivePeer(tmp_path, nodes=NODES, quirks=quirks) as peer:
        code, stderr, record = run_on(peer, tmp_path)
        end = peer.stop()
    assert code == 3, stderr
    (message,) = [line for line in stderr.splitlines() if line.startswith("arssp-hil: stopped:")]
    assert "5 objects missing or wrong; nothing was enabled" in message
    for where in ("node 1 (roll) 0x608F:1", "node 1 (roll) 0x608F:2", "node 2 (pitch) 0x6072:0",
                  "node 2 (pitch) 0x6076:0", "node 3 (azimuth) 0x60B1:0"):
        assert where in message
    assert record["exit_code"] == 3
    for node, drive in end["drives"].items():  # nothing written, nothing enabled
        assert drive["state"] == "SWITCH ON DISABLED" and drive["nmt"] == "PRE-OPERATIONAL", node
        assert drive["heartbeat_consumers"] == [0, 0, 0, 0] and drive["mode_display"] == 0, node
        assert drive["sync_lengths"] == [], node


def test_optional_objects_a_drive_lacks_are_skipped_and_sync_goes_without_its_counter(tmp_path):
    quirks = ("1:no-object=0x6073", "2:no-object=0x1019", "3:no-object=0x605A")
    with DrivePeer(tmp_path, nodes=NODES, quirks=quirks) as peer:
        running, tpdos, bench = run_and_read(peer, standard_profile(peer))
        end = peer.stop()
    assert all(tpdos.values()), tpdos
    drives = running["drives"]
    for node, drive in drives.items():
        assert drive["sync_lengths"] == [0] and EMCY_SYNC_LENGTH not in drive["emcy_sent"], node
    assert [drives[str(n)]["sync_counter_overflow"] for n in NODES] == [0, None, 0]
    assert drives["1"]["max_current_permille"] is None and drives["2"]["max_current_permille"] == 2400
    assert drives["3"]["quick_stop_option"] is None and drives["1"]["quick_stop_option"] == 2
    notes = "\n".join(bench.notes)
    for expected in ("amplifier node 1 (roll): 0x6073 (Max current, optional) absent",
                     "amplifier node 2 (pitch): 0x1019 (Synchronous counter overflow value, optional) absent",
                     "amplifier node 3 (azimuth): 0x605A (Quick stop option code, optional) absent",
                     "SYNC on the actuators channel without a counter (DLC 0): pitch lacks 0x1019"):
        assert expected in notes
    for node, drive in end["drives"].items():
        assert drive["state"] == "SWITCH ON DISABLED" and drive["nmt"] == "PRE-OPERATIONAL", node


def test_a_drive_set_with_a_counter_sees_it_on_every_sync(tmp_path):
    """Every drive with 0x1019: the bench's SYNC carries its counter (overflow 240) and no drive
    reports an unexpected SYNC length."""
    with DrivePeer(tmp_path, nodes=NODES) as peer:
        running, _, bench = run_and_read(peer, standard_profile(peer))
        peer.stop()
    for node, drive in running["drives"].items():
        assert drive["sync_lengths"] == [1] and drive["sync_counter_overflow"] == 240, node
        assert EMCY_SYNC_LENGTH not in drive["emcy_sent"], node
    assert bench.notes == []


def test_a_current_limit_beyond_0x6073_is_clamped_with_a_note(tmp_path):
    with DrivePeer(tmp_path, nodes=NODES) as peer:
        data = standard_profile(peer, "devices.amplifiers.current_limit_A=400")  # the peer: 5 A rated
        running, _, bench = run_and_read(peer, data)
        peer.stop()
    for node, drive in running["drives"].items():
        assert drive["max_current_permille"] == 0xFFFF, node
    clamped = [n for n in bench.notes if "clamped to 65535 ‰ (327.7 A)" in n]
    assert [n.split(":")[0] for n in clamped] == [f"amplifier node {n} ({a})" for n, a in zip(NODES, AXES)]
    assert "current_limit_A 400 A is 80000 ‰ of the drive's rated current 0x6075 (5000 mA)" in clamped[0]


def test_a_drive_without_0x1019_on_a_channel_shared_with_the_boards_is_refused(tmp_path):
    """The sensor boards need the SYNC counter: one channel for both and a drive without 0x1019 is
    refused at start-up, nothing enabled."""
    with DrivePeer(tmp_path, nodes=NODES, quirks=("3:no-object=0x1019",)) as peer:
        data = standard_profile(peer, "devices.can.sensors.interface=udp_multicast",
                                f"devices.can.sensors.channel={peer.group}",
                                f"devices.can.sensors.bus_kwargs={{port: {peer.port}}}",
                                "devices.can.actuators.bitrate=2000000", "devices.can.sensors.bitrate=2000000")
        bench = wall_clock_bench(data)
        bench.open()
        try:
            with pytest.raises(DeviceError, match=r"node 3 \(azimuth\) 0x1019:0 \(SYNC counter overflow\): "
                                                r"absent, and the sensor boards on its channel need"):
                bench.start()
        finally:
            bench.close()
        end = peer.stop()
    for node, drive in end["drives"].items():
        assert drive["state"] == "SWITCH ON DISABLED" and drive["heartbeat_consumers"] == [0, 0, 0, 0], node


@pytest.mark.slow  # a run's start-up in its own process
def test_sigint_during_a_slow_enable_stops_the_start_up_at_once_with_every_drive_disabled(tmp_path):
    """Pitch takes 5 s to enable (the profile allows 20): Ctrl-C while roll is enabled and pitch is
    enabling ends the start-up there — pitch and azimuth never reach OPERATION ENABLED — and every
    drive ends disabled and pre-operational."""
    with DrivePeer(tmp_path, nodes=NODES, quirks=("2:slow-enable=5.0",)) as peer:
        run = subprocess.Popen(run_args(peer, tmp_path / "run", "devices.amplifiers.enable_timeout_s=20"),
                               cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        try:
            peer.wait_for(lambda s: s is not None and s["drives"]["1"]["state"] == "OPERATION ENABLED"
                          and s["drives"]["2"]["state"] == "SWITCHED ON", "roll enabled, pitch enabling", 120)
            run.send_signal(signal.SIGINT)
            code, stderr = run.wait(timeout=60), run.stderr.read()
        finally:
            if run.poll() is None:
                run.kill()
                run.wait(timeout=10)
        end = peer.stop()
    assert code == 3, stderr
    assert "SIGINT received during the start-up (operator stop)" in stderr
    assert "motors stopped: roll, pitch, azimuth" in stderr
    drives = end["drives"]
    assert [drives[str(n)]["times_enabled"] for n in NODES] == [1, 0, 0]
    for node, drive in drives.items():
        assert drive["state"] == "SWITCH ON DISABLED" and drive["nmt"] == "PRE-OPERATIONAL", node
        assert drive["target_torque_permille"] == 0, node


@pytest.mark.slow  # a run in its own process
def test_a_run_records_the_optional_objects_it_skipped_in_its_notes(tmp_path):
    """The run gets past its start-up (then stops: no board answers on its sensors group), its record's
    notes naming what it skipped; the drives end disabled."""
    with DrivePeer(tmp_path, nodes=NODES, quirks=("2:no-object=0x1019", "3:no-object=0x6073")) as peer:
        code, stderr, record = run_on(peer, tmp_path)
        end = peer.stop()
    assert code == 3 and record is not None, stderr
    notes = "\n".join(record["notes"])
    assert "amplifier node 2 (pitch): 0x1019 (Synchronous counter overflow value, optional) absent" in notes
    assert "amplifier node 3 (azimuth): 0x6073 (Max current, optional) absent" in notes
    assert "SYNC on the actuators channel without a counter (DLC 0): pitch lacks 0x1019" in notes
    for node, drive in end["drives"].items():
        assert drive["times_enabled"] == 1 and drive["sync_lengths"] == [0], node
        assert drive["state"] == "SWITCH ON DISABLED" and drive["nmt"] == "PRE-OPERATIONAL", node
