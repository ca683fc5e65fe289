"""The independent CiA 402 drive against CiA 301/402: NMT, SDO, PDO mapping rules, the state
machine, SYNC-driven PDOs, the heartbeat consumer, the quirks; and as a separate process over
udp_multicast with its state file."""

import struct

import can
import pytest

from peers import cia402_drive as cia
from peers.process import DrivePeer, sdo

N = 5


class Rig:
    """One drive stepped on a fake clock; `frames` collects what it sends."""

    def __init__(self, **quirks):
        self.now = 0.0
        self.frames: list[can.Message] = []
        self.drive = cia.Drive(N, self.frames.append, cia.Quirks(**quirks), self.now)

    def feed(self, cob: int, data: bytes) -> None:
        self.drive.receive(can.Message(arbitration_id=cob, data=data, is_extended_id=False), self.now)

    def advance(self, seconds: float, step_s: float = 0.001, sync: bool = False) -> None:
        end = self.now + seconds
        while self.now < end - 1e-12:
            self.now += step_s
            if sync:
                self.feed(0x80, b"")
            self.drive.tick(self.now)

    def sdo(self, index: int, sub: int, value: int | None = None, fmt: str = "<I") -> int:
        """An expedited SDO: returns the value read, 0 for a confirmed write, or raises the abort."""
        self.frames.clear()
        if value is None:
            self.feed(0x600 + N, bytes([0x40]) + struct.pack("<HB", index, sub) + bytes(4))
        else:
            raw = struct.pack(fmt, value)
            cmd = 0x23 | (4 - len(raw)) << 2
            self.feed(0x600 + N, bytes([cmd]) + struct.pack("<HB", index, sub) + raw.ljust(4, b"\0"))
        (reply,) = [f for f in self.frames if f.arbitration_id == 0x580 + N]
        data = bytes(reply.data)
        if data[0] == 0x80:
            raise cia.SdoAbort(struct.unpack_from("<I", data, 4)[0])
        if value is None:
            size = 4 - (data[0] >> 2 & 3)
            return int.from_bytes(data[4:4 + size], "little")
        assert data[0] == 0x60
        return 0

    def cw(self, controlword: int) -> str:
        self.sdo(0x6040, 0, controlword, "<H")
        return cia.state_of(self.sdo(0x6041, 0))

    def sent(self, cob: int) -> list[bytes]:
        return [bytes(f.data) for f in self.frames if f.arbitration_id == cob]

    def enable(self, mode: int = cia.MODE_CST) -> None:
        self.sdo(0x6060, 0, mode, "<b")
        for controlword in (0x06, 0x07, 0x0F):
            self.cw(controlword)


def abort_of(call) -> int:
    with pytest.raises(cia.SdoAbort) as info:
        call()
    return info.value.code


# --- NMT, SDO, identity ---------------------------------------------------------------------
def test_boot_up_then_pre_operational_and_device_type():
    rig = Rig()
    assert rig.sent(0x700 + N) == [b"\x00"]
    assert rig.drive.nmt == cia.NMT_PRE_OPERATIONAL
    assert rig.sdo(0x1000, 0) == 0x00020192
    assert rig.sdo(0x1018, 0) == 4
    assert abort_of(lambda: rig.sdo(0x2001, 0)) == cia.ABORT_NO_OBJECT
    assert abort_of(lambda: rig.sdo(0x1018, 9)) == cia.ABORT_NO_SUBINDEX
    assert abort_of(lambda: rig.sdo(0x6041, 0, 6, "<H")) == cia.ABORT_READ_ONLY
    assert abort_of(lambda: rig.sdo(0x6040, 0, 6, "<I")) == cia.ABORT_LENGTH


def test_nmt_states_and_sdo_silence_when_stopped():
    rig = Rig()
    rig.feed(0x000, bytes([cia.NMT_START, N]))
    assert rig.drive.nmt == cia.NMT_OPERATIONAL
    rig.feed(0x000, bytes([cia.NMT_STOP, 0]))              # broadcast
    assert rig.drive.nmt == cia.NMT_STOPPED
    rig.frames.clear()
    rig.feed(0x600 + N, bytes([0x40, 0x00, 0x10, 0, 0, 0, 0, 0]))
    assert rig.sent(0x580 + N) == []
    rig.feed(0x000, bytes([cia.NMT_ENTER_PRE_OP, N + 1]))  # another node
    assert rig.drive.nmt == cia.NMT_STOPPED
    rig.feed(0x000, bytes([cia.NMT_ENTER_PRE_OP, N]))
    assert rig.drive.nmt == cia.NMT_PRE_OPERATIONAL


def test_reset_communication_restores_communication_objects_only():
    rig = Rig()
    rig.sdo(0x1017, 0, 100, "<H")
    rig.sdo(0x6072, 0, 300, "<H")
    rig.frames.clear()
    rig.feed(0x000, bytes([cia.NMT_RESET_COMM, N]))
    assert rig.sent(0x700 + N) == [b"\x00"]
    assert rig.sdo(0x1017, 0) == 0
    assert rig.sdo(0x6072, 0) == 300
    rig.feed(0x000, bytes([cia.NMT_RESET_NODE, N]))
    assert rig.sdo(0x6072, 0) == 1000


def test_heartbeat_producer_on_the_clock_with_nmt_state():
    rig = Rig()
    rig.sdo(0x1017, 0, 10, "<H")
    rig.frames.clear()
    rig.advance(0.0505)
    assert rig.sent(0x700 + N) == [b"\x7f"] * 5
    rig.feed(0x000, bytes([cia.NMT_STOP, N]))
    rig.frames.clear()
    rig.advance(0.0105)
    assert rig.sent(0x700 + N) == [b"\x04"]


# --- CiA 402 state machine ------------------------------------------------------------------
def test_state_machine_transitions():
    rig = Rig()
    sod, ready, on, enabled = (cia.SWITCH_ON_DISABLED, cia.READY, cia.SWITCHED_ON,
                               cia.OPERATION_ENABLED)
    assert cia.state_of(rig.sdo(0x6041, 0)) == sod
    assert rig.cw(0x07) == sod                  # switch on is not a transition from here
    assert rig.cw(0x06) == ready                # 2
    assert rig.cw(0x00) == sod                  # 7 disable voltage
    assert rig.cw(0x06) == ready
    assert rig.cw(0x02) == sod                  # 7 quick stop
    assert [rig.cw(c) for c in (0x06, 0x07)] == [ready, on]   # 2, 3
    assert rig.cw(0x06) == ready                # 6
    assert rig.cw(0x0F) == enabled              # 3 + 4
    assert rig.cw(0x07) == on                   # 5
    assert rig.cw(0x00) == sod                  # 10
    assert [rig.cw(c) for c in (0x06, 0x0F, 0x06)] == [ready, enabled, ready]  # 8
    assert [rig.cw(c) for c in (0x0F, 0x00)] == [enabled, sod]                # 9
    statusword = rig.sdo(0x6041, 0)
    assert statusword & 0x0200                  # remote


def test_quick_stop_option_2_ends_in_switch_on_disabled_and_6_stays():
    rig = Rig()
    rig.enable()
    rig.feed(0x000, bytes([cia.NMT_START, N]))
    rig.drive.motor.velocity_rad_s = 5.0
    assert rig.cw(0x02) == cia.QUICK_STOP       # 11
    assert rig.cw(0x02) == cia.QUICK_STOP
    rig.advance(1.0, sync=True)
    assert rig.drive.state == cia.SWITCH_ON_DISABLED   # 12, automatic at standstill
    assert rig.drive.motor.velocity_rad_s == 0.0
    rig.sdo(0x605A, 0, 6, "<h")
    rig.enable()
    assert rig.cw(0x02) == cia.QUICK_STOP
    rig.advance(0.2, sync=True)
    assert rig.drive.state == cia.QUICK_STOP
    assert rig.cw(0x0F) == cia.OPERATION_ENABLED       # 16
    assert rig.cw(0x02) == cia.QUICK_STOP
    assert rig.cw(0x00) == cia.SWITCH_ON_DISABLED      # 12 by disable voltage


def test_fault_reaction_then_fault_then_reset_on_rising_edge():
    rig = Rig()
    rig.enable()
    rig.drive.fault(cia.EMCY_OVERCURRENT, cia.ERR_CURRENT, rig.now)
    assert rig.drive.state == cia.FAULT_REACTION
    assert rig.sent(0x80 + N)[0][:3] == struct.pack("<HB", 0x2310, 0x03)
    rig.advance(0.01)
    assert rig.drive.state == cia.FAULT
    assert rig.cw(0x0F) == cia.FAULT            # no command leaves FAULT but the reset
    assert rig.sdo(0x603F, 0) == 0x2310
    rig.sdo(0x6040, 0, 0x80, "<H")
    assert rig.sent(0x80 + N) == [bytes(8)]          # error reset EMCY
    assert rig.drive.state == cia.SWITCH_ON_DISABLED  # 15
    assert rig.sdo(0x1001, 0) == 0


# --- PDO mapping (CiA 301) ------------------------------------------------------------------
def map_rpdo1(rig, entries, cob=0x200 + N):
    rig.sdo(0x1400, 1, cob | cia.COB_INVALID)
    rig.sdo(0x1600, 0, 0, "<B")
    for sub, entry in enumerate(entries, 1):
        rig.sdo(0x1600, sub, entry)
    rig.sdo(0x1600, 0, len(entries), "<B")
    rig.sdo(0x1400, 2, 1, "<B")
    rig.sdo(0x1400, 1, cob)


def test_pdo_mapping_rules():
    rig = Rig()
    assert abort_of(lambda: rig.sdo(0x1600, 0, 0, "<B")) == cia.ABORT_DEVICE_STATE  # PDO valid
    assert abort_of(lambda: rig.sdo(0x1400, 1, 0x300 + N)) == cia.ABORT_VALUE        # COB-ID, valid
    rig.sdo(0x1400, 1, 0x200 + N | cia.COB_INVALID)
    assert abort_of(lambda: rig.sdo(0x1600, 1, 0x60710010)) == cia.ABORT_DEVICE_STATE  # sub 0 ≠ 0
    rig.sdo(0x1600, 0, 0, "<B")
    assert abort_of(lambda: rig.sdo(0x1600, 2, 0x20000020)) == cia.ABORT_NO_OBJECT
    assert abort_of(lambda: rig.sdo(0x1600, 2, 0x60410010)) == cia.ABORT_NOT_MAPPABLE  # ro in RPDO
    assert abort_of(lambda: rig.sdo(0x1600, 2, 0x60710020)) == cia.ABORT_NOT_MAPPABLE  # length
    for sub in range(1, 4):
        rig.sdo(0x1600, sub, 0x607A0020)
    assert abort_of(lambda: rig.sdo(0x1600, 0, 3, "<B")) == cia.ABORT_PDO_TOO_LONG      # 96 bits
    assert abort_of(lambda: rig.sdo(0x1400, 2, 252, "<B")) == cia.ABORT_VALUE
    map_rpdo1(rig, [0x60400010, 0x60710010])
    assert [rig.sdo(0x1600, s) for s in (0, 1, 2)] == [2, 0x60400010, 0x60710010]
    assert rig.sdo(0x1400, 1) == 0x200 + N


def test_tpdo_mapping_rules_and_forced_no_rtr_bit():
    rig = Rig()
    rig.sdo(0x1800, 1, 0x180 + N | cia.COB_INVALID)
    rig.sdo(0x1A00, 0, 0, "<B")
    assert abort_of(lambda: rig.sdo(0x1A00, 1, 0x60730010)) == cia.ABORT_NOT_MAPPABLE
    rig.sdo(0x1A00, 1, 0x60410010)
    rig.sdo(0x1A00, 2, 0x60770010)
    rig.sdo(0x1A00, 0, 2, "<B")
    rig.sdo(0x1800, 1, 0x180 + N)
    assert rig.sdo(0x1800, 1) == 0x180 + N
    quirky = Rig(tpdo_no_rtr=True)
    assert quirky.sdo(0x1800, 1) == 0x180 + N | cia.COB_NO_RTR
    quirky.sdo(0x1800, 1, 0x180 + N | cia.COB_INVALID)
    quirky.sdo(0x1800, 1, 0x180 + N)
    assert quirky.sdo(0x1800, 1) == 0x180 + N | cia.COB_NO_RTR


def test_heartbeat_consumer_entries_for_one_node_once():
    rig = Rig()
    rig.sdo(0x1016, 1, 0x7F << 16 | 100)
    assert abort_of(lambda: rig.sdo(0x1016, 2, 0x7F << 16 | 50)) == cia.ABORT_INCOMPATIBLE
    rig.sdo(0x1016, 2, 0x10 << 16 | 50)


# --- SYNC-driven PDOs ---------------------------------------------------------------------
def cst_drive(**quirks) -> Rig:
    rig = Rig(**quirks)
    map_rpdo1(rig, [0x60400010, 0x60710010])
    rig.sdo(0x1800, 1, 0x180 + N | cia.COB_INVALID)
    rig.sdo(0x1A00, 0, 0, "<B")
    rig.sdo(0x1A00, 1, 0x60410010)
    rig.sdo(0x1A00, 2, 0x60770010)
    rig.sdo(0x1A00, 0, 2, "<B")
    rig.sdo(0x1800, 2, 1, "<B")
    rig.sdo(0x1800, 1, 0x180 + N)
    rig.sdo(0x1006, 0, 1000)
    rig.sdo(0x6060, 0, cia.MODE_CST, "<b")
    rig.feed(0x000, bytes([cia.NMT_START, N]))
    return rig


def test_rpdo_applied_on_the_next_sync_and_tpdo_on_every_sync():
    rig = cst_drive()
    rig.frames.clear()
    rig.feed(0x200 + N, struct.pack("<Hh", 0x06, 0))
    assert rig.drive.state == cia.SWITCH_ON_DISABLED       # not before the SYNC
    rig.feed(0x80, b"")
    assert rig.drive.state == cia.READY
    assert rig.sent(0x180 + N) == [struct.pack("<Hh", 0x0240, 0)]   # sampled before applying
    for controlword in (0x07, 0x0F):
        rig.feed(0x200 + N, struct.pack("<Hh", controlword, 0))
        rig.feed(0x80, b"")
    assert rig.drive.state == cia.OPERATION_ENABLED
    rig.feed(0x200 + N, struct.pack("<Hh", 0x0F, 400))
    rig.frames.clear()
    for _ in range(100):
        rig.feed(0x80, b"")
    assert len(rig.sent(0x180 + N)) == 100
    assert struct.unpack("<Hh", rig.sent(0x180 + N)[-1]) == (0x0237, 400)
    assert rig.drive.motor.velocity_rad_s > 0 and rig.drive.motor.position_rad > 0
    rig.sdo(0x6072, 0, 100, "<H")                           # max torque caps the output
    rig.feed(0x80, b"")
    rig.feed(0x80, b"")
    assert struct.unpack("<Hh", rig.sent(0x180 + N)[-1])[1] == 100


def test_event_driven_tpdo_on_change_with_inhibit_time():
    rig = Rig()                                    # TPDO1: statusword, transmission type 255
    rig.sdo(0x1800, 1, 0x180 + N | cia.COB_INVALID)
    rig.sdo(0x1800, 3, 100, "<H")                  # 10 ms inhibit time
    rig.sdo(0x1800, 1, 0x180 + N)
    rig.feed(0x000, bytes([cia.NMT_START, N]))
    rig.frames.clear()
    rig.advance(0.005)
    assert rig.sent(0x180 + N) == [struct.pack("<H", 0x0240)]      # the first, then no change
    rig.sdo(0x6040, 0, 0x06, "<H")
    rig.sdo(0x6040, 0, 0x07, "<H")
    rig.frames.clear()
    rig.advance(0.004)                                             # to 9 ms: 1 ms + 10 ms not yet
    assert rig.sent(0x180 + N) == []                               # inhibited
    rig.advance(0.002)
    assert rig.sent(0x180 + N) == [struct.pack("<H", 0x0233)]      # the latest state only


def test_short_rpdo_is_refused_with_emcy():
    rig = cst_drive()
    rig.frames.clear()
    rig.feed(0x200 + N, struct.pack("<H", 0x06))
    rig.feed(0x80, b"")
    assert rig.drive.state == cia.SWITCH_ON_DISABLED
    assert rig.sent(0x80 + N)[0][:2] == struct.pack("<H", cia.EMCY_PDO_LENGTH)


# --- heartbeat consumer --------------------------------------------------------------------
def test_heartbeat_consumer_timeout_faults_per_0x6007():
    rig = cst_drive()
    rig.sdo(0x1016, 1, 0x7F << 16 | 20)
    rig.enable()
    rig.advance(0.1)                       # not monitored before the first heartbeat
    assert rig.drive.state == cia.OPERATION_ENABLED
    for _ in range(10):
        rig.feed(0x77F, b"\x05")
        rig.advance(0.01)
    assert rig.drive.state == cia.OPERATION_ENABLED
    rig.frames.clear()
    rig.advance(0.05)
    assert rig.sent(0x80 + N)[0][:3] == struct.pack("<HB", cia.EMCY_HEARTBEAT, 0x11)
    assert rig.drive.state == cia.FAULT
    assert rig.drive.nmt == cia.NMT_PRE_OPERATIONAL      # 0x1029:1 = 0
    assert rig.drive.consumer_timeouts == 1


@pytest.mark.parametrize("option, state", [(2, cia.SWITCH_ON_DISABLED), (3, cia.QUICK_STOP),
                                           (0, cia.OPERATION_ENABLED)])
def test_heartbeat_loss_reaction_options(option, state):
    rig = cst_drive()
    rig.sdo(0x6007, 0, option, "<h")
    rig.sdo(0x1016, 1, 0x7F << 16 | 20)
    rig.enable()
    rig.drive.motor.velocity_rad_s = 50.0
    rig.feed(0x77F, b"\x05")
    rig.advance(0.03)
    assert rig.drive.state == state


# --- quirks --------------------------------------------------------------------------------
def test_slow_enable_and_mode_display_lag():
    rig = Rig(slow_enable_s=0.8, mode_lag_s=0.02)
    rig.sdo(0x6060, 0, cia.MODE_CST, "<b")
    assert rig.sdo(0x6061, 0) == 0
    rig.advance(0.03)
    assert rig.sdo(0x6061, 0) == cia.MODE_CST
    for controlword in (0x06, 0x07, 0x0F):
        rig.cw(controlword)
    assert rig.drive.state == cia.SWITCHED_ON
    rig.advance(0.5)
    assert rig.cw(0x0F) == cia.SWITCHED_ON
    rig.advance(0.35)
    assert rig.drive.state == cia.OPERATION_ENABLED


def test_sto_drops_to_switch_on_disabled_without_emcy():
    rig = Rig(sto_after_s=0.1)
    rig.enable()
    rig.frames.clear()
    rig.advance(0.2)
    assert rig.drive.state == cia.SWITCH_ON_DISABLED
    assert rig.sent(0x80 + N) == []
    assert rig.cw(0x06) == cia.SWITCH_ON_DISABLED   # no way back while STO is active


def test_emcy_fault_quirk():
    rig = Rig(emcy_after_s=0.1)
    rig.enable()
    rig.advance(0.2)
    assert rig.drive.state == cia.FAULT
    assert rig.drive.emcy_sent == [cia.EMCY_OVERCURRENT]


def test_power_loss_goes_silent_and_dead_heartbeat_sends_none():
    rig = Rig(power_loss_after_s=0.05)
    rig.sdo(0x1017, 0, 10, "<H")
    rig.enable()
    rig.advance(0.1)
    rig.frames.clear()
    rig.feed(0x600 + N, bytes([0x40, 0x00, 0x10, 0, 0, 0, 0, 0]))
    rig.advance(0.1)
    assert rig.frames == [] and not rig.drive.powered
    dead = Rig(dead_heartbeat=True)
    dead.sdo(0x1017, 0, 10, "<H")
    dead.frames.clear()
    dead.advance(0.1)
    assert dead.sent(0x700 + N) == []


def test_cli_quirk_parsing():
    q = cia.Quirks()
    q.set("slow-enable=0.8")
    q.set("tpdo-no-rtr")
    assert (q.slow_enable_s, q.tpdo_no_rtr) == (0.8, True)
    with pytest.raises(ValueError, match="unknown quirk"):
        q.set("warp-drive")


# --- a separate process over udp_multicast -------------------------------------------------
def test_separate_process_over_udp_multicast(tmp_path):
    with DrivePeer(tmp_path, nodes=(1, 2), quirks=("2:tpdo-no-rtr",)) as peer, \
            can.Bus(interface="udp_multicast", channel=peer.group, port=peer.port) as bus:
        assert sdo(bus, 2, 0x1800, 1)[4:8] == struct.pack("<I", 0x40000182)
        assert sdo(bus, 1, 0x6040, 0, struct.pack("<H", 0x06))[0] == 0x60
        bus.send(can.Message(arbitration_id=0, is_extended_id=False, data=[cia.NMT_START, 1]))
        peer.wait_for(lambda s: s["drives"]["1"]["nmt"] == "OPERATIONAL", "NMT start")
        end = peer.stop()
    assert end["running"] is False
    assert end["drives"]["1"]["state"] == cia.READY
    assert end["drives"]["2"]["state"] == cia.SWITCH_ON_DISABLED
    assert end["drives"]["2"]["nmt"] == "PRE-OPERATIONAL"


def test_cli_refuses_a_quirk_for_a_node_not_served():
    assert cia.main(["--channel", "239.1.1.1", "--node", "1", "--quirk", "3:dead-heartbeat"]) == 2
