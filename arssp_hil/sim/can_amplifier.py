"""Virtual CiA 402 axis amplifier: a canopen `LocalNode` from `amplifier.eds` plus the drive logic.

Behaviour (what a bench engineer can rely on; all timing in SYNC periods, never the wall clock):
- NMT: boots to PRE-OPERATIONAL with a boot-up message; NMT reset node / reset communication reboot
  it (reset node also restores the application objects; both restore the EDS PDO mappings). PDOs
  only in OPERATIONAL.
- PDOs (CiA 301): RPDO1 and TPDO1 as written into the twin's own object dictionary, changed only by
  the CiA 301 procedure (`cia301_pdo.py`); `pdo_mapping` models drives that do not let the bench
  choose ("read-only", "ignores-writes").
- CiA 402 state machine (`cia402_state_machine.py`) on controlword writes, by SDO (applied at once)
  or RPDO1 (synchronous, transmission type 1: applied at the next SYNC, like the demand it carries).
  Statusword per CiA 402 plus bit 4 voltage enabled, bit 9 remote, bit 11 internal limit (voltage
  clamped or current above the 0x2003 limit). QUICK STOP ACTIVE outputs 0 V at once and stays there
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
     from its position and rate at that SYNC to (target, velocity offset) — `trajectory`
     (`hermite_segment.py`), which the rig prescribes to the plant. A target counts only at a SYNC
     where the drive is OPERATION ENABLED in CSP and only if it came after the drive entered that:
     on entering it the drive drops older targets and holds its actual position until the first new
     one; a SYNC without a new target re-applies the last.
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

import canopen
from canopen.sdo import SdoAbortedError

from arssp_hil import __version__
from arssp_hil.drivers import can_cia402 as cia402
from arssp_hil.drivers import files
from arssp_hil.model.motor import MotorParams

from .can_network import VirtualTimeNetwork
from .cia301_pdo import SDO_ABORT_VALUE_RANGE, PdoMappings, stored_value
from .cia402_state_machine import STATUSWORD, command_of, next_state
from .hermite_segment import HermiteSegment

log = logging.getLogger(__name__)

OPERATIONAL = "OPERATIONAL"
_MODES = (0, cia402.MODE_VOLTAGE, cia402.MODE_CYCLIC_SYNC_TORQUE, cia402.MODE_CYCLIC_SYNC_POSITION)
_TARGETS = (0x607A, 0x60B1)

EMCY_CODES = {"overcurrent": 0x2310, "overvoltage": 0x3210, "overtemperature": 0x4310}
_ERROR_REGISTER = {0x2: 0x03, 0x3: 0x05, 0x4: 0x09, 0x8: 0x11}  # generic | current/voltage/temp/comm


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
        self.pdos = PdoMappings(self.node)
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
        self.pdos.reload()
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
        return STATUSWORD[self.state] | cia402.SW_REMOTE | limit

    @property
    def pdo_mapping(self) -> str:
        """How the drive takes PDO mapping writes: "configurable", "read-only" or "ignores-writes"."""
        return self.pdos.behaviour

    @pdo_mapping.setter
    def pdo_mapping(self, behaviour: str) -> None:
        self.pdos.behaviour = behaviour

    def _live(self, index: int):
        """The value of an object the drive computes (None for a stored one)."""
        if index == 0x6041:
            return self.statusword
        if index == 0x2001:
            return int(round(self.current_A * 1000))
        return {0x6061: self.mode, 0x603F: self.error_code, 0x1001: self.error_register}.get(index)

    def _tpdo_value(self, index: int, subindex: int):
        live = self._live(index)
        return stored_value(self.node, index, subindex) if live is None else live

    def _on_read(self, index, subindex, od):
        shown = self.pdos.read(index, od)
        if shown is not None:
            return shown
        if index == 0x1018 and subindex == 4:
            return self.TWIN_SERIAL_BASE + self.node_id
        if index == 0x100A:
            return f"arssp-hil {__version__} twin"
        return self._live(index)

    def _on_write(self, index, subindex, od, data) -> None:
        value = od.decode_raw(data)
        if self.pdos.write(index, subindex, value):
            self._subscribe_rpdo()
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

    # --- PDOs ---------------------------------------------------------------------------------
    def _subscribe_rpdo(self) -> None:
        can_id = self.pdos.rpdo.can_id
        if can_id != self._rpdo_subscribed:
            if self._rpdo_subscribed is not None:
                self.network.unsubscribe(self._rpdo_subscribed, self._on_rpdo)
            self.network.subscribe(can_id, self._on_rpdo)
            self._rpdo_subscribed = can_id

    def _on_rpdo(self, can_id, data, timestamp) -> None:
        rpdo = self.pdos.rpdo
        if self.muted or self.node.nmt.state != OPERATIONAL or not rpdo.valid:
            return
        values = rpdo.decode(data)
        if values is None:
            self.bad_rpdos += 1
            return
        staged, pending = self._staged_targets, []
        for index, value in values:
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
        new = next_state(self.state, command_of(controlword))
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
        elif self.abort_option == 2:
            self._enter(next_state(self.state, "disable_voltage"))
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
            self._enter(next_state(self.state, "disable_voltage"))
        if self._enable_pending:
            self._enable_pending = False
            self._enter(next_state(self.state, "enable"))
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
        tpdo = self.pdos.tpdo
        if self.node.nmt.state == OPERATIONAL and tpdo.valid:
            frame = (tpdo.can_id, tpdo.encode([self._tpdo_value(i, sub) for i, sub in tpdo.objects]))
            if send is None:
                self.network.send_message(*frame)
            else:
                send(frame)
