"""An independent CiA 402 servo drive for tests, written from CiA 301 and CiA 402 (not from the
bench's twins): a standard-only object dictionary, its own SDO server, NMT, EMCY, heartbeat producer
and consumer on the wall clock, PDO communication/mapping objects with the CiA 301 rules, PDOs on
SYNC (its data length checked against 0x1019: EMCY 0x8240 on a mismatch), the CiA 402 state
machine, cyclic synchronous torque (10) and position (8), and a rigid inertia with viscous and
Coulomb friction driven by the torque.

`Drive` is the device, driven by `receive(msg, now_s)` and `tick(now_s)` with frames going out
through a `send` callable, so it runs without a bus or a clock of its own (the unit tests step it).
`serve()` runs drives as a separate process on a python-can bus:

    python -m tests.peers.cia402_drive --interface udp_multicast --channel 239.74.1.1 --port 43200 \
        --node 1 --node 2 --quirk 2:slow-enable=0.8 --state-file STATE.json

With `--boards-channel GROUP --board BOARD_ID=NODE ...` it also serves gyro/encoder boards on the
drives' shafts on a bus of their own (tests/peers/sensor_boards.py).

`--state-file` is rewritten atomically whenever a drive's NMT state, statusword, mode or another
setting changes, every 0.05 s besides (the cyclic targets and actual values), and on exit
(SIGTERM, SIGINT), so a test reads every drive's end state from outside.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import socket
import struct
import sys
import time
from dataclasses import dataclass, field

import can

from .sensor_boards import BoardPeer

# --- CiA 301 ---------------------------------------------------------------------------------
NMT_INITIALISING, NMT_STOPPED, NMT_OPERATIONAL, NMT_PRE_OPERATIONAL = 0x00, 0x04, 0x05, 0x7F
NMT_NAMES = {NMT_INITIALISING: "INITIALISING", NMT_STOPPED: "STOPPED",
             NMT_OPERATIONAL: "OPERATIONAL", NMT_PRE_OPERATIONAL: "PRE-OPERATIONAL"}
NMT_START, NMT_STOP, NMT_ENTER_PRE_OP, NMT_RESET_NODE, NMT_RESET_COMM = 0x01, 0x02, 0x80, 0x81, 0x82

ABORT_COMMAND = 0x05040001
ABORT_WRITE_ONLY = 0x06010001
ABORT_READ_ONLY = 0x06010002
ABORT_NO_OBJECT = 0x06020000
ABORT_NOT_MAPPABLE = 0x06040041
ABORT_PDO_TOO_LONG = 0x06040042
ABORT_INCOMPATIBLE = 0x06040043
ABORT_LENGTH = 0x06070010
ABORT_NO_SUBINDEX = 0x06090011
ABORT_VALUE = 0x06090030
ABORT_DEVICE_STATE = 0x08000022

EMCY_HEARTBEAT = 0x8130     # life guard or heartbeat error
EMCY_PDO_LENGTH = 0x8210    # PDO not processed due to length error
EMCY_PDO_TOO_LONG = 0x8220  # PDO length exceeded
EMCY_RPDO_TIMEOUT = 0x8250
EMCY_SYNC_LENGTH = 0x8240   # unexpected SYNC data length
EMCY_OVERCURRENT = 0x2310
ERR_GENERIC, ERR_CURRENT, ERR_COMMUNICATION = 0x01, 0x02, 0x10

COB_INVALID, COB_NO_RTR, COB_29BIT = 1 << 31, 1 << 30, 1 << 29

# --- CiA 402 ---------------------------------------------------------------------------------
NOT_READY, SWITCH_ON_DISABLED, READY, SWITCHED_ON = ("NOT READY TO SWITCH ON", "SWITCH ON DISABLED",
                                                     "READY TO SWITCH ON", "SWITCHED ON")
OPERATION_ENABLED, QUICK_STOP, FAULT_REACTION, FAULT = ("OPERATION ENABLED", "QUICK STOP ACTIVE",
                                                        "FAULT REACTION ACTIVE", "FAULT")
STATUS_BITS = {NOT_READY: 0x0000, SWITCH_ON_DISABLED: 0x0040, READY: 0x0031, SWITCHED_ON: 0x0033,
               OPERATION_ENABLED: 0x0037, QUICK_STOP: 0x0017, FAULT_REACTION: 0x001F, FAULT: 0x0018}
SW_REMOTE = 1 << 9
MODE_CSP, MODE_CST = 8, 10
COUNTS_PER_REV = 1 << 20    # 0x608F: encoder increments per motor revolution
FAULT_REACTION_S = 0.005
STANDSTILL_RAD_S = 1e-3

TYPES = {"u8": "<B", "i8": "<b", "u16": "<H", "i16": "<h", "u32": "<I", "i32": "<i"}


def state_of(statusword: int) -> str:
    """The CiA 402 state a statusword shows (bits 0-3, 5, 6)."""
    for name, mask, value in ((NOT_READY, 0x4F, 0x00), (SWITCH_ON_DISABLED, 0x4F, 0x40),
                              (READY, 0x6F, 0x21), (SWITCHED_ON, 0x6F, 0x23),
                              (OPERATION_ENABLED, 0x6F, 0x27), (QUICK_STOP, 0x6F, 0x07),
                              (FAULT_REACTION, 0x4F, 0x0F), (FAULT, 0x4F, 0x08)):
        if statusword & mask == value:
            return name
    return "UNKNOWN"


@dataclass
class Entry:
    """One object dictionary entry: data type, access (ro/rw/wo/const), PDO mappable, value."""
    dtype: str
    access: str
    value: int
    mappable: bool = False

    @property
    def bits(self) -> int:
        return struct.calcsize(TYPES[self.dtype]) * 8

    def encode(self) -> bytes:
        return struct.pack(TYPES[self.dtype], self.value)


@dataclass
class Quirks:
    """Switchable deviations a real drive may have; times in seconds, counted from the first entry
    into OPERATION ENABLED where they say `after`."""
    slow_enable_s: float = 0.0        # Enable operation takes this long (statusword stays SWITCHED ON)
    mode_lag_s: float = 0.0           # 0x6061 follows 0x6060 this late
    tpdo_no_rtr: bool = False         # TPDO COB-ID bit 30 forced to 1 (RTR not allowed)
    sto_after_s: float | None = None  # safe torque off: SWITCH ON DISABLED for good, no EMCY
    emcy_after_s: float | None = None  # output overcurrent: EMCY 0x2310, FAULT
    power_loss_after_s: float | None = None  # goes silent: no frame in or out
    dead_heartbeat: bool = False      # never produces a heartbeat (boot-up still sent)
    missing: tuple = ()               # object indices left out of the dictionary (no-object=0x605A)

    FLAGS = {"slow-enable": "slow_enable_s", "mode-lag": "mode_lag_s", "tpdo-no-rtr": "tpdo_no_rtr",
             "sto-after": "sto_after_s", "emcy-after": "emcy_after_s",
             "power-loss-after": "power_loss_after_s", "dead-heartbeat": "dead_heartbeat",
             "no-object": "missing"}

    def set(self, text: str) -> None:
        """Apply one CLI quirk, `name`, `name=seconds` or `no-object=INDEX` (names in `FLAGS`)."""
        name, _, value = text.partition("=")
        if name == "no-object":
            self.missing += (int(value, 0),)
            return
        if name not in self.FLAGS:
            raise ValueError(f"unknown quirk {name!r} (one of {', '.join(self.FLAGS)})")
        attr = self.FLAGS[name]
        setattr(self, attr, True if isinstance(getattr(type(self)(), attr), bool) else float(value))


@dataclass
class Motor:
    """The load: a rigid inertia with viscous and Coulomb friction, driven by the motor torque (at
    rest it stays at rest while the torque is below the Coulomb friction)."""
    inertia_kgm2: float = 0.02
    damping_Nms: float = 0.05
    coulomb_Nm: float = 0.002
    position_rad: float = 0.0
    velocity_rad_s: float = 0.0

    def step(self, torque_Nm: float, dt_s: float) -> None:
        v = self.velocity_rad_s
        if v == 0.0 and abs(torque_Nm) <= self.coulomb_Nm:
            return
        friction = self.coulomb_Nm * math.copysign(1.0, v if v else torque_Nm)
        accel = (torque_Nm - friction - self.damping_Nms * v) / self.inertia_kgm2
        new_v = v + accel * dt_s
        if v and new_v * v < 0 and abs(torque_Nm) <= self.coulomb_Nm:  # friction stops it within the step
            new_v, accel = 0.0, -v / dt_s
        self.position_rad += (v + 0.5 * accel * dt_s) * dt_s
        self.velocity_rad_s = new_v


@dataclass
class Consumer:
    """Heartbeat consumer state of one 0x1016 entry."""
    last_s: float | None = None   # last heartbeat seen; None = not (yet / any more) monitored


@dataclass
class Timers:
    """When the drive's pending timed events fall due (monotonic seconds; None: none pending)."""
    enable_at_s: float | None = None
    mode_at_s: float | None = None
    fault_at_s: float | None = None
    first_enabled_s: float | None = None
    next_heartbeat_s: float | None = None
    rpdo_last_s: dict = field(default_factory=dict)


class Drive:
    """One CiA 402 drive, node `node_id`; frames out through `send(can.Message)`."""

    RPDOS, TPDOS, CONSUMERS = 4, 4, 4

    def __init__(self, node_id: int, send, quirks: Quirks | None = None, now_s: float = 0.0):
        if not 1 <= node_id <= 127:
            raise ValueError(f"node ID {node_id} is not 1..127")
        self.node_id, self._send, self.quirks = node_id, send, quirks or Quirks()
        self.motor = Motor()
        self.powered = True
        self.emcy_sent: list[int] = []
        self.consumer_timeouts = 0
        self.times_enabled = 0  # entries into OPERATION ENABLED since the process started
        self.sto_active = False
        self.changed = True
        self._power_on(now_s)

    # --- object dictionary ------------------------------------------------------------------
    def _default_od(self) -> dict[tuple[int, int], Entry]:
        n, od = self.node_id, {}

        def var(index, dtype, access, value, mappable=False, sub=0):
            od[(index, sub)] = Entry(dtype, access, value, mappable)

        var(0x1000, "u32", "ro", 0x00020192)        # CiA 402, servo drive
        var(0x1001, "u8", "ro", 0, True)
        var(0x1005, "u32", "rw", 0x80)
        var(0x1006, "u32", "rw", 0)
        var(0x1014, "u32", "ro", 0x80 + n)
        var(0x1017, "u16", "rw", 0)
        var(0x1016, "u8", "ro", self.CONSUMERS)
        for sub in range(1, self.CONSUMERS + 1):
            var(0x1016, "u32", "rw", 0, sub=sub)
        for sub, value in enumerate((4, 0x0000ABCD, 0x402, 0x00010000, 0x5EE00000 + n)):
            var(0x1018, "u8" if sub == 0 else "u32", "ro", value, sub=sub)
        var(0x1019, "u8", "rw", 0)
        var(0x1029, "u8", "ro", 1)
        var(0x1029, "u8", "rw", 0, sub=1)           # communication error: to pre-operational
        rpdo_default = {1: [0x60400010]}
        tpdo_default = {1: [0x60410010]}
        for i in range(self.RPDOS):
            cob = (0x200 + 0x100 * i + n) | (0 if i + 1 in rpdo_default else COB_INVALID)
            for sub, (dtype, value) in enumerate((("u8", 5), ("u32", cob), ("u8", 255), ("u16", 0),
                                                  ("u8", 0), ("u16", 0))):
                var(0x1400 + i, dtype, "rw" if sub else "ro", value, sub=sub)
            self._mapping(od, 0x1600 + i, rpdo_default.get(i + 1, []))
        for i in range(self.TPDOS):
            cob = (0x180 + 0x100 * i + n) | (0 if i + 1 in tpdo_default else COB_INVALID)
            if self.quirks.tpdo_no_rtr:
                cob |= COB_NO_RTR
            for sub, (dtype, value) in enumerate((("u8", 6), ("u32", cob), ("u8", 255), ("u16", 0),
                                                  ("u8", 0), ("u16", 0), ("u8", 0))):
                var(0x1800 + i, dtype, "rw" if sub else "ro", value, sub=sub)
            self._mapping(od, 0x1A00 + i, tpdo_default.get(i + 1, []))
        var(0x603F, "u16", "ro", 0, True)
        var(0x6040, "u16", "rw", 0, True)
        var(0x6041, "u16", "ro", 0, True)
        var(0x605A, "i16", "rw", 2)                # quick stop ramp, then SWITCH ON DISABLED
        var(0x6007, "i16", "rw", 1)                # fault signal
        var(0x6060, "i8", "rw", 0, True)
        var(0x6061, "i8", "ro", 0, True)
        var(0x6064, "i32", "ro", 0, True)
        var(0x606C, "i32", "ro", 0, True)
        var(0x6071, "i16", "rw", 0, True)
        var(0x6072, "u16", "rw", 1000, True)
        var(0x6073, "u16", "rw", 1000)
        var(0x6075, "u32", "rw", 5000)             # mA
        var(0x6076, "u32", "rw", 500)              # mN·m
        var(0x6077, "i16", "ro", 0, True)
        var(0x6078, "i16", "ro", 0, True)
        var(0x607A, "i32", "rw", 0, True)
        var(0x608F, "u8", "ro", 2)
        var(0x608F, "u32", "rw", COUNTS_PER_REV, sub=1)
        var(0x608F, "u32", "rw", 1, sub=2)
        var(0x60B1, "i32", "rw", 0, True)
        var(0x6502, "u32", "ro", 1 << 7 | 1 << 9)  # CSP, CST
        return {key: entry for key, entry in od.items() if key[0] not in self.quirks.missing}

    @staticmethod
    def _mapping(od, index, entries) -> None:
        od[(index, 0)] = Entry("u8", "rw", len(entries))
        for sub in range(1, 9):
            od[(index, sub)] = Entry("u32", "rw", entries[sub - 1] if sub <= len(entries) else 0)

    def value(self, index: int, sub: int = 0) -> int:
        return self.od[(index, sub)].value

    # what the drive does where a `no-object` quirk left an optional setting out: its own fixed value
    BUILT_IN = {0x6007: 1, 0x605A: 2, 0x6072: 1000, 0x6073: 1000, 0x6076: 500}

    def _written(self, index: int) -> int | None:
        """Object `index`'s value, None where the drive has no such object."""
        entry = self.od.get((index, 0))
        return None if entry is None else entry.value

    def setting(self, index: int) -> int:
        """The value of setting `index`, the drive's built-in one when its object is left out."""
        entry = self.od.get((index, 0))
        return self.BUILT_IN[index] if entry is None else entry.value

    CYCLIC = (0x6071, 0x6077, 0x6078, 0x607A, 0x60B1)  # objects that change every cycle in a run

    def _set(self, index: int, value: int, sub: int = 0) -> None:
        """Store `value` (nothing where a quirk left the object out); `changed` marks a change of
        state (not of the cyclic objects)."""
        entry = self.od.get((index, sub))
        if entry is not None and entry.value != value:
            entry.value = value
            if index not in self.CYCLIC:
                self.changed = True

    # --- power, NMT -------------------------------------------------------------------------
    def _power_on(self, now_s: float) -> None:
        self.od = self._default_od()
        self.state = NOT_READY
        self.timers = Timers()
        self.consumers = [Consumer() for _ in range(self.CONSUMERS)]
        self._pending_rpdo: dict[int, bytes] = {}
        self._fault_reset_bit = False
        self._sync_count: dict[int, int] = {}
        self._last_tpdo: dict[int, bytes] = {}
        self._tpdo_sent_s: dict[int, float] = {}
        self._last_sync_s: float | None = None
        self.sync_lengths: set[int] = set()
        self._last_step_s = now_s
        self._to(SWITCH_ON_DISABLED)           # transitions 0, 1: initialisation done
        self._boot(now_s)

    def _boot(self, now_s: float) -> None:
        self.nmt = NMT_PRE_OPERATIONAL
        self.changed = True
        self._frame(0x700 + self.node_id, b"\x00")
        self._arm_heartbeat(now_s)

    def _arm_heartbeat(self, now_s: float) -> None:
        period = self.value(0x1017)
        self.timers.next_heartbeat_s = now_s + period / 1000 if period else None

    def _nmt(self, command: int, now_s: float) -> None:
        if command == NMT_START:
            self.nmt = NMT_OPERATIONAL
        elif command == NMT_STOP:
            self.nmt = NMT_STOPPED
            self._abort_connection(now_s)
        elif command == NMT_ENTER_PRE_OP:
            self.nmt = NMT_PRE_OPERATIONAL
        elif command == NMT_RESET_NODE:
            self._power_on(now_s)
            return
        elif command == NMT_RESET_COMM:
            self._abort_connection(now_s)
            fresh = self._default_od()
            for key, entry in fresh.items():
                if 0x1000 <= key[0] <= 0x1FFF:
                    self.od[key] = entry
            self.consumers = [Consumer() for _ in range(self.CONSUMERS)]
            self._pending_rpdo.clear()
            self.timers.rpdo_last_s.clear()
            self._boot(now_s)
            return
        else:
            return
        self.changed = True

    # --- frames -----------------------------------------------------------------------------
    def _frame(self, cob_id: int, data: bytes) -> None:
        if self.powered:
            self._send(can.Message(arbitration_id=cob_id, data=data, dlc=len(data),
                                   is_extended_id=False))

    def emcy(self, code: int, register_bits: int = 0) -> None:
        """Produce an EMCY (and latch `code` in 0x603F / 0x1001 unless it is the error reset)."""
        register = 0 if code == 0 else self.value(0x1001) | ERR_GENERIC | register_bits
        self._set(0x1001, register)
        if code:
            self._set(0x603F, code)
        self.emcy_sent.append(code)
        if self.nmt in (NMT_PRE_OPERATIONAL, NMT_OPERATIONAL):
            self._frame(self.value(0x1014) & 0x7FF,
                        struct.pack("<HB5x", code, register))

    def receive(self, msg: can.Message, now_s: float) -> None:
        """Handle one frame from the bus."""
        if not self.powered or msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame:
            return
        cob, data, n = msg.arbitration_id, bytes(msg.data), self.node_id
        if cob == 0x000 and len(data) == 2 and data[1] in (0, n):
            self._nmt(data[0], now_s)
        elif cob == self.value(0x1005) & 0x7FF and self.nmt == NMT_OPERATIONAL:
            self._sync(data, now_s)
        elif cob == 0x600 + n and self.nmt in (NMT_PRE_OPERATIONAL, NMT_OPERATIONAL):
            self._sdo(data, now_s)
        elif 0x701 <= cob <= 0x77F and len(data) == 1:
            self._heartbeat_seen(cob - 0x700, now_s)
        elif self.nmt == NMT_OPERATIONAL:
            for i in range(self.RPDOS):
                cob_id = self.value(0x1400 + i, 1)
                if not cob_id & COB_INVALID and cob_id & 0x7FF == cob:
                    self._rpdo(i, data, now_s)

    # --- SDO server (expedited transfers: every object here is at most 4 bytes) --------------
    def _sdo(self, data: bytes, now_s: float) -> None:
        if len(data) != 8:
            return
        ccs = data[0] >> 5
        index, sub = struct.unpack_from("<HB", data, 1)
        if ccs == 4:                                    # abort from the client
            return
        try:
            if ccs == 2:
                raw = self._read(index, sub)
                self._sdo_reply(bytes([0x43 | (4 - len(raw)) << 2]) + data[1:4] + raw.ljust(4, b"\0"))
            elif ccs == 1 and data[0] & 0x02:           # expedited download
                size = 4 - (data[0] >> 2 & 3) if data[0] & 0x01 else None
                self._write(index, sub, data[4:8], size, now_s)
                self._sdo_reply(bytes([0x60]) + data[1:4] + bytes(4))
            else:
                raise SdoAbort(ABORT_COMMAND)
        except SdoAbort as abort:
            self._sdo_reply(bytes([0x80]) + data[1:4] + struct.pack("<I", abort.code))

    def _sdo_reply(self, data: bytes) -> None:
        self._frame(0x580 + self.node_id, data)

    def _entry(self, index: int, sub: int) -> Entry:
        if (index, sub) in self.od:
            return self.od[(index, sub)]
        raise SdoAbort(ABORT_NO_SUBINDEX if (index, 0) in self.od else ABORT_NO_OBJECT)

    def _read(self, index: int, sub: int) -> bytes:
        entry = self._entry(index, sub)
        if entry.access == "wo":
            raise SdoAbort(ABORT_WRITE_ONLY)
        return entry.encode()

    def _write(self, index: int, sub: int, raw: bytes, size: int | None, now_s: float) -> None:
        entry = self._entry(index, sub)
        if entry.access in ("ro", "const"):
            raise SdoAbort(ABORT_READ_ONLY)
        nbytes = entry.bits // 8
        if size is not None and size != nbytes:
            raise SdoAbort(ABORT_LENGTH)
        value = struct.unpack(TYPES[entry.dtype], raw[:nbytes])[0]
        self._check_write(index, sub, value)
        self._store(index, sub, value, now_s)

    def _check_write(self, index: int, sub: int, value: int) -> None:
        """The CiA 301 rules on PDO parameters and heartbeat consumer entries."""
        if 0x1400 <= index < 0x1400 + self.RPDOS or 0x1800 <= index < 0x1800 + self.TPDOS:
            valid = not self.value(index, 1) & COB_INVALID
            if sub == 1:
                if value & COB_29BIT:
                    raise SdoAbort(ABORT_VALUE)
                if valid and not value & COB_INVALID and (value ^ self.value(index, 1)) & 0x1FFFFFFF:
                    raise SdoAbort(ABORT_VALUE)    # another COB-ID while the PDO exists
            elif sub == 2 and not (value <= 240 or value in (254, 255)):
                raise SdoAbort(ABORT_VALUE)
            elif sub == 3 and valid:
                raise SdoAbort(ABORT_VALUE)
        elif 0x1600 <= index < 0x1600 + self.RPDOS or 0x1A00 <= index < 0x1A00 + self.TPDOS:
            receive = index < 0x1A00
            comm = index - 0x200
            if not self.value(comm, 1) & COB_INVALID:
                raise SdoAbort(ABORT_DEVICE_STATE)  # the PDO exists: disable it first
            if sub == 0:
                if value > 8:
                    raise SdoAbort(ABORT_PDO_TOO_LONG)
                bits = 0
                for s in range(1, value + 1):
                    bits += self._mapped_bits(self.value(index, s), receive)
                if bits > 64:
                    raise SdoAbort(ABORT_PDO_TOO_LONG)
            else:
                if self.value(index, 0) != 0:
                    raise SdoAbort(ABORT_DEVICE_STATE)  # sub 0 must be 0 while entries change
                self._mapped_bits(value, receive)
        elif index == 0x1016 and sub >= 1:
            node = value >> 16 & 0xFF
            for s in range(1, self.CONSUMERS + 1):
                other = self.value(0x1016, s)
                if s != sub and node and other >> 16 & 0xFF == node and other & 0xFFFF:
                    raise SdoAbort(ABORT_INCOMPATIBLE)
        elif index == 0x6060 and value not in (0, MODE_CSP, MODE_CST):
            raise SdoAbort(ABORT_VALUE)

    def _mapped_bits(self, entry: int, receive: bool) -> int:
        """The length of a mapping entry, aborting if the object cannot be mapped this way."""
        index, sub, bits = entry >> 16, entry >> 8 & 0xFF, entry & 0xFF
        if receive and 0x0002 <= index <= 0x0007 and sub == 0:      # dummy entries
            if bits != {2: 8, 3: 16, 4: 32, 5: 8, 6: 16, 7: 32}[index]:
                raise SdoAbort(ABORT_NOT_MAPPABLE)
            return bits
        if (index, sub) not in self.od:
            raise SdoAbort(ABORT_NO_OBJECT)
        target = self.od[(index, sub)]
        direction_ok = target.access in (("rw", "wo") if receive else ("rw", "ro", "const"))
        if not target.mappable or not direction_ok or target.bits != bits:
            raise SdoAbort(ABORT_NOT_MAPPABLE)
        return bits

    def _store(self, index: int, sub: int, value: int, now_s: float) -> None:
        if 0x1800 <= index < 0x1800 + self.TPDOS and sub == 1 and self.quirks.tpdo_no_rtr:
            value |= COB_NO_RTR
        self._set(index, value, sub)
        if index == 0x1017:
            self._arm_heartbeat(now_s)
        elif index == 0x1016:
            self.consumers[sub - 1] = Consumer()
        elif index == 0x6040:
            self._controlword(value, now_s)
        elif index == 0x6060:
            if self.quirks.mode_lag_s:
                self.timers.mode_at_s = now_s + self.quirks.mode_lag_s
            else:
                self._set(0x6061, value)

    # --- heartbeat --------------------------------------------------------------------------
    def _heartbeat_seen(self, node: int, now_s: float) -> None:
        for i, consumer in enumerate(self.consumers):
            entry = self.value(0x1016, i + 1)
            if entry >> 16 & 0xFF == node and entry & 0xFFFF:
                consumer.last_s = now_s

    def tick(self, now_s: float) -> None:
        """Wall-clock work: heartbeat producer and consumers, timed transitions, quirks."""
        if not self.powered:
            return
        q = self.quirks
        if q.power_loss_after_s is not None and self._since_enabled(now_s) >= q.power_loss_after_s:
            self.powered, self.changed = False, True
            return
        self._tick_heartbeats(now_s)
        self._tick_timers(now_s)
        if self.nmt == NMT_OPERATIONAL:
            for i in range(self.TPDOS):
                self._tpdo_on_event(i, now_s)
        if self.nmt != NMT_OPERATIONAL and now_s - self._last_step_s >= 0.001:
            self._step_motor(min(now_s - self._last_step_s, 0.1))   # no SYNC: the drive runs on
            self._last_step_s = now_s
        if self.state == OPERATION_ENABLED:
            if q.sto_after_s is not None and self._since_enabled(now_s) >= q.sto_after_s:
                q.sto_after_s = None
                self.sto_active, self.changed = True, True
                self._to(SWITCH_ON_DISABLED)
            if q.emcy_after_s is not None and self._since_enabled(now_s) >= q.emcy_after_s:
                q.emcy_after_s = None
                self.fault(EMCY_OVERCURRENT, ERR_CURRENT, now_s)

    def _tick_heartbeats(self, now_s: float) -> None:
        """The producer (0x1017) and the consumers (0x1016); RPDO deadlines (0x1400+i sub 5)."""
        t = self.timers
        if t.next_heartbeat_s is not None and now_s >= t.next_heartbeat_s:
            if not self.quirks.dead_heartbeat:
                self._frame(0x700 + self.node_id, bytes([self.nmt]))
            period = self.value(0x1017) / 1000
            t.next_heartbeat_s = max(t.next_heartbeat_s + period, now_s) if period else None
        for i, consumer in enumerate(self.consumers):
            entry = self.value(0x1016, i + 1)
            if consumer.last_s is not None and entry & 0xFFFF and entry >> 16 & 0xFF \
                    and now_s - consumer.last_s > (entry & 0xFFFF) / 1000:
                consumer.last_s = None
                self.consumer_timeouts += 1
                self._communication_error(EMCY_HEARTBEAT, now_s)
        for i in range(self.RPDOS):
            timer_ms = self.value(0x1400 + i, 5)
            last = t.rpdo_last_s.get(i)
            if timer_ms and last is not None and now_s - last > timer_ms / 1000:
                del t.rpdo_last_s[i]
                self._communication_error(EMCY_RPDO_TIMEOUT, now_s)

    def _tick_timers(self, now_s: float) -> None:
        """The delayed mode display, enable (slow-enable quirk) and FAULT after the fault reaction."""
        t = self.timers
        if t.mode_at_s is not None and now_s >= t.mode_at_s:
            t.mode_at_s = None
            self._set(0x6061, self.value(0x6060))
        if t.enable_at_s is not None and now_s >= t.enable_at_s and self.state == SWITCHED_ON:
            t.enable_at_s = None
            self._to(OPERATION_ENABLED, now_s)
        if t.fault_at_s is not None and now_s >= t.fault_at_s and self.state == FAULT_REACTION:
            t.fault_at_s = None
            self._to(FAULT)

    def _since_enabled(self, now_s: float) -> float:
        first = self.timers.first_enabled_s
        return -math.inf if first is None else now_s - first

    def _communication_error(self, code: int, now_s: float) -> None:
        self.emcy(code, ERR_COMMUNICATION)
        if self.value(0x1029, 1) == 0 and self.nmt == NMT_OPERATIONAL:
            self.nmt, self.changed = NMT_PRE_OPERATIONAL, True
        elif self.value(0x1029, 1) == 2:
            self.nmt, self.changed = NMT_STOPPED, True
        self._abort_connection(now_s)

    def _abort_connection(self, now_s: float) -> None:
        """The reaction 0x6007 selects to a lost connection (heartbeat, RPDO deadline, NMT stopped,
        reset communication): 1 fault, 2 disable voltage, 3 quick stop, 0 none."""
        option = self.setting(0x6007)
        if self.state not in (READY, SWITCHED_ON, OPERATION_ENABLED, QUICK_STOP):
            return
        if option == 1:
            self._enter_fault_reaction(now_s)
        elif option == 2:
            self._to(SWITCH_ON_DISABLED)
        elif option == 3 and self.state == OPERATION_ENABLED:
            self._to(QUICK_STOP)
        elif option == 3:
            self._to(SWITCH_ON_DISABLED)

    # --- CiA 402 state machine --------------------------------------------------------------
    def _to(self, state: str, now_s: float | None = None) -> None:
        if state == OPERATION_ENABLED and self.timers.first_enabled_s is None:
            self.timers.first_enabled_s = now_s
        if state != OPERATION_ENABLED:
            self.timers.enable_at_s = None
        if state == OPERATION_ENABLED and self.state != OPERATION_ENABLED:
            self._set(0x607A, self.value(0x6064))      # CSP holds where it is until a target
            self.times_enabled += 1
        self.state = state
        self._set(0x6041, STATUS_BITS[state] | SW_REMOTE)

    def fault(self, code: int, register_bits: int, now_s: float) -> None:
        """A device fault: EMCY `code`, FAULT REACTION ACTIVE, then FAULT."""
        self.emcy(code, register_bits)
        self._enter_fault_reaction(now_s)

    def _enter_fault_reaction(self, now_s: float) -> None:
        if self.state in (FAULT_REACTION, FAULT, NOT_READY):
            return
        self._to(FAULT_REACTION)
        self.timers.fault_at_s = now_s + FAULT_REACTION_S

    def _controlword(self, cw: int, now_s: float) -> None:
        reset_edge = bool(cw & 0x80) and not self._fault_reset_bit
        self._fault_reset_bit = bool(cw & 0x80)
        s = self.state
        if s == FAULT:
            if reset_edge:                                           # 15
                self._set(0x1001, 0)
                self._set(0x603F, 0)
                self.emcy(0x0000)
                self._to(SWITCH_ON_DISABLED)
            return
        if s in (FAULT_REACTION, NOT_READY) or cw & 0x80:
            return
        disable_voltage = not cw & 0x02
        quick_stop = cw & 0x06 == 0x02
        shutdown = cw & 0x07 == 0x06
        switch_on = cw & 0x0F == 0x07
        enable = cw & 0x0F == 0x0F
        if s == SWITCH_ON_DISABLED:
            if shutdown and not self.sto_active:
                self._to(READY)                                      # 2
        elif s == READY:
            if disable_voltage or quick_stop:
                self._to(SWITCH_ON_DISABLED)                         # 7
            elif switch_on or enable:
                self._to(SWITCHED_ON)                                # 3
                if enable:
                    self._enable(now_s)                              # 3 + 4
        elif s == SWITCHED_ON:
            if disable_voltage or quick_stop:
                self._to(SWITCH_ON_DISABLED)                         # 10
            elif shutdown:
                self._to(READY)                                      # 6
            elif enable:
                self._enable(now_s)                                  # 4
            elif switch_on:
                self.timers.enable_at_s = None
        elif s == OPERATION_ENABLED:
            if disable_voltage:
                self._to(SWITCH_ON_DISABLED)                         # 9
            elif quick_stop:
                self._to(QUICK_STOP)                                 # 11
            elif shutdown:
                self._to(READY)                                      # 8
            elif switch_on:
                self._to(SWITCHED_ON)                                # 5
        elif s == QUICK_STOP:
            if disable_voltage:
                self._to(SWITCH_ON_DISABLED)                         # 12
            elif enable and 5 <= self.setting(0x605A) <= 8:
                self._to(OPERATION_ENABLED, now_s)                   # 16

    def _enable(self, now_s: float) -> None:
        if self.quirks.slow_enable_s:
            if self.timers.enable_at_s is None:
                self.timers.enable_at_s = now_s + self.quirks.slow_enable_s
        else:
            self._to(OPERATION_ENABLED, now_s)

    # --- PDOs and the motor -----------------------------------------------------------------
    def _rpdo(self, i: int, data: bytes, now_s: float) -> None:
        need = sum(self._mapped_bits(self.value(0x1600 + i, s), True)
                   for s in range(1, self.value(0x1600 + i, 0) + 1)) // 8
        if len(data) < need:
            self.emcy(EMCY_PDO_LENGTH)
            return
        if len(data) > need:
            self.emcy(EMCY_PDO_TOO_LONG)
        self.timers.rpdo_last_s[i] = now_s
        if self.value(0x1400 + i, 2) <= 240:
            self._pending_rpdo[i] = data[:need]
        else:
            self._apply_rpdo(i, data[:need], now_s)

    def _apply_rpdo(self, i: int, data: bytes, now_s: float) -> None:
        offset = 0
        for s in range(1, self.value(0x1600 + i, 0) + 1):
            entry = self.value(0x1600 + i, s)
            index, sub, bits = entry >> 16, entry >> 8 & 0xFF, entry & 0xFF
            chunk, offset = data[offset:offset + bits // 8], offset + bits // 8
            if (index, sub) in self.od:
                target = self.od[(index, sub)]
                self._store(index, sub, struct.unpack(TYPES[target.dtype], chunk)[0], now_s)

    def _sync(self, data: bytes, now_s: float) -> None:
        overflow = self.od.get((0x1019, 0))
        expected = 1 if overflow is not None and overflow.value > 1 else 0  # CiA 301: a counter or none
        if len(data) != expected and EMCY_SYNC_LENGTH not in self.emcy_sent:
            self.emcy(EMCY_SYNC_LENGTH, ERR_COMMUNICATION)
        if len(data) not in self.sync_lengths:
            self.sync_lengths.add(len(data))
            self.changed = True
        period_us = self.value(0x1006)
        if period_us:
            dt = period_us / 1e6
        else:
            dt = 0.0 if self._last_sync_s is None else min(now_s - self._last_sync_s, 0.1)
        self._last_sync_s = self._last_step_s = now_s
        self._step_motor(dt)
        for i in range(self.TPDOS):
            self._tpdo_on_sync(i)
        pending, self._pending_rpdo = self._pending_rpdo, {}
        for i, payload in sorted(pending.items()):
            self._apply_rpdo(i, payload, now_s)

    def _tpdo_on_sync(self, i: int) -> None:
        cob_id, ttype = self.value(0x1800 + i, 1), self.value(0x1800 + i, 2)
        if cob_id & COB_INVALID or ttype > 240:
            return
        payload = self._tpdo_payload(i)
        if ttype == 0:
            if payload != self._last_tpdo.get(i):
                self._last_tpdo[i] = payload
                self._frame(cob_id & 0x7FF, payload)
            return
        count = self._sync_count.get(i, 0) + 1
        if count >= ttype:
            count = 0
            self._frame(cob_id & 0x7FF, payload)
        self._sync_count[i] = count

    def _tpdo_on_event(self, i: int, now_s: float) -> None:
        """Event-driven TPDO (254, 255): sent when its data change, no sooner than the inhibit time
        (sub 3, 100 µs) after the last, and at least every event timer (sub 5, ms) if that is set."""
        comm = 0x1800 + i
        if self.value(comm, 1) & COB_INVALID or self.value(comm, 2) < 254:
            return
        payload, last_s = self._tpdo_payload(i), self._tpdo_sent_s.get(i)
        if last_s is not None and now_s - last_s < self.value(comm, 3) * 1e-4:
            return
        timer_ms = self.value(comm, 5)
        due = last_s is None or (timer_ms and now_s - last_s >= timer_ms / 1000)
        if due or payload != self._last_tpdo.get(i):
            self._last_tpdo[i], self._tpdo_sent_s[i] = payload, now_s
            self._frame(self.value(comm, 1) & 0x7FF, payload)

    def _tpdo_payload(self, i: int) -> bytes:
        out = b""
        for s in range(1, self.value(0x1A00 + i, 0) + 1):
            entry = self.value(0x1A00 + i, s)
            out += self.od[(entry >> 16, entry >> 8 & 0xFF)].encode()
        return out

    def _step_motor(self, dt_s: float) -> None:
        rated_Nm = self.setting(0x6076) / 1000
        limit_permille = min(self.setting(0x6072), self.setting(0x6073))
        permille = 0.0
        if self.state == OPERATION_ENABLED and self.value(0x6061) == MODE_CST:
            permille = max(-limit_permille, min(limit_permille, self.value(0x6071)))
        elif self.state == OPERATION_ENABLED and self.value(0x6061) == MODE_CSP:
            target = self.value(0x607A) * 2 * math.pi / COUNTS_PER_REV
            if dt_s > 0:
                error = target - self.motor.position_rad
                wanted = (2 * error / dt_s - 2 * self.motor.velocity_rad_s) / dt_s
                permille = wanted * self.motor.inertia_kgm2 / rated_Nm * 1000
                permille = max(-limit_permille, min(limit_permille, permille))
        elif self.state == QUICK_STOP:
            v = self.motor.velocity_rad_s
            permille = -math.copysign(limit_permille, v) if abs(v) > STANDSTILL_RAD_S else 0.0
        torque = permille * rated_Nm / 1000
        if self.state == QUICK_STOP and dt_s > 0 and torque:
            # stop at standstill instead of reversing within the step
            stop_torque = -self.motor.velocity_rad_s * self.motor.inertia_kgm2 / dt_s
            if abs(stop_torque) < abs(torque):
                torque, permille = stop_torque, stop_torque / rated_Nm * 1000
        self.motor.step(torque, dt_s)
        self._set(0x6077, int(round(permille)))
        self._set(0x6078, int(round(permille)))
        for index, value in ((0x6064, self.motor.position_rad), (0x606C, self.motor.velocity_rad_s)):
            if (index, 0) in self.od:  # not a change of state: `changed` stays
                self.od[(index, 0)].value = int(round(value * COUNTS_PER_REV / (2 * math.pi)))
        if self.state == QUICK_STOP and abs(self.motor.velocity_rad_s) <= STANDSTILL_RAD_S:
            self.motor.velocity_rad_s = 0.0
            if 0 <= self.setting(0x605A) <= 4:
                self._to(SWITCH_ON_DISABLED)                         # 12 (automatic)

    # --- observation ------------------------------------------------------------------------
    def snapshot(self) -> dict:
        """What a test checks: NMT state, statusword and state, mode, targets, faults."""
        statusword = self.value(0x6041)
        return {"node_id": self.node_id, "powered": self.powered, "sto_active": self.sto_active,
                "nmt": NMT_NAMES[self.nmt],
                "statusword": statusword, "state": state_of(statusword),
                "mode_display": self.value(0x6061), "target_torque_permille": self.value(0x6071),
                "torque_actual_permille": self.value(0x6077), "max_torque_permille":
                self.setting(0x6072), "abort_connection_option": self.setting(0x6007),
                "heartbeat_producer_ms": self.value(0x1017), "max_current_permille": self._written(0x6073),
                "quick_stop_option": self._written(0x605A), "sync_counter_overflow": self._written(0x1019),
                "sync_lengths": sorted(self.sync_lengths), "times_enabled": self.times_enabled,
                "heartbeat_consumers": [self.value(0x1016, s) for s in range(1, self.CONSUMERS + 1)],
                "heartbeat_consumer_timeouts": self.consumer_timeouts, "error_code":
                self.value(0x603F), "emcy_sent": list(self.emcy_sent),
                "position_rad": self.motor.position_rad, "velocity_rad_s": self.motor.velocity_rad_s}


class SdoAbort(Exception):
    def __init__(self, code: int):
        super().__init__(f"SDO abort 0x{code:08X}")
        self.code = code


# --- the process ------------------------------------------------------------------------------
def write_state(path: str, drives: list[Drive], running: bool) -> None:
    """Write every drive's snapshot to `path` atomically (a temporary file, then os.replace)."""
    doc = {"pid": os.getpid(), "running": running, "wall_time_s": time.time(),
           "drives": {str(d.node_id): d.snapshot() for d in drives}}
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "w") as f:
        json.dump(doc, f, indent=1)
    os.replace(tmp, path)


def serve(bus: can.BusABC, drives: list[Drive], state_file: str | None, stop) -> None:
    """Run `drives` on `bus` until `stop()` is true."""
    last_write = 0.0
    while not stop():
        msg = bus.recv(timeout=0.001)
        now = time.monotonic()
        if msg is not None:
            for d in drives:
                d.receive(msg, now)
        for d in drives:
            d.tick(now)
        if state_file and (any(d.changed for d in drives) or now - last_write > 0.05):
            for d in drives:
                d.changed = False
            write_state(state_file, drives, True)
            last_write = now


def _own_group_only(interface: str, bus: can.BusABC) -> None:
    """On udp_multicast, only this group's datagrams, not every group joined on the port
    (IP_MULTICAST_ALL = 49, Linux)."""
    if interface == "udp_multicast" and sys.platform.startswith("linux"):
        sock = socket.socket(fileno=os.dup(bus.fileno()))
        sock.setsockopt(socket.IPPROTO_IP, 49, 0)
        sock.close()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tests.peers.cia402_drive", description=__doc__.split(
        "\n\n")[0])
    p.add_argument("--interface", default="udp_multicast")
    p.add_argument("--channel", required=True, help="bus channel (udp_multicast: the group address)")
    p.add_argument("--port", type=int, help="udp_multicast UDP port")
    p.add_argument("--node", type=int, action="append", required=True, help="node ID (repeatable)")
    p.add_argument("--quirk", action="append", default=[],
                   help=f"[NODE:]NAME[=SECONDS], NAME one of {', '.join(Quirks.FLAGS)}")
    p.add_argument("--state-file")
    p.add_argument("--boards-channel", help="a bus of their own for gyro/encoder boards on the drives' "
                   "shafts (tests/peers/sensor_boards.py); the same interface")
    p.add_argument("--boards-port", type=int, help="udp_multicast UDP port of the boards' bus")
    p.add_argument("--board", action="append", default=[], metavar="BOARD_ID=NODE",
                   help="a board on node NODE's shaft (repeatable)")
    args = p.parse_args(argv)
    quirks = {n: Quirks() for n in args.node}
    try:
        for text in args.quirk:
            node, _, rest = text.rpartition(":")
            for n in ([int(node)] if node else args.node):
                if n not in quirks:
                    raise ValueError(f"quirk {text!r}: node {n} is not served")
                quirks[n].set(rest)
    except ValueError as exc:
        print(f"cia402_drive: {exc}", file=sys.stderr)
        return 2
    kwargs = {"port": args.port} if args.port else {}
    stopping = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stopping.append(True))
    with can.Bus(interface=args.interface, channel=args.channel, **kwargs) as bus:
        _own_group_only(args.interface, bus)
        drives: list[Drive] = []

        now = time.monotonic()
        drives.extend(Drive(n, bus.send, quirks[n], now) for n in args.node)
        boards = None
        if args.boards_channel:
            by_node = {d.node_id: d for d in drives}
            board_bus = can.Bus(interface=args.interface, channel=args.boards_channel,
                                **({"port": args.boards_port} if args.boards_port else {}))
            _own_group_only(args.interface, board_bus)
            boards = BoardPeer(board_bus, {int(b): by_node[int(n)] for b, n in
                                           (text.split("=") for text in args.board)}).start()
        try:
            serve(bus, drives, args.state_file, lambda: bool(stopping))
        finally:
            if boards is not None:
                boards.stop()
                boards.bus.shutdown()
        if args.state_file:
            write_state(args.state_file, drives, False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
