"""Virtual CiA 402 axis amplifier: a canopen `LocalNode` from `amplifier.eds` plus the drive logic.

Behaviour (what a bench engineer can rely on; all timing in SYNC periods, never the wall clock):
- NMT: boots to PRE-OPERATIONAL with a boot-up message; NMT reset node / reset communication reboot
  it (reset node also restores the application objects; both restore the EDS PDO mappings). PDOs
  only in OPERATIONAL.
- PDOs (CiA 301): RPDO1 is decoded and TPDO1 encoded by the twin's OWN 0x1400/0x1600 and
  0x1800/0x1A00 as written into its object dictionary, so a wrong mapping shows as wrong values or
  lengths. A mapping changes only by the CiA 301 procedure: entries and sub0 only while the PDO is
  invalid (COB-ID bit 31) and entries only while sub0 = 0 (else abort 0x08000022); an entry for a
  missing object 0x06020000, for one not mappable in that direction or of another length
  0x06040041; sub0 beyond the entries or 64 bits 0x06040042; another COB-ID while valid or a
  transmission type other than 1 (synchronous) 0x06090030. Re-validating (bit 31 = 0) puts the
  mapping in force. `pdo_mapping` models drives that do not let the bench choose: "read-only"
  (every mapping write aborted 0x06010002) or "ignores-writes" (acknowledged, the EDS mapping stays).
- CiA 402 state machine on controlword writes, by SDO (applied at once) or RPDO1 (synchronous,
  transmission type 1: applied at the next SYNC, like the demand it carries). Statusword per
  CiA 402 plus bit 4 voltage enabled, bit 9 remote, bit 11 internal limit (voltage clamped or
  current above the 0x2003 limit). QUICK STOP ACTIVE outputs 0 V at once and stays there
  (quick stop option 6 behaviour) until enable operation or disable voltage.
- Faults: FAULT REACTION ACTIVE (0 V) for the SYNC it happens at, then FAULT; EMCY with the code;
  fault reset (controlword bit 7 rising edge) → SWITCH ON DISABLED and an EMCY error reset.
  Overcurrent trips above `OVERCURRENT_TRIP_FACTOR` × current limit.
- Modes (0x6060):
  -1 voltage: outputs 0x2000 (mV).
  10 cyclic synchronous torque: an ideal current loop. The demand 0x6071 (‰ of 0x6076 mN·m) is
     motor torque T; the output stage applies u = R·T/k_t + k_e·n·θ' (θ' the axis rate at the SYNC,
     from the rig) within the voltage limit, so the static-law current is T/k_t.
  8 cyclic synchronous position: an ideal position drive, 0 V. Over the period that starts at the
     SYNC where it applies a target (0x607A µrad, 0x60B1 µrad/s) the axis follows the cubic Hermite
     from its position and rate at that SYNC to (target, velocity offset) — `trajectory`, which the
     rig prescribes to the plant. A target counts only at a SYNC where the drive is OPERATION ENABLED
     in CSP and only if it came after the drive entered that: on entering it the drive drops older
     targets and holds its actual position until the first new one; a SYNC without a new target
     re-applies the last.
- Quirks for the bench's exit paths: `slow_enable` (enable operation completes at the drive's next
  SYNC, not when the controlword arrives: a bench that waits for OPERATION ENABLED before the first
  SYNC times out; any other command cancels it) and the `sto` fault (at the next SYNC the drive
  drops to SWITCH ON DISABLED without an EMCY: safe torque off, enable input lost).
- RPDO timeout (0x2010 ms): armed by the first RPDO after OPERATION ENABLED; that many SYNCs without
  an RPDO → EMCY 0x8250 and the 0x6007 abort-connection reaction (default 3: quick stop → 0 V).
- Heartbeat producer 0x1017 (virtual time, see `can_network`); consumer 0x1016:1 of the bench's
  heartbeat, armed by the first one heard; a lapse → EMCY 0x8130 and the 0x6007 reaction.
- Identity: 0x1018 vendor 0, product 1, revision 1 (the EDS) and the twin's own serial number
  `TWIN_SERIAL_BASE` + node ID; 0x1008 the EDS's device name; 0x100A `arssp-hil <version> twin`.
- A LocalNode does not answer SYNC by itself (canopen #166/#328/#555): `CanRig` calls
  `begin_cycle(t_s, position_rad, rate_rad_s)` (output voltage and `trajectory` for this period)
  and `end_cycle(current_A)` (TPDO1) on each SYNC.
"""

import logging
import struct
from typing import NamedTuple

import canopen
from canopen.objectdictionary import ODVariable
from canopen.sdo import SdoAbortedError

from arssp_hil import __version__
from arssp_hil.drivers import can_cia402 as cia402
from arssp_hil.drivers import files
from arssp_hil.drivers.can_amplifier import PDO_INVALID, SYNCHRONOUS
from arssp_hil.model.motor import MotorParams

from .can_network import VirtualTimeNetwork

log = logging.getLogger(__name__)

OPERATIONAL = "OPERATIONAL"
SDO_ABORT_READ_ONLY = 0x06010002
SDO_ABORT_NO_OBJECT = 0x06020000
SDO_ABORT_NOT_MAPPABLE = 0x06040041
SDO_ABORT_PDO_LENGTH = 0x06040042
SDO_ABORT_VALUE_RANGE = 0x06090030
SDO_ABORT_DEVICE_STATE = 0x08000022
PDO_MAPPING_BEHAVIOURS = ("configurable", "read-only", "ignores-writes")
_MODES = (0, cia402.MODE_VOLTAGE, cia402.MODE_CYCLIC_SYNC_TORQUE, cia402.MODE_CYCLIC_SYNC_POSITION)
_MAP_OF = {0x1400: 0x1600, 0x1800: 0x1A00}        # communication record -> its mapping record
_RX_ACCESS, _TX_ACCESS = ("rw", "rww", "wo"), ("ro", "const", "rw", "rwr")
_TARGETS = (0x607A, 0x60B1)

EMCY_CODES = {"overcurrent": 0x2310, "overvoltage": 0x3210, "overtemperature": 0x4310}
_ERROR_REGISTER = {0x2: 0x03, 0x3: 0x05, 0x4: 0x09, 0x8: 0x11}  # generic | current/voltage/temp/comm

_STATUS = {  # state pattern + bit 4 voltage enabled where the bridge is powered
    cia402.NOT_READY: 0x0000, cia402.SWITCH_ON_DISABLED: 0x0040, cia402.READY_TO_SWITCH_ON: 0x0021,
    cia402.SWITCHED_ON: 0x0033, cia402.OPERATION_ENABLED: 0x0037, cia402.QUICK_STOP_ACTIVE: 0x0017,
    cia402.FAULT_REACTION_ACTIVE: 0x001F, cia402.FAULT: 0x0008,
}

_S, _R, _O, _E, _Q = (cia402.SWITCH_ON_DISABLED, cia402.READY_TO_SWITCH_ON, cia402.SWITCHED_ON,
                      cia402.OPERATION_ENABLED, cia402.QUICK_STOP_ACTIVE)
_TRANSITIONS = {  # (state, command) -> state, CiA 402 transitions 2-12, 16
    (_S, "shutdown"): _R,
    (_R, "switch_on"): _O, (_R, "enable"): _E, (_R, "disable_voltage"): _S, (_R, "quick_stop"): _S,
    (_O, "enable"): _E, (_O, "shutdown"): _R, (_O, "disable_voltage"): _S, (_O, "quick_stop"): _S,
    (_E, "switch_on"): _O, (_E, "shutdown"): _R, (_E, "disable_voltage"): _S, (_E, "quick_stop"): _Q,
    (_Q, "enable"): _E, (_Q, "disable_voltage"): _S,
}


def _command(controlword: int) -> str | None:
    if not controlword & 0x02:
        return "disable_voltage"
    if not controlword & 0x04:
        return "quick_stop"
    if controlword & 0x07 == 0x06:
        return "shutdown"
    if controlword & 0x0F == 0x07:
        return "switch_on"
    if controlword & 0x0F == 0x0F:
        return "enable"
    return None


class HermiteSegment:
    """Cubic Hermite from (p0, v0) at `t0_s` to (p1, v1) at `t0_s + period_s`; called with t_s it
    gives (θ rad, θ' rad/s, θ'' rad/s²) — position, rate and a linear acceleration."""

    __slots__ = ("t0_s", "period_s", "p0_rad", "v0_rad_s", "p1_rad", "v1_rad_s", "_c2", "_c3")

    def __init__(self, t0_s, period_s, p0_rad, v0_rad_s, p1_rad, v1_rad_s):
        self.t0_s, self.period_s = t0_s, period_s
        self.p0_rad, self.v0_rad_s, self.p1_rad, self.v1_rad_s = p0_rad, v0_rad_s, p1_rad, v1_rad_s
        step, T = p1_rad - p0_rad, period_s
        self._c2 = 3.0 * step - (2.0 * v0_rad_s + v1_rad_s) * T   # p(s) = p0 + v0 T s + c2 s² + c3 s³
        self._c3 = -2.0 * step + (v0_rad_s + v1_rad_s) * T

    def __repr__(self) -> str:
        return (f"HermiteSegment(t0 {self.t0_s} s, {self.period_s} s: ({self.p0_rad}, {self.v0_rad_s}) "
                f"-> ({self.p1_rad}, {self.v1_rad_s}))")

    def __call__(self, t_s: float):
        T, c2, c3 = self.period_s, self._c2, self._c3
        s = (t_s - self.t0_s) / T
        v0T = self.v0_rad_s * T
        return (self.p0_rad + s * (v0T + s * (c2 + s * c3)),
                (v0T + s * (2.0 * c2 + 3.0 * c3 * s)) / T,
                (2.0 * c2 + 6.0 * c3 * s) / (T * T))

    def samples(self, times):
        """[*self(t) for t in times]: the same floats, flat (θ, θ', θ'' of each time in turn), in
        one call (the plant asks for its 9 RK4 stage times each step)."""
        t0, T, c2, c3, p0 = self.t0_s, self.period_s, self._c2, self._c3, self.p0_rad
        v0T, c2x2, c3x3, c3x6, TT = self.v0_rad_s * T, 2.0 * c2, 3.0 * c3, 6.0 * c3, T * T
        out = []
        for t in times:
            s = (t - t0) / T
            out += (p0 + s * (v0T + s * (c2 + s * c3)), (v0T + s * (c2x2 + c3x3 * s)) / T, (c2x2 + c3x6 * s) / TT)
        return out


class _Pdo(NamedTuple):
    """A PDO as in force: raw COB-ID (bit 31 = invalid), mapped (index, subindex)s, their struct."""

    cob_id: int
    objects: tuple
    layout: struct.Struct

    @property
    def valid(self) -> bool:
        return not self.cob_id & PDO_INVALID


class VirtualAmplifier:
    """The twin of one amplifier, node `node_id` on `network`, driving a motor with `motor`
    (`MotorParams`: k_t, k_e, n, R_ohm for the current loop of CST)."""

    OVERCURRENT_TRIP_FACTOR = 1.5
    TWIN_SERIAL_BASE = 0x7F000000  # the twins' serial numbers: base + node ID

    def __init__(self, network: VirtualTimeNetwork, node_id: int, axis: str, motor: MotorParams):
        self.network, self.node_id, self.axis, self.motor = network, node_id, axis, motor
        self.od = canopen.import_od(str(files.path("amplifier.eds")), node_id)
        self.node = canopen.LocalNode(node_id, self.od)
        network.add_node(self.node)
        self.node.add_read_callback(self._on_read)
        self.node.add_write_callback(self._on_write)
        network.subscribe(0, self._on_nmt)
        self.pdo_mapping = "configurable"
        self.state = cia402.NOT_READY
        self.muted = False
        self.bad_rpdos = 0
        self.current_A = 0.0
        self.applied_V = 0.0
        self.trajectory: HermiteSegment | None = None
        self._pending_fault: int | None = None
        self._pending_bus_off = False
        self.output_offset_V = 0.0  # fault injection (axis-limit): the output stage adds this
        self.slow_enable = False  # quirk: enable operation completes at the next SYNC
        self._enable_pending = False
        self._pending_sto = False
        self._consumer_cob_id: int | None = None
        self._rpdo_subscribed: int | None = None
        self._reset_application()
        self._reset_communication()

    def __repr__(self) -> str:
        return f"VirtualAmplifier(node {self.node_id}, {self.axis}, {self.state})"

    # --- resets and boot ----------------------------------------------------------------------
    def _reset_application(self) -> None:
        od = self.od
        self.mode = od[0x6060].default
        self.target_mV = self.target_torque_permille = 0
        self.target_position_rad = self.velocity_offset_rad_s = 0.0
        self._staged_targets: dict[int, int] = {}
        self._hold_position = False
        self.rated_torque_mNm = od[0x6076].default
        self.voltage_limit_V = od[0x2002].default * 1e-3
        self.current_limit_A = od[0x2003].default * 1e-3
        self.abort_option = od[0x6007].default
        self.error_code = self.error_register = 0
        self._last_controlword = 0
        self._limited = False
        self.state = cia402.NOT_READY

    def _reset_communication(self) -> None:
        self.node.data_store = {i: v for i, v in self.node.data_store.items() if not 0x1000 <= i < 0x2000}
        self._rpdo = self._load_pdo(0x1400)
        self._tpdo = self._load_pdo(0x1800)
        self._subscribe_rpdo()
        self.rpdo_timeout_cycles = 0
        self._since_rpdo: int | None = None
        self._pending_rpdo: list | None = None
        self._rpdo_received = False
        self._consumer_cycles = 0
        self._since_bench_heartbeat: int | None = None
        if self._consumer_cob_id is not None:
            self.network.unsubscribe(self._consumer_cob_id, self._on_bench_heartbeat)
            self._consumer_cob_id = None

    def boot(self) -> None:
        """Power-on / reset: boot-up message, PRE-OPERATIONAL, CiA 402 SWITCH ON DISABLED."""
        self.node.nmt.stop_heartbeat()
        self.node.nmt.send_command(0x82)  # INITIALISING: sends the boot-up message
        self.node.nmt.send_command(0x80)  # PRE-OPERATIONAL: starts the 0x1017 heartbeat
        if self.state == cia402.NOT_READY:
            self.state = cia402.SWITCH_ON_DISABLED

    def _on_nmt(self, can_id, data, timestamp) -> None:
        if len(data) != 2:  # not an NMT command (CiA 301: command, node ID)
            return
        command, node_id = data[0], data[1]
        if self.muted or node_id not in (0, self.node_id) or command not in (0x81, 0x82):
            return
        if command == 0x81:
            self.node.data_store = {}
            self._reset_application()
        self._reset_communication()
        self.boot()

    # --- object dictionary access -------------------------------------------------------------
    @property
    def statusword(self) -> int:
        limit = cia402.SW_INTERNAL_LIMIT if self._limited else 0
        return _STATUS[self.state] | cia402.SW_REMOTE | limit

    def _var(self, index: int, subindex: int) -> ODVariable:
        obj = self.od[index]
        return obj if isinstance(obj, ODVariable) else obj[subindex]

    def _value(self, index: int, subindex: int):
        """An object's value as an SDO read would show it."""
        return self._var(index, subindex).decode_raw(self.node.get_data(index, subindex))

    def _live(self, index: int):
        """The value of an object the drive computes (None for a stored one)."""
        if index == 0x6041:
            return self.statusword
        if index == 0x2001:
            return int(round(self.current_A * 1000))
        return {0x6061: self.mode, 0x603F: self.error_code, 0x1001: self.error_register}.get(index)

    def _tpdo_value(self, index: int, subindex: int):
        live = self._live(index)
        return self._value(index, subindex) if live is None else live

    def _on_read(self, index, subindex, od):
        if index in (0x1600, 0x1A00) and self.pdo_mapping == "ignores-writes":
            return od.default
        if index == 0x1018 and subindex == 4:
            return self.TWIN_SERIAL_BASE + self.node_id
        if index == 0x100A:
            return f"arssp-hil {__version__} twin"
        return self._live(index)

    def _on_write(self, index, subindex, od, data) -> None:
        value = od.decode_raw(data)
        if index in _MAP_OF:
            self._write_pdo_parameter(index, subindex, value)
        elif index in (0x1600, 0x1A00):
            self._write_mapping(index, subindex, value)
        elif index in _TARGETS:
            self._staged_targets[index] = value
        elif index == 0x2010:
            self.rpdo_timeout_cycles = round(value * 1e-3 / self.network.dt_s)
        elif index == 0x1016 and subindex == 1:
            self._set_consumer((value >> 16) & 0x7F, value & 0xFFFF)
        else:
            self._set_object(index, value)

    def _set_object(self, index: int, value: int) -> None:
        """A drive object written by SDO or applied from an RPDO at SYNC."""
        if index == 0x6040:
            self._controlword(value)
        elif index == 0x6060:
            if value not in _MODES:
                raise SdoAbortedError(SDO_ABORT_VALUE_RANGE)
            if value == cia402.MODE_CYCLIC_SYNC_POSITION != self.mode:
                self._enter_position_control()
            self.mode = value
        elif index == 0x2000:
            self.target_mV = value
        elif index == 0x6071:
            self.target_torque_permille = value
        elif index == 0x6076:
            self.rated_torque_mNm = value
        elif index == 0x2002:
            self.voltage_limit_V = value * 1e-3
        elif index == 0x2003:
            self.current_limit_A = value * 1e-3
        elif index == 0x6007:
            self.abort_option = value

    def _enter_position_control(self) -> None:
        """Entering OPERATION ENABLED or CSP: targets from before are void; hold the actual position
        until the first new one."""
        self._staged_targets.clear()
        self._hold_position = True

    def _set_consumer(self, node_id: int, time_ms: int) -> None:
        if self._consumer_cob_id is not None:
            self.network.unsubscribe(self._consumer_cob_id, self._on_bench_heartbeat)
            self._consumer_cob_id = None
        self._since_bench_heartbeat = None
        self._consumer_cycles = round(time_ms * 1e-3 / self.network.dt_s)
        if node_id and time_ms:
            self._consumer_cob_id = 0x700 + node_id
            self.network.subscribe(self._consumer_cob_id, self._on_bench_heartbeat)

    def _on_bench_heartbeat(self, can_id, data, timestamp) -> None:
        self._since_bench_heartbeat = 0

    # --- PDO communication and mapping (CiA 301) ----------------------------------------------
    def _load_pdo(self, comm_index: int, cob_id: int | None = None) -> _Pdo:
        """The PDO of `comm_index` as its objects now say (`cob_id`: the value being written)."""
        map_index = _MAP_OF[comm_index]
        if cob_id is None:
            cob_id = self._value(comm_index, 1)
        objects = []
        for sub in range(1, self._value(map_index, 0) + 1):
            entry = self._value(map_index, sub)
            objects.append((entry >> 16, (entry >> 8) & 0xFF))
        fmt = "".join(ODVariable.STRUCT_TYPES[self._var(i, s).data_type].format.lstrip("<")
                      for i, s in objects)
        return _Pdo(cob_id, tuple(objects), struct.Struct("<" + fmt))

    def _subscribe_rpdo(self) -> None:
        can_id = self._rpdo.cob_id & 0x7FF
        if can_id != self._rpdo_subscribed:
            if self._rpdo_subscribed is not None:
                self.network.unsubscribe(self._rpdo_subscribed, self._on_rpdo)
            self.network.subscribe(can_id, self._on_rpdo)
            self._rpdo_subscribed = can_id

    def _write_pdo_parameter(self, comm_index: int, subindex: int, value: int) -> None:
        pdo = self._rpdo if comm_index == 0x1400 else self._tpdo
        if subindex == 2 and value != SYNCHRONOUS:
            raise SdoAbortedError(SDO_ABORT_VALUE_RANGE)  # this drive only does synchronous PDOs
        if subindex != 1:
            return
        if pdo.valid and not value & PDO_INVALID and value != pdo.cob_id:
            raise SdoAbortedError(SDO_ABORT_VALUE_RANGE)  # CiA 301: invalidate before changing it
        pdo = self._load_pdo(comm_index, value)
        if comm_index == 0x1400:
            self._rpdo = pdo
            self._subscribe_rpdo()
        else:
            self._tpdo = pdo

    def _write_mapping(self, map_index: int, subindex: int, value: int) -> None:
        if self.pdo_mapping == "read-only":
            raise SdoAbortedError(SDO_ABORT_READ_ONLY)
        if self.pdo_mapping == "ignores-writes":
            return
        comm_index = 0x1400 if map_index == 0x1600 else 0x1800
        if not self._value(comm_index, 1) & PDO_INVALID:
            raise SdoAbortedError(SDO_ABORT_DEVICE_STATE)
        if subindex == 0:
            entries = [self._value(map_index, sub) for sub in range(1, value + 1)
                       if sub in self.od[map_index]]
            if len(entries) != value or 0 in entries or sum(e & 0xFF for e in entries) > 64:
                raise SdoAbortedError(SDO_ABORT_PDO_LENGTH)
        elif self._value(map_index, 0) != 0:
            raise SdoAbortedError(SDO_ABORT_DEVICE_STATE)
        elif value:
            self._check_entry(map_index == 0x1600, value)

    def _check_entry(self, receive: bool, entry: int) -> None:
        index, subindex, bits = entry >> 16, (entry >> 8) & 0xFF, entry & 0xFF
        if index not in self.od:
            raise SdoAbortedError(SDO_ABORT_NO_OBJECT)
        obj = self.od[index]
        if subindex != 0 if isinstance(obj, ODVariable) else subindex not in obj:
            raise SdoAbortedError(SDO_ABORT_NOT_MAPPABLE)
        var = self._var(index, subindex)
        if (not var.pdo_mappable or bits != len(var)
                or var.access_type not in (_RX_ACCESS if receive else _TX_ACCESS)):
            raise SdoAbortedError(SDO_ABORT_NOT_MAPPABLE)

    def _on_rpdo(self, can_id, data, timestamp) -> None:
        if self.muted or self.node.nmt.state != OPERATIONAL or not self._rpdo.valid:
            return
        if len(data) != self._rpdo.layout.size:
            self.bad_rpdos += 1
            return
        staged, pending = self._staged_targets, []
        for (index, _), value in zip(self._rpdo.objects, self._rpdo.layout.unpack(data)):
            if index in _TARGETS:
                staged[index] = value
            else:
                pending.append((index, value))
        self._pending_rpdo = pending
        self._rpdo_received = True

    def _apply_rpdo(self) -> bool:
        """At SYNC: apply the RPDO received since the last one (controlword first); was there one?"""
        received, self._rpdo_received = self._rpdo_received, False
        pending, self._pending_rpdo = self._pending_rpdo, None
        if not pending:  # none, or only targets (CSP: staged on receipt)
            return received
        for index, value in sorted(pending, key=lambda item: item[0] != 0x6040):
            try:
                self._set_object(index, value)
            except SdoAbortedError:  # e.g. an invalid mode of operation mapped into the RPDO
                self.bad_rpdos += 1
        return received

    # --- CiA 402 ------------------------------------------------------------------------------
    def _controlword(self, controlword: int) -> None:
        rising_reset = controlword & 0x80 and not self._last_controlword & 0x80
        self._last_controlword = controlword
        self._enable_pending = False
        if self.state == cia402.FAULT:
            if rising_reset:
                self.state = cia402.SWITCH_ON_DISABLED
                self.error_code = self.error_register = 0
                self.node.emcy.reset()
            return
        new = _TRANSITIONS.get((self.state, _command(controlword)))
        if new == cia402.OPERATION_ENABLED and self.state != new and self.slow_enable:
            self._enable_pending = True
            return
        self._enter(new)

    def _enter(self, new: str | None) -> None:
        if new is not None:
            if new == cia402.OPERATION_ENABLED and self.state != new:
                self._since_rpdo = None
                self._enter_position_control()
            self.state = new

    def _fault(self, code: int, emcy: bool = True) -> None:
        self.state = cia402.FAULT_REACTION_ACTIVE
        self.error_code = code
        self.error_register = _ERROR_REGISTER.get(code >> 12, 0x01)
        if emcy:
            self.node.emcy.send(code, self.error_register)
        log.info("%r: fault 0x%04X", self, code)

    def _abort_connection(self, code: int) -> None:
        """Communication lost (RPDO timeout, bench heartbeat): EMCY, then the 0x6007 reaction."""
        self.node.emcy.send(code, 0x11)
        self._connection_lost(code)

    def _connection_lost(self, code: int, emcy: bool = True) -> None:
        """The 0x6007 abort-connection reaction: 1 fault, 2 disable voltage, 3 quick stop."""
        self.error_code = code
        if self.abort_option == 1:
            self._fault(code, emcy)
        elif self.abort_option == 2 and self.state in (_R, _O, _E, _Q):
            self.state = cia402.SWITCH_ON_DISABLED
        elif self.abort_option == 3 and self.state == cia402.OPERATION_ENABLED:
            self.state = cia402.QUICK_STOP_ACTIVE

    def inject_fault(self, kind: str) -> None:
        """`overcurrent`, `overvoltage`, `overtemperature` (EMCY + FAULT at the next SYNC), `sto`
        (SWITCH ON DISABLED at the next SYNC, no EMCY),
        `mute` (stops answering anything at once, like a powered-off node) or `bus-off` (its CAN
        controller leaves the bus: silent like mute, and at the next SYNC the drive applies its
        0x6007 communication-loss reaction with error code 0x8140; no EMCY can go out)."""
        if kind in ("mute", "bus-off"):
            self.muted = True
            del self.network[self.node_id]
            self.node.nmt.stop_heartbeat()
            self._pending_bus_off = kind == "bus-off"
        elif kind == "sto":
            self._pending_sto = True
        elif kind in EMCY_CODES:
            self._pending_fault = EMCY_CODES[kind]
        else:
            raise ValueError(f"unknown amplifier fault kind {kind!r}; expected mute, sto or one of "
                             f"{sorted(EMCY_CODES)}")

    # --- one SYNC period ----------------------------------------------------------------------
    def begin_cycle(self, t_s: float, position_rad: float, rate_rad_s: float) -> float:
        """At SYNC (plant time `t_s`, the axis at `position_rad`, `rate_rad_s`): apply the last
        RPDO, run the monitors; the voltage to apply this period, and `trajectory` (a
        `HermiteSegment` while OPERATION ENABLED in CSP, else None)."""
        self.trajectory = None
        if self.muted:
            if self._pending_bus_off:
                self._pending_bus_off = False
                self._connection_lost(0x8140, emcy=False)
            self.applied_V = 0.0
            return 0.0
        if self.state == cia402.FAULT_REACTION_ACTIVE:
            self.state = cia402.FAULT
        if self._pending_fault is not None:
            self._fault(self._pending_fault)
            self._pending_fault = None
        if self._pending_sto:
            self._pending_sto = False
            if self.state in (_R, _O, _E, _Q):
                self.state = cia402.SWITCH_ON_DISABLED
        if self._enable_pending:
            self._enable_pending = False
            self._enter(_TRANSITIONS.get((self.state, "enable")))
        received = self._apply_rpdo()
        if self.state == cia402.OPERATION_ENABLED and self.rpdo_timeout_cycles:
            if received:
                self._since_rpdo = 0
            elif self._since_rpdo is not None:
                self._since_rpdo += 1
                if self._since_rpdo >= self.rpdo_timeout_cycles:
                    self._since_rpdo = None
                    self._abort_connection(0x8250)
        if self._since_bench_heartbeat is not None:
            self._since_bench_heartbeat += 1
            if self._since_bench_heartbeat > self._consumer_cycles:
                self._since_bench_heartbeat = None
                self._abort_connection(0x8130)
        self.trajectory = self._position_segment(t_s, position_rad, rate_rad_s)
        self.applied_V = self._output_V(rate_rad_s)
        return self.applied_V

    def _position_segment(self, t_s: float, position_rad: float, rate_rad_s: float):
        if self.state != cia402.OPERATION_ENABLED or self.mode != cia402.MODE_CYCLIC_SYNC_POSITION:
            return None   # targets received meanwhile are voided on entering (`_enter_position_control`)
        staged, self._staged_targets = self._staged_targets, {}
        if self._hold_position:
            self._hold_position = False
            self.target_position_rad, self.velocity_offset_rad_s = position_rad, 0.0
        if 0x607A in staged:
            self.target_position_rad = staged[0x607A] * 1e-6
        if 0x60B1 in staged:
            self.velocity_offset_rad_s = staged[0x60B1] * 1e-6
        return HermiteSegment(t_s, self.network.dt_s, position_rad, rate_rad_s,
                              self.target_position_rad, self.velocity_offset_rad_s)

    def _output_V(self, rate_rad_s: float) -> float:
        self._limited = False
        if self.state != cia402.OPERATION_ENABLED:
            return 0.0
        if self.mode == cia402.MODE_VOLTAGE:
            u = self.target_mV * 1e-3
        elif self.mode == cia402.MODE_CYCLIC_SYNC_TORQUE:
            m = self.motor
            torque_Nm = self.target_torque_permille * 1e-3 * self.rated_torque_mNm * 1e-3
            u = m.R_ohm * torque_Nm / m.k_t + m.k_e * m.n * rate_rad_s
        else:
            return 0.0
        u += self.output_offset_V
        limit = self.voltage_limit_V
        self._limited = abs(u) > limit
        return max(-limit, min(limit, u))

    def end_cycle(self, current_A: float, send=None) -> None:
        """After the plant step: current monitor, then TPDO1 (as mapped: statusword, actual
        current), through `send((cob_id, data))` when given (the rig's link faults), else straight
        onto the network."""
        if self.muted:
            return
        self.current_A = current_A
        if abs(current_A) > self.current_limit_A:
            self._limited = True
            if (self.state == cia402.OPERATION_ENABLED
                    and abs(current_A) > self.OVERCURRENT_TRIP_FACTOR * self.current_limit_A):
                self._fault(EMCY_CODES["overcurrent"])
        tpdo = self._tpdo
        if self.node.nmt.state == OPERATIONAL and tpdo.valid:
            frame = (tpdo.cob_id & 0x7FF,
                     tpdo.layout.pack(*(self._tpdo_value(i, sub) for i, sub in tpdo.objects)))
            if send is None:
                self.network.send_message(*frame)
            else:
                send(frame)
