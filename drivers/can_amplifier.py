"""Bench-side driver of one CiA 402 axis amplifier (`amplifier.eds`) on the actuators channel.

Start-up (`boot`, `configure`, `enable`) uses NMT and SDO through a canopen `RemoteNode`.
What `configure` writes and maps is the drive's object map (`can_object_map`: standard CiA 402, or
the twins' manufacturer extension): the RPDO1/TPDO1 mapping of the driver's mode of operation by the
CiA 301 procedure, every entry read back (a COB-ID's bit 30, which a device may fix, not compared);
the cyclic traffic does not touch the OD: RPDO1 is packed and TPDO1 unpacked with `struct.Struct`s
precomputed from that mapping, one preallocated `can.Message` per node. Modes: manufacturer voltage
(-1, arssp-twin map only), cyclic synchronous torque (10, the demand in ‰ of the drive's motor rated
torque 0x6076, clipped to ±0x6072 and counted) and cyclic synchronous position (8, target position +
velocity offset in the drive's position unit, no controlword in the PDO: the state machine is driven
by SDO).

EMCY frames become typed `AmplifierFault`s (by error code, with the node ID) appended to `faults`
by whichever thread reads the bus; the caller decides when to raise them (`BenchCan.collect` does).
An amplifier that does not boot or answer SDO raises `DeviceTimeout` naming its node ID within
`BOOT_TIMEOUT_S` / `SDO_TIMEOUT_S`; an SDO abort or a mapping that reads back other than written
raises `DeviceError` naming node and object; state changes are confirmed by reading the statusword
back within `STATE_TIMEOUT_S`, the mode by polling 0x6061 within `MODE_TIMEOUT_S`. The timeouts
are class constants, each instance taking its `DriveSettings`' (profile keys) but `BOOT_TIMEOUT_S`;
all are overridable per instance.
SDO, NMT and boot are acyclic traffic: canopen's every send first hands the channel back to its
reader (`CanopenNetwork`), since in the cyclic phase the control loop reads the bus only in `collect`.
"""

import functools
import logging
import queue
import struct
import threading
import time

import can
import canopen
from canopen.emcy import EmcyError
from canopen.objectdictionary import ODVariable
from canopen.sdo import SdoAbortedError, SdoCommunicationError

from arssp_hil.errors import DeviceError, DeviceTimeout, ProtocolViolation, SafetyTrip, UsageError

from . import can_cia402 as cia402
from .can_channel import CanChannel
from .can_errors import AmplifierFault, TxBufferFull, amplifier_fault
from .can_object_map import (ARSSP_TWIN, OPTIONAL_OBJECTS, SYNC_COUNTER_OVERFLOW, DriveSettings, ObjectMap,
                             mode_of, object_dictionary, objects_used)

log = logging.getLogger(__name__)

NMT_RESET_COMMUNICATION = 0x82
NMT_START = 0x01
NMT_PRE_OPERATIONAL = 0x80
PDO_INVALID = 0x80000000       # COB-ID bit 31: the PDO does not exist (CiA 301)
COB_ID_COMPARED = 0xBFFFFFFF   # COB-ID read-back: all but bit 30 (no RTR), which a device may force
SYNCHRONOUS = 1                # transmission type: on every SYNC
POSITION_UNIT = 0xFA100000     # 0x60A8: prefix 10^-6, radian (CiA 303-2 unit 0x10)
VELOCITY_UNIT = 0xFA100300     # 0x60A9: prefix 10^-6, radian per second (unit 0x03)
RATED_PERMILLE = 1000          # 0x6071 full scale: ±1000 ‰ = ±0x6076
_INT32 = 2**31 - 1
SDO_ABORT_NO_OBJECT = 0x06020000  # "object does not exist in the object dictionary" (CiA 301)
SDO_ABORT_ABSENT = (SDO_ABORT_NO_OBJECT, 0x06090011)  # ... and "sub-index does not exist"
ABSENT = object()  # `_upload_problem`: an optional object the drive does not have
MAX_CURRENT_PERMILLE = 0xFFFF  # 0x6073 is UNSIGNED16

ZERO_DEMAND = {cia402.MODE_VOLTAGE: 0x2000, cia402.MODE_CYCLIC_SYNC_TORQUE: 0x6071}  # target objects
PDO_MAPPINGS = ARSSP_TWIN.pdo  # the twins' mode -> (RPDO1 objects, TPDO1 objects)


def mapping_entry(od: canopen.ObjectDictionary, index: int) -> int:
    """The CiA 301 mapping entry of object `index` (sub-index 0): index << 16 | 0 << 8 | bits."""
    return index << 16 | len(od[index])


def pdo_struct(od: canopen.ObjectDictionary, objects) -> struct.Struct:
    """The little-endian struct of a PDO carrying `objects` (indices, sub-index 0) in this order."""
    return struct.Struct("<" + "".join(ODVariable.STRUCT_TYPES[od[i].data_type].format.lstrip("<")
                                       for i in objects))


def mode_pdo_bytes(mode: int, object_map: ObjectMap = ARSSP_TWIN) -> tuple[int, int]:
    """(RPDO1 bytes, TPDO1 bytes) of the mapping `mode` uses on `object_map`."""
    rpdo, tpdo = object_map.pdo[mode]
    od = _bench_od(1)
    return pdo_struct(od, rpdo).size, pdo_struct(od, tpdo).size


@functools.cache
def _bench_od(node_id: int) -> canopen.ObjectDictionary:
    return object_dictionary(node_id)


class AmplifierDriver:
    """One amplifier: node `node_id` driving `axis` in `mode` (a `cia402.MODE_*`), on `network`
    (a `CanopenNetwork`), with `settings` (object map, timeouts, limits; default
    `DriveSettings.for_mode(mode)`)."""

    BOOT_TIMEOUT_S = 2.0
    SDO_TIMEOUT_S = DriveSettings.sdo_timeout_s  # the defaults; an instance takes its settings'
    STATE_TIMEOUT_S = DriveSettings.enable_timeout_s
    MODE_TIMEOUT_S = DriveSettings.mode_timeout_s

    def __init__(self, network: canopen.Network, channel: CanChannel, node_id: int, axis: str,
                 mode: int = cia402.MODE_VOLTAGE, settings: DriveSettings | None = None):
        self.settings = settings or DriveSettings.for_mode(mode)
        self.object_map = self.settings.object_map
        mode_of(self.object_map, mode, f"amplifier node {node_id} ({axis})")
        self.node_id, self.axis, self.channel, self.mode = node_id, axis, channel, mode
        self.SDO_TIMEOUT_S = self.settings.sdo_timeout_s
        self.STATE_TIMEOUT_S = self.settings.enable_timeout_s
        self.MODE_TIMEOUT_S = self.settings.mode_timeout_s
        od = object_dictionary(node_id)
        self.node = canopen.RemoteNode(node_id, od)
        network.add_node(self.node)
        self.rpdo_cob_id = od[0x1400][1].default & 0x7FF
        self.tpdo_cob_id = od[0x1800][1].default & 0x7FF
        self.rpdo_objects, self.tpdo_objects = self.object_map.pdo[mode]
        self._rpdo_struct = pdo_struct(od, self.rpdo_objects)
        self.tpdo_struct = pdo_struct(od, self.tpdo_objects)
        self._rpdo_msg = can.Message(arbitration_id=self.rpdo_cob_id, is_extended_id=False,
                                     data=bytes(self._rpdo_struct.size))
        self.cyclic_controlword = cia402.CW_ENABLE_OPERATION
        self.rated_torque_Nm: float | None = None  # 0x6076, read by `configure` in CST
        self.counts_per_rad = 1e6  # CSP position unit per rad, set by `configure`
        self.current_A_per_unit = 1e-3  # TPDO1 current unit (mA; ‰ of 0x6075 on cia402)
        self.feedback = None  # TPDO1's third value: torque actual N·m (CST) or position rad (CSP)
        self._feedback_scale = 1.0
        self.torque_clips = 0
        self.faults: list[AmplifierFault] = []
        self.absent_optional: dict[int, str] = {}  # optional objects the dry run did not find
        self.notes: list[str] = []  # what `configure` skipped or clamped, one line each
        self._interrupted = False  # an SDO exchange was cut short by a stop signal
        self._booted = threading.Event()
        self.heartbeats = 0  # heartbeats (and boot-ups) heard, the last one's NMT state and time
        self.heartbeat_state: int | None = None
        self.heartbeat_at_s = 0.0
        self.node.nmt.add_heartbeat_callback(self._on_heartbeat)
        self.node.emcy.add_callback(self._on_emcy)

    def __repr__(self) -> str:
        return f"AmplifierDriver(node {self.node_id}, {self.axis})"

    # --- receive-thread callbacks -------------------------------------------------------------
    def _on_heartbeat(self, state: int) -> None:
        self.heartbeat_state, self.heartbeat_at_s = state, time.monotonic()
        self.heartbeats += 1
        if state == 0:
            self._booted.set()

    def _on_emcy(self, emcy: EmcyError) -> None:
        if emcy.code & 0xFF00 == 0:  # error reset / no error
            return
        fault = amplifier_fault(self.node_id, self.axis, emcy.code, emcy.register)
        self.faults.append(fault)
        log.error("%s", fault)

    # --- SDO helpers --------------------------------------------------------------------------
    def _sdo(self, index: int, subindex: int | None = None, value=None):
        self._prepare_sdo()
        var = self.node.sdo[index] if subindex is None else self.node.sdo[index][subindex]
        where = f"0x{index:04X}" + ("" if subindex is None else f":{subindex}")
        try:
            if value is None:
                return var.raw
            var.raw = value
        except (KeyboardInterrupt, SafetyTrip):  # a stop signal mid-exchange: its answer may still come
            self._interrupted = True
            raise
        except SdoCommunicationError as exc:
            raise DeviceTimeout(f"amplifier node {self.node_id} ({self.axis}): no SDO answer for "
                                f"{where} within {self.SDO_TIMEOUT_S} s ({exc})") from exc
        except SdoAbortedError as exc:
            raise DeviceError(f"amplifier node {self.node_id} ({self.axis}): SDO {where} "
                              f"aborted: {exc}") from exc
        return value

    def _prepare_sdo(self) -> None:
        """The SDO timeout set; after an exchange a stop signal interrupted, its late answer awaited
        (up to the timeout) and dropped, so it is not taken for the next request's."""
        sdo = self.node.sdo
        sdo.RESPONSE_TIMEOUT = self.SDO_TIMEOUT_S
        if self._interrupted:
            self._interrupted = False
            try:
                sdo.responses.get(timeout=self.SDO_TIMEOUT_S)
            except queue.Empty:
                pass
            sdo.responses = queue.Queue()

    def read(self, index: int, subindex: int | None = None):
        """Read one object by SDO (start-up and diagnostics only)."""
        return self._sdo(index, subindex)

    def write(self, index: int, value: int, subindex: int | None = None) -> None:
        """Write one object by SDO (acyclic: start-up, the safe state)."""
        self._sdo(index, subindex, value)

    def read_optional(self, index: int, subindex: int | None = None):
        """Read one object, None when the drive answers that it does not exist (abort 0x06020000)."""
        try:
            return self._sdo(index, subindex)
        except DeviceError as exc:
            abort = exc.__cause__
            if not (isinstance(abort, SdoAbortedError) and abort.code == SDO_ABORT_NO_OBJECT):
                raise
            return None

    def check_objects(self, modes=()) -> list[str]:
        """Dry run: upload every object the bench would write, read or map in its mode and in
        `modes` (`can_object_map.objects_used`) without writing any; one line per object the drive
        lacks, refuses to upload, or gives in another size than its data type (those only another
        mode needs say which). An optional object (`OPTIONAL_OBJECTS`) the drive does not have is
        no problem: it goes into `absent_optional` (index → what the run does without it)."""
        needed = {}  # (index, sub) -> the first mode that needs it
        for mode in (self.mode, *modes):
            if mode in self.object_map.pdo:
                for key in objects_used(self.settings, mode):
                    needed.setdefault(key, mode)
        problems = []
        self.absent_optional = {}
        for (index, sub), mode in needed.items():
            entry = self.node.object_dictionary[index]
            entry = entry if isinstance(entry, ODVariable) else entry[sub]
            size = ODVariable.STRUCT_TYPES[entry.data_type].size
            problem = self._upload_problem(index, sub, size, optional=(index, sub) in OPTIONAL_OBJECTS)
            if problem is ABSENT:
                self.absent_optional[index] = (f"0x{index:04X} ({entry.name}, optional) absent: "
                                               f"{OPTIONAL_OBJECTS[(index, sub)]}")
            elif problem:
                only = "" if mode == self.mode else f", needed only in mode {mode}"
                problems.append(f"0x{index:04X}:{sub} ({entry.name}{only}): {problem}")
        return problems

    def _upload_problem(self, index: int, sub: int, size: int, optional: bool = False):
        """Why object `index`:`sub` does not upload as `size` bytes (None: it does; `ABSENT`: an
        `optional` object the drive does not have)."""
        self._prepare_sdo()
        try:
            raw = self.node.sdo.upload(index, sub)
        except (KeyboardInterrupt, SafetyTrip):
            self._interrupted = True
            raise
        except SdoAbortedError as exc:
            return ABSENT if optional and exc.code in SDO_ABORT_ABSENT else str(exc)
        except SdoCommunicationError as exc:
            return f"no SDO answer within {self.SDO_TIMEOUT_S} s ({exc})"
        return None if len(raw) == size else f"{len(raw)} bytes, expected {size}"

    def statusword(self) -> int:
        return int(self._sdo(0x6041))

    def state(self) -> str:
        return cia402.state_of(self.statusword())

    IDENTITY = {"vendor_id": (0x1018, 1), "product_code": (0x1018, 2), "revision": (0x1018, 3),
                "serial": (0x1018, 4)}
    OPTIONAL_IDENTITY = {"device_name": (0x1008, None), "software_version": (0x100A, None)}

    def identity(self) -> dict:
        """The drive's CiA 301 identity by SDO: 0x1018 (vendor, product, revision, serial; mandatory)
        and, where the drive has them, 0x1008 device name and 0x100A software version (None when it
        answers that the object does not exist: both are optional in CiA 301)."""
        out = {"node_id": self.node_id, "axis": self.axis}
        for name, (index, sub) in self.IDENTITY.items():
            out[name] = int(self._sdo(index, sub))
        for name, (index, sub) in self.OPTIONAL_IDENTITY.items():
            value = self.read_optional(index, sub)
            out[name] = None if value is None else str(value)
        return out

    # --- start-up and shut-down ---------------------------------------------------------------
    def boot(self) -> None:
        """NMT reset communication, then wait for the boot-up message (`BOOT_TIMEOUT_S`)."""
        self._booted.clear()
        self.node.nmt.send_command(NMT_RESET_COMMUNICATION)
        if not self._booted.wait(self.BOOT_TIMEOUT_S):
            raise DeviceTimeout(f"amplifier node {self.node_id} ({self.axis}): no boot-up message "
                                f"within {self.BOOT_TIMEOUT_S} s after NMT reset communication")
        device_type = int(self._sdo(0x1000))
        if device_type & 0xFFFF != 402:
            raise DeviceError(f"amplifier node {self.node_id} ({self.axis}): device type "
                              f"0x{device_type:08X} is not a CiA 402 drive")

    def configure(self, *, heartbeat_ms: int, bench_node_id: int, bench_heartbeat_ms: int,
                  rpdo_timeout_ms: int, voltage_limit_V: float, current_limit_A: float,
                  sync_counter_overflow: int = SYNC_COUNTER_OVERFLOW) -> None:
        """SDO configuration by the drive's object map: heartbeat producer/consumer, the
        communication and limit objects (`_configure_standard` on the standard map, 0x2010/0x2002/
        0x2003 on the manufacturer's), the PDO mapping of the driver's mode (written and read back),
        the mode's units, the mode of operation (0x6061 polled until it shows it).

        The consumer timeout (0x1016:1) is twice the bench's heartbeat period. What is skipped or
        clamped (an optional object the dry run did not find, `absent_optional`) is in `notes`.
        """
        self.notes = []
        self._sdo(0x1017, value=int(heartbeat_ms))
        self._sdo(0x1016, 1, (int(bench_node_id) << 16) | (2 * int(bench_heartbeat_ms)))
        rpdo_extra = {}
        if self.object_map.manufacturer:
            self._sdo(0x2010, value=int(rpdo_timeout_ms))
            self._sdo(0x2002, value=int(round(voltage_limit_V * 1000)))
            self._sdo(0x2003, value=int(round(current_limit_A * 1000)))
        else:
            self._configure_standard(current_limit_A, sync_counter_overflow)
            rpdo_extra = {5: int(rpdo_timeout_ms)}  # RPDO deadline monitoring (event timer, ms)
        self._map_pdo(0x1400, 0x1600, self.rpdo_cob_id, self.rpdo_objects, rpdo_extra)
        self._map_pdo(0x1800, 0x1A00, self.tpdo_cob_id, self.tpdo_objects)
        if self.mode == cia402.MODE_CYCLIC_SYNC_TORQUE:
            self.rated_torque_Nm = self._positive(0x6076, "motor rated torque", "mN·m") * 1e-3
            self._feedback_scale = self.rated_torque_Nm / RATED_PERMILLE
        if self.mode == cia402.MODE_CYCLIC_SYNC_POSITION:
            self._configure_position()
        self._sdo(0x6060, value=int(self.mode))
        self._wait_mode()

    def _configure_standard(self, current_limit_A: float, sync_counter_overflow: int) -> None:
        """The standard objects: SYNC counter overflow 0x1019 (written while 0x1006 = 0, as CiA 301
        requires; 0: the channel's SYNC has no counter) matched to the bench's SYNC, 0x1006 the
        bench's period, 0x6007 and 0x605A, the limits 0x6072 (‰ of 0x6076) and 0x6073
        (`current_limit_A` in ‰ of 0x6075, read; clamped to its UNSIGNED16 range, with a note).
        The optional ones the drive lacks are skipped, each with a note."""
        s = self.settings
        self._sdo(0x1006, value=0)
        self._optional(0x1019, sync_counter_overflow)
        self._sdo(0x1006, value=int(s.cycle_period_us))
        self._sdo(0x6007, value=int(s.abort_connection_option))
        self._optional(0x605A, int(s.quick_stop_option))
        rated_current_mA = self._positive(0x6075, "motor rated current", "mA")
        self.current_A_per_unit = rated_current_mA * 1e-6
        self._sdo(0x6072, value=int(s.max_torque_permille))
        permille = int(round(current_limit_A * 1e6 / rated_current_mA))
        if permille > MAX_CURRENT_PERMILLE and 0x6073 not in self.absent_optional:
            self.notes.append(f"{self._where()}: current_limit_A {current_limit_A:g} A is {permille} ‰ of "
                              f"the drive's rated current 0x6075 ({rated_current_mA} mA), beyond 0x6073's "
                              f"{MAX_CURRENT_PERMILLE} ‰: clamped to {MAX_CURRENT_PERMILLE} ‰ "
                              f"({MAX_CURRENT_PERMILLE * rated_current_mA * 1e-6:.4g} A)")
            permille = MAX_CURRENT_PERMILLE
        self._optional(0x6073, permille)

    def _optional(self, index: int, value: int) -> None:
        """Write optional object `index` (sub-index 0), or note that it is skipped when the dry run
        found the drive without it."""
        if index in self.absent_optional:
            self.notes.append(f"{self._where()}: {self.absent_optional[index]}; not written")
        else:
            self._sdo(index, value=value)

    def _where(self) -> str:
        return f"amplifier node {self.node_id} ({self.axis})"

    def _configure_position(self) -> None:
        """CSP units: µrad and µrad/s on the arssp-twin map (0x60A8/0x60A9 checked), else the
        drive's position counts (`DriveSettings.counts_per_rad`) and counts per second."""
        if self.object_map.manufacturer:
            for index, unit, name in ((0x60A8, POSITION_UNIT, "µrad"), (0x60A9, VELOCITY_UNIT, "µrad/s")):
                shown = int(self._sdo(index))
                if shown != unit:
                    raise DeviceError(f"amplifier node {self.node_id} ({self.axis}): 0x{index:04X} "
                                      f"is 0x{shown:08X}, the bench sends {name} (0x{unit:08X})")
            return

        def read(index, sub, optional=False):
            value = self.read_optional(index, sub) if optional else self._sdo(index, sub)
            if value is not None and int(value) <= 0:
                raise DeviceError(f"amplifier node {self.node_id} ({self.axis}): 0x{index:04X}:{sub} "
                                  f"is {value}; the position scaling needs > 0")
            return None if value is None else int(value)

        self.counts_per_rad = self.settings.counts_per_rad(read)
        self._feedback_scale = 1.0 / self.counts_per_rad

    def _positive(self, index: int, name: str, unit: str) -> int:
        value = int(self._sdo(index))
        if value <= 0:
            raise DeviceError(f"amplifier node {self.node_id} ({self.axis}): {name} 0x{index:04X} "
                              f"is {value} {unit}; mode {self.mode} needs > 0")
        return value

    def _poll(self, read, wanted, timeout_s: float, pause_s: float):
        """Read (`read()`, by SDO) until it gives `wanted` or `timeout_s` has passed (start-up's
        acyclic phase only); the last value read."""
        deadline = time.monotonic() + timeout_s
        while True:
            value = read()
            if value == wanted or time.monotonic() > deadline:
                return value
            time.sleep(pause_s)

    def _wait_mode(self) -> None:
        """Poll 0x6061 until it shows the mode written to 0x6060 (`MODE_TIMEOUT_S`)."""
        shown = self._poll(lambda: int(self._sdo(0x6061)), self.mode, self.MODE_TIMEOUT_S, 0.002)
        if shown != self.mode:
            raise DeviceError(f"amplifier node {self.node_id} ({self.axis}): mode of operation "
                              f"{self.mode} requested, 0x6061 shows {shown} after "
                              f"{self.MODE_TIMEOUT_S} s")

    def _map_pdo(self, comm_index: int, map_index: int, cob_id: int, objects, extra=None) -> None:
        """CiA 301 mapping procedure by SDO — invalidate the PDO (COB-ID bit 31), sub0 = 0, the
        entries, sub0 = n, synchronous transmission (and the `extra` communication sub-indices),
        re-validate — then every entry read back (the COB-ID without bit 30)."""
        entries = [mapping_entry(self.node.object_dictionary, index) for index in objects]
        comm = {2: SYNCHRONOUS, **(extra or {})}
        final = {(comm_index, 1): cob_id, **{(comm_index, sub): v for sub, v in comm.items()},
                 (map_index, 0): len(entries),
                 **{(map_index, sub): entry for sub, entry in enumerate(entries, 1)}}
        steps = [((comm_index, 1), cob_id | PDO_INVALID), ((map_index, 0), 0),
                 *(((map_index, sub), entry) for sub, entry in enumerate(entries, 1)),
                 ((map_index, 0), len(entries)), *(((comm_index, sub), v) for sub, v in comm.items()),
                 ((comm_index, 1), cob_id)]
        for (index, subindex), value in steps:
            self._sdo(index, subindex, value)
        for (index, subindex), value in final.items():
            shown = int(self._sdo(index, subindex))
            mask = COB_ID_COMPARED if (index, subindex) == (comm_index, 1) else 0xFFFFFFFF
            if shown & mask != value & mask:
                raise DeviceError(f"amplifier node {self.node_id} ({self.axis}): 0x{index:04X}:{subindex} "
                                  f"reads back 0x{shown:08X} after 0x{value:08X} was written (PDO "
                                  f"mapping not taken)")

    def nmt(self, command: int) -> None:
        """Send an NMT command to this node (`NMT_START`, `NMT_PRE_OPERATIONAL`, ...)."""
        self.node.nmt.send_command(command)

    def _command(self, controlword: int, target: str) -> None:
        self._sdo(0x6040, value=controlword)
        state = self._poll(self.state, target, self.STATE_TIMEOUT_S, 0.001)
        if state != target:
            raise DeviceTimeout(f"amplifier node {self.node_id} ({self.axis}): controlword "
                                f"0x{controlword:04X} did not reach {target} within "
                                f"{self.STATE_TIMEOUT_S} s (state {state})")

    def fault_reset(self) -> None:
        """Rising edge on controlword bit 7: FAULT → SWITCH ON DISABLED."""
        self._sdo(0x6040, value=cia402.CW_DISABLE_VOLTAGE)
        self._command(cia402.CW_FAULT_RESET, cia402.SWITCH_ON_DISABLED)

    def enable(self) -> None:
        """CiA 402 up to OPERATION ENABLED (fault reset first if faulted), each step confirmed.

        In voltage and torque mode the demand is zeroed by SDO first: a drive keeps its last target
        through an NMT reset communication (an application object), and would otherwise apply the
        previous run's last demand from the moment it is enabled until the first RPDO arrives. (A
        CSP drive holds its actual position on enabling.)"""
        self.cyclic_controlword = cia402.CW_ENABLE_OPERATION
        self.zero_demand()
        if self.state() in (cia402.FAULT, cia402.FAULT_REACTION_ACTIVE):
            self.fault_reset()
        if self.state() != cia402.SWITCH_ON_DISABLED:
            self._command(cia402.CW_DISABLE_VOLTAGE, cia402.SWITCH_ON_DISABLED)
        self._command(cia402.CW_SHUTDOWN, cia402.READY_TO_SWITCH_ON)
        self._command(cia402.CW_SWITCH_ON, cia402.SWITCHED_ON)
        self._command(cia402.CW_ENABLE_OPERATION, cia402.OPERATION_ENABLED)

    def zero_demand(self) -> None:
        """The mode's demand object (0x2000 voltage, 0x6071 torque) = 0 by SDO; nothing in CSP,
        which has none (the drive holds its position)."""
        if self.mode in ZERO_DEMAND:
            self._sdo(ZERO_DEMAND[self.mode], value=0)

    def zero_pending_rpdo(self, controlword: int) -> None:
        """Replace the RPDO the drive holds for its next SYNC (it would re-enable it) with a zero
        demand. In CSP the RPDO carries no controlword (nothing to replace)."""
        self.cyclic_controlword = controlword
        if self.mode == cia402.MODE_CYCLIC_SYNC_POSITION:
            return
        msg = self._rpdo_msg
        msg.data = bytearray(self._rpdo_struct.pack(controlword, 0))  # controlword, zero demand
        try:
            self.channel.send(msg)
        except TxBufferFull as exc:  # the SDO that follows is the confirmed path
            log.warning("%s", exc)

    def quick_stop(self) -> None:
        """Quick stop: an RPDO with quick stop and a zero demand (so no older RPDO re-enables the
        drive at the next SYNC), then the controlword by SDO (immediate, confirmed); later cyclic
        RPDOs keep it."""
        self.zero_pending_rpdo(cia402.CW_QUICK_STOP)
        self._sdo(0x6040, value=cia402.CW_QUICK_STOP)

    def disable(self) -> None:
        """Disable voltage → SWITCH ON DISABLED (from any powered state; FAULT stays FAULT)."""
        self.zero_pending_rpdo(cia402.CW_DISABLE_VOLTAGE)
        if self.state() in (cia402.FAULT, cia402.FAULT_REACTION_ACTIVE):
            return
        self._command(cia402.CW_DISABLE_VOLTAGE, cia402.SWITCH_ON_DISABLED)

    # --- cyclic -------------------------------------------------------------------------------
    def _need(self, mode: int) -> None:
        if self.mode != mode:
            raise UsageError(f"amplifier node {self.node_id} ({self.axis}): runs mode {self.mode}, "
                             f"not {mode}")

    def rpdo_voltage(self, u_V: float) -> can.Message:
        """Voltage mode: RPDO1 with the cyclic controlword and `u_V` (rounded to mV)."""
        self._need(cia402.MODE_VOLTAGE)
        msg = self._rpdo_msg
        msg.data = bytearray(self._rpdo_struct.pack(self.cyclic_controlword, int(round(u_V * 1000.0))))
        return msg

    def rpdo_torque(self, torque_Nm: float) -> can.Message:
        """CST: RPDO1 with the cyclic controlword and the motor torque demand `torque_Nm` in ‰ of
        the rated torque, clipped to ±0x6072 (`max_torque_permille`; each clipped demand counts in
        `torque_clips`)."""
        self._need(cia402.MODE_CYCLIC_SYNC_TORQUE)
        permille = int(round(torque_Nm / self.rated_torque_Nm * RATED_PERMILLE))
        limit = self.settings.max_torque_permille
        if abs(permille) > limit:
            self.torque_clips += 1
            permille = limit if permille > 0 else -limit
        msg = self._rpdo_msg
        msg.data = bytearray(self._rpdo_struct.pack(self.cyclic_controlword, permille))
        return msg

    def rpdo_position(self, position_rad: float, velocity_rad_s: float) -> can.Message:
        """CSP: RPDO1 with the target position and velocity offset, rounded to the drive's position
        unit (`counts_per_rad`: µrad on the arssp-twin map) and that unit per second."""
        self._need(cia402.MODE_CYCLIC_SYNC_POSITION)
        scale = self.counts_per_rad
        position, velocity = int(round(position_rad * scale)), int(round(velocity_rad_s * scale))
        if abs(position) > _INT32 or abs(velocity) > _INT32:
            raise SafetyTrip(f"amplifier node {self.node_id} ({self.axis}): CSP target {position_rad} rad, "
                             f"{velocity_rad_s} rad/s is beyond the drive's INTEGER32 position range")
        msg = self._rpdo_msg
        msg.data = bytearray(self._rpdo_struct.pack(position, velocity))
        return msg

    def decode_tpdo(self, data: bytes) -> tuple[int, float]:
        """TPDO1 → (statusword, actual current A), a third value (torque actual N·m in CST,
        position actual rad in CSP) kept in `feedback`; ProtocolViolation for a frame of another
        length."""
        if len(data) != self.tpdo_struct.size:
            raise ProtocolViolation(f"amplifier node {self.node_id} ({self.axis}): TPDO1 of "
                                    f"{len(data)} bytes, expected {self.tpdo_struct.size}")
        statusword, current, *more = self.tpdo_struct.unpack(data)
        if more:
            self.feedback = more[0] * self._feedback_scale
        return statusword, current * self.current_A_per_unit
