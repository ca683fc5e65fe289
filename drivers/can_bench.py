"""`BenchCan`: the runtime's one object for both CAN channels (SPEC §4–5).

Per cycle the runtime calls `sync()` (SYNC with counter on both channels, the bench heartbeat when
due), `collect(cycle, timeout_s)` (reads the buses in the caller's thread until the cycle's three
TPDO1s and three board frames are in, or its own deadline has passed) and `send_voltages(u_V,
targets)` (three RPDO1s, applied by the amplifiers at the next SYNC).

Who reads the buses (drivers/can_channel.py): from `open()` through `start()` (NMT, SDO, PDO
mapping) a reader thread (or, on the in-process rig's synchronous bus, the sender's thread) serves
canopen's blocking SDO client. The first `sync()` takes both channels: from then the control loop's
thread is the only reader — `collect` reads each bus itself (`CanChannel.read`), the cycle's frames
decoded by their routes and every other frame (EMCY, heartbeat, SDO, NMT) handed to the same
handlers (canopen's `Network.notify`) the reader thread uses, then whatever else is already queued
(nothing waits for the next cycle's read). On the in-process rig's synchronous bus the twins answer
inside the bench's own SYNC send, so the cycle's frames reach the same handlers in the loop's thread
before `sync()` returns and `collect` has nothing to read. Anything canopen sends — the drivers'
SDO, NMT and boot (quick stop, disable, state on the way out, a diagnostic read between cycles), or
a script's own SDO — first hands the channel back to a reader (`CanopenNetwork`); the next `sync()`
takes it again.

Modes per axis: the axes named in `csp_axes` run cyclic synchronous position (their RPDO carries
the target for the end of the coming period), the others the profile's `devices.amplifiers.mode`
(default by each drive's object map, `can_object_map`):
`voltage` (the law's voltage as is) or `cst` (the voltage turned into the motor torque the static
motor law gives at the axis rate measured by the encoders, `motor_torque_Nm`, in ‰ of the drive's
rated torque; the motor constants are the caller's, `motors`: the controllers' model of the motors).

Faults: EMCY frames are collected wherever they are read; `collect` raises the first not yet raised
as a typed `AmplifierFault` (naming node and axis), then what the drive watch finds in the cycle's
statuswords and the drives' heartbeats (`DriveStateFault`, drivers/can_drive_watch.py); the caller
then calls `safe_stop()` (drivers/can_safe_state.py: every drive `start()` touched, also after a
start-up that failed part way; `close()` does it for any still pending). A bus error
raises `CanBusError` from `collect`. ENOBUFS while sending SYNC, heartbeat or
RPDOs is counted (`counters["tx_overruns"]`) and logged, not raised: the lost frame shows up as a
missing frame or trips the amplifier's RPDO timeout, which the supervisor sees.

The bench's own heartbeat (node `BENCH_NODE_ID`): with `heartbeat_clock="wall"` (devices that keep
wall time: the rig, `sim serve --clock wall`) a thread sends it every `bench_heartbeat_ms` on the
monotonic clock from `open()` to `close()`, whatever the loop does (`can_heartbeat.py`); with
`"sync"` (devices that count SYNCs, like the in-process twins) it goes out at start-up before the
drives are enabled and then every `bench_heartbeat_ms` worth of cycles from `sync()`. With
`bench_time_log` (in-process lockstep) the CAN log stamps every frame with the bench's time, cycle ×
period, not the wall clock.
"""

import logging
import math
import time
from functools import partial
from typing import NamedTuple, Protocol

import can
import numpy as np

from arssp_hil import AXES
from arssp_hil.errors import BenchError, DeviceError, ProtocolViolation, SafetyTrip, UsageError

from . import can_cia402 as cia402
from .can_amplifier import NMT_START, AmplifierDriver, mode_pdo_bytes
from .can_channel import CanChannel, CanopenNetwork, CanRecorder, bus_key, profile_channel
from .can_drive_watch import DriveWatch
from .can_errors import AmplifierFault, TxBufferFull
from .can_heartbeat import HeartbeatProducer
from .can_load import check_bus_load
from .can_safe_state import SafeState, SafeStopReport
from .can_object_map import DEFAULT_MODE, SYNC_COUNTER_OVERFLOW, DriveSettings
from .can_sensor_boards import SYNC_COB_ID, BoardSample, SensorBoardDriver, reading_signs

log = logging.getLogger(__name__)

_CANOPEN_FUNCTIONS = {0x000, 0x080, 0x180, 0x200, 0x580, 0x600, 0x700}


class CycleSample(NamedTuple):  # a NamedTuple: built every cycle, 3x cheaper than a dataclass
    """What arrived for one cycle; NaN (or 0 for statusword) where `missing` names the source."""

    cycle: int
    encoder_rad: np.ndarray
    gyro_rad_s: np.ndarray
    current_A: np.ndarray
    statusword: np.ndarray
    missing: tuple[str, ...]
    flags: tuple[str, ...]


class MotorConstants(Protocol):
    """An axis's motor and gear as the CST conversion needs them (e.g. the controllers' `AxisNominal`)."""

    n: float
    k_t: float
    k_e: float
    R_ohm: float


def motor_torque_Nm(motor: MotorConstants, u_V: float, rate_rad_s: float) -> float:
    """The motor torque voltage `u_V` gives at axis rate `rate_rad_s` by the static motor law
    (SPEC §2, L = 0): k_t (u − k_e n θ')/R — the CST demand equivalent to that voltage."""
    return motor.k_t * (u_V - motor.k_e * motor.n * rate_rad_s) / motor.R_ohm


def sync_counter(cycle: int) -> int:
    """The SYNC counter byte of cycle `cycle` (1..240, CiA 301 0x1019 = 240)."""
    return (cycle - 1) % 240 + 1


class BenchCan:
    """Both CAN channels of the bench, built from profile `data` (its `devices` section); the
    amplifiers of `csp_axes` (axis names) run cyclic synchronous position, the others the
    profile's `devices.amplifiers.mode`; `motors` (three `MotorConstants` in axis order) turn the
    voltages of CST axes into torques, required when there are any."""

    BENCH_NODE_ID = 0x7F

    def __init__(self, data: dict, *, motors=None, log_path=None, log_format: str = "candump", csp_axes=(),
                 bench_time_log: bool = False, heartbeat_clock: str = "sync"):
        unknown = sorted(set(csp_axes) - set(AXES))
        if unknown:
            raise UsageError(f"BenchCan csp_axes: unknown axes {unknown}; known: {', '.join(AXES)}")
        dev = data["devices"]
        self._amp_cfg = dev["amplifiers"]
        self.drive_settings = [DriveSettings.from_profile(data, axis) for axis in AXES]
        self.modes = tuple(
            cia402.MODE_CYCLIC_SYNC_POSITION if axis in csp_axes
            else cia402.MODES[self._amp_cfg.get("mode", DEFAULT_MODE[s.object_map.name])]
            for axis, s in zip(AXES, self.drive_settings))
        self.loads = check_bus_load(data, [mode_pdo_bytes(m, s.object_map)
                                           for m, s in zip(self.modes, self.drive_settings)])
        self._csp = [i for i, m in enumerate(self.modes) if m == cia402.MODE_CYCLIC_SYNC_POSITION]
        self._cst = cia402.MODE_CYCLIC_SYNC_TORQUE in self.modes
        if self._cst and motors is None:
            cst = ", ".join(axis for axis, m in zip(AXES, self.modes) if m == cia402.MODE_CYCLIC_SYNC_TORQUE)
            raise TypeError(f"BenchCan: {cst} run in CST: pass motors=(the three axes' MotorConstants)")
        self._motors = list(motors) if self._cst else []
        self.dt_s = float(data["sample_time_s"])
        self._can_cfg = dev["can"]
        self._board_ids = {axis: int(dev["sensor_boards"]["board_ids"][axis]) for axis in AXES}
        self._reading_signs = reading_signs(dev["sensor_boards"])
        self._voltage_limits_V = [float(data["axes"][axis]["voltage_limit_V"]) for axis in AXES]
        self.frame_deadline_s = float(dev["sensor_boards"]["frame_deadline_ms"]) * 1e-3
        self._heartbeat_cycles = max(1, round(float(self._amp_cfg["bench_heartbeat_ms"]) * 1e-3
                                              / self.dt_s))
        self.log_path = log_path
        self.log_format = log_format
        self.bench_time_log = bench_time_log
        self.heartbeat_clock = heartbeat_clock
        self.heartbeat: HeartbeatProducer | None = None  # the wall-clock heartbeat's thread
        self.recorder: CanRecorder | None = None
        self.actuators: CanChannel | None = None
        self.sensors: CanChannel | None = None
        self.amplifiers: list[AmplifierDriver] = []
        self.boards: SensorBoardDriver | None = None
        self.cycle = 0
        self._raised = [0, 0, 0]
        self.missed_cycles = self.missed_frames = self.stale_frames = 0
        self.tpdo_violations = 0
        self.encoder_rate_rad_s = np.zeros(3)  # axis rates from the encoder angles (CST conversion)
        self._earlier_encoder = (np.full(3, np.nan), np.full(3, np.nan))  # cycles k-1, k-2
        self._last_encoder_cycle = 0
        self._identities: dict | None = None
        self.safe_state = SafeState()
        self._notes: list[str] = []  # the bench's own (`notes` adds the drives')
        self.watch = DriveWatch(self.dt_s, float(self._amp_cfg["heartbeat_ms"]) * 1e-3)
        self._new_slot(0)

    # --- set-up ---------------------------------------------------------------------------------
    def open(self) -> "BenchCan":
        """Open both channels (one if the profile puts both roles on one bus) and the drivers."""
        if self.log_path is not None:
            self.recorder = CanRecorder(self.log_path, clock=(lambda: self.cycle * self.dt_s)
                                        if self.bench_time_log else None, fmt=self.log_format)
        act, sen = self._can_cfg["actuators"], self._can_cfg["sensors"]
        shared = bus_key(act) == bus_key(sen)
        self.actuators = profile_channel("actuators+sensors" if shared else "actuators", act,
                                         recorder=self.recorder).open()
        self.sensors = self.actuators if shared else profile_channel(
            "sensors", sen, recorder=self.recorder).open()
        network = CanopenNetwork(self.actuators)
        self.amplifiers = []
        for i, axis in enumerate(AXES):
            amp = AmplifierDriver(network, self.actuators, int(self._amp_cfg["node_ids"][axis]), axis,
                                  self.modes[i], self.drive_settings[i])
            amp.BOOT_TIMEOUT_S = float(self._amp_cfg.get("boot_timeout_s", amp.BOOT_TIMEOUT_S))
            self.actuators.subscribe(amp.tpdo_cob_id, partial(self._on_tpdo, i))
            self.amplifiers.append(amp)
        foreign = ((lambda can_id: (can_id & 0x780) in _CANOPEN_FUNCTIONS) if shared
                   else (lambda can_id: can_id == SYNC_COB_ID))
        self.boards = SensorBoardDriver(self.sensors, self._board_ids, self._on_board, foreign,
                                        signs=self._reading_signs)
        reads = ([(self.actuators, (0, 6))] if shared  # (channel, the slice of _have it fills)
                 else [(self.actuators, (0, 3)), (self.sensors, (3, 6))])
        # a synchronous bus has dispatched its frames inside the cycle's sends: nothing to read
        self._reads = [(channel, part) for channel, part in reads if not channel.synchronous]
        self._syncs = [(channel, self._sync_frame(counter=True))
                       for channel in self._channels()]  # one SYNC frame per channel, its counter set each cycle
        self._heartbeat = can.Message(arbitration_id=0x700 + self.BENCH_NODE_ID, data=b"\x05", is_extended_id=False)
        if self.heartbeat_clock == "wall":
            self.heartbeat = HeartbeatProducer(self.actuators, self.BENCH_NODE_ID,
                                               float(self._amp_cfg["bench_heartbeat_ms"]) * 1e-3).start()
        return self

    def start(self) -> None:
        """Bring the amplifiers up, enabling last: each is registered with `safe_state` before the
        bench first talks to it and booted; then the dry run (`check_objects`, the run's mode) on
        every drive — any object missing or wrong on any drive refuses the start-up (`DeviceError`
        naming all of them, nothing written); then each is configured (SDO, heartbeat consumer
        0x1016 of the bench, PDO mapping of its mode); then every identity is read, the bench
        heartbeat is sent (arming the drives' consumers; the wall-clock one runs from `open()`), NMT
        OPERATIONAL, and each drive is enabled, the heartbeat sent again before each — the last step
        before the first SYNC. What was skipped or clamped is in `notes`."""
        cfg = self._amp_cfg
        for amp in self.amplifiers:
            self.safe_state.touch(amp)
            amp.boot()
        overflow = self._check_drives()
        for i, amp in enumerate(self.amplifiers):
            amp.configure(heartbeat_ms=int(cfg["heartbeat_ms"]), bench_node_id=self.BENCH_NODE_ID,
                          bench_heartbeat_ms=int(cfg["bench_heartbeat_ms"]),
                          rpdo_timeout_ms=int(cfg["rpdo_timeout_ms"]),
                          voltage_limit_V=self._voltage_limits_V[i],
                          current_limit_A=float(cfg["current_limit_A"]), sync_counter_overflow=overflow)
        self._identities = self._read_identities()
        self._start_up_heartbeat()
        for amp in self.amplifiers:
            amp.nmt(NMT_START)
        for amp in self.amplifiers:
            self._start_up_heartbeat()
            amp.enable()
        self._start_up_heartbeat()
        self.watch.arm(self.amplifiers)

    def _check_drives(self) -> int:
        """The dry run on every drive, all problems in one `DeviceError`; the SYNC counter overflow
        the drives get: 240, or 0 with the actuators' SYNC sent without its counter when a drive
        lacks 0x1019 (refused where the sensor boards, which need the counter, share its channel)."""
        problems = [f"amplifier node {amp.node_id} ({amp.axis}) {problem}"
                    for amp in self.amplifiers for problem in amp.check_objects()]
        counterless = [amp for amp in self.amplifiers if 0x1019 in amp.absent_optional]
        if counterless and self.actuators is self.sensors:
            problems += [f"amplifier node {amp.node_id} ({amp.axis}) 0x1019:0 (SYNC counter overflow): "
                         f"absent, and the sensor boards on its channel need the SYNC counter (put them "
                         f"on a channel of their own)" for amp in counterless]
        if problems:
            raise DeviceError(f"the drives lack what the run needs ({len(problems)} objects missing or wrong; "
                              f"nothing was enabled; `arssp-hil devices check` lists them too): "
                              + "; ".join(problems))
        if not counterless:
            return SYNC_COUNTER_OVERFLOW
        self._syncs = [(channel, self._sync_frame(counter=channel is not self.actuators))
                       for channel, _ in self._syncs]
        self._notes.append(f"SYNC on the actuators channel without a counter (DLC 0): "
                          f"{', '.join(amp.axis for amp in counterless)} "
                          f"{'lacks' if len(counterless) == 1 else 'lack'} 0x1019, the others get counter "
                          f"overflow 0")
        return 0

    @staticmethod
    def _sync_frame(counter: bool) -> can.Message:
        """A SYNC frame: one data byte (the counter, set each cycle) or none."""
        return can.Message(arbitration_id=SYNC_COB_ID, data=b"\x00" if counter else b"", is_extended_id=False)

    @property
    def notes(self) -> list[str]:
        """What the start-up skipped or clamped (optional objects a drive lacks, a clamped limit)."""
        return self._notes + [note for amp in self.amplifiers for note in amp.notes]

    def _start_up_heartbeat(self) -> None:
        """The SYNC-counted heartbeat has no cycles yet at start-up: one now (the wall-clock one
        runs on its own)."""
        if self.heartbeat is None:
            self._send(self.actuators, self._heartbeat)

    def _read_identities(self) -> dict:
        return {"amplifiers": {amp.axis: amp.identity() for amp in self.amplifiers},
                "sensor_boards": self.boards.identities()}

    def identities(self) -> dict:
        """Each amplifier's CiA 301 identity (SDO) and each sensor board's identity frame, by axis:
        as read by `start()` before enabling (read now if the bench was not started)."""
        return self._identities if self._identities is not None else self._read_identities()

    # --- cyclic ---------------------------------------------------------------------------------
    def _new_slot(self, cycle: int) -> None:
        self._slot_counter = sync_counter(cycle) if cycle else 0
        self._have = [False] * 6  # TPDO roll, pitch, azimuth, board roll, pitch, azimuth
        nan = math.nan  # Python lists while the frames come in; `collect` makes the sample's arrays
        self._encoder, self._gyro, self._current = [nan, nan, nan], [nan, nan, nan], [nan, nan, nan]
        self._statusword = [0, 0, 0]
        self._flags: list[str] = []

    def _send(self, channel: CanChannel, msg: can.Message) -> None:
        try:
            channel.send(msg)
        except TxBufferFull as exc:
            log.warning("%s", exc)

    def _channels(self) -> list[CanChannel]:
        return list({id(c): c for c in (self.actuators, self.sensors) if c is not None}.values())

    def sync(self) -> int:
        """Start the next cycle: SYNC on both channels (and the bench heartbeat when due). The first
        takes the buses into the caller's thread (the cyclic phase), and so does one after any SDO."""
        if not (self.actuators.taken and self.sensors.taken):
            for channel in self._channels():
                channel.take()
        self.cycle += 1
        self._new_slot(self.cycle)
        counter = sync_counter(self.cycle)
        for channel, msg in self._syncs:
            if msg.dlc:
                msg.data = bytearray((counter,))  # a new one: the receivers' copies share the last one's
            self._send(channel, msg)
        if self.heartbeat is None and self.cycle % self._heartbeat_cycles == 0:
            self._send(self.actuators, self._heartbeat)
        return self.cycle

    def _on_tpdo(self, i: int, msg: can.Message) -> None:
        amp = self.amplifiers[i]
        if len(msg.data) != amp.tpdo_struct.size:
            self.tpdo_violations += 1
            self.boards.violations.append(ProtocolViolation(
                f"amplifier node {amp.node_id} ({amp.axis}): TPDO1 of {len(msg.data)} bytes, "
                f"expected {amp.tpdo_struct.size}"))
            return
        statusword, current_A = amp.decode_tpdo(msg.data)
        self._statusword[i] = statusword
        self._current[i] = current_A
        self._have[i] = True

    def _on_board(self, i: int, sample: BoardSample) -> None:
        if sample.counter != self._slot_counter:
            self.stale_frames += 1
            return
        self._encoder[i] = sample.angle_rad
        self._gyro[i] = sample.rate_rad_s
        if (sample.counter_jump or sample.gyro_saturated or sample.encoder_saturated
                or not (sample.gyro_ok and sample.encoder_ok)):
            self._flag(sample)
        self._have[3 + i] = True

    def _flag(self, sample: BoardSample) -> None:
        for flag, bad in (("counter-jump", sample.counter_jump), ("gyro-fault", not sample.gyro_ok),
                          ("encoder-fault", not sample.encoder_ok),
                          ("gyro-saturated", sample.gyro_saturated),
                          ("encoder-saturated", sample.encoder_saturated)):
            if bad:
                self._flags.append(f"board:{sample.axis}:{flag}")

    def collect(self, cycle: int, timeout_s: float | None = None,
                zero_after_s: float | None = None) -> CycleSample:
        """Read the buses (in the caller's thread) until all of `cycle`'s frames are in or
        `timeout_s` (default: the profile's `frame_deadline_ms`) has passed — 0: only what is
        already queued — then the rest already queued; raise the first new EMCY fault as
        `AmplifierFault`, then what the drive watch finds (`DriveStateFault`). With `zero_after_s`,
        an amplifier's TPDO still missing that long after the call zeroes the other drives' demand
        by SDO (`zero_demands`) before the wait goes on. A synchronous bus (the in-process rig) is
        not read: its frames were dispatched inside `sync`'s sends."""
        if cycle != self.cycle:
            raise UsageError(f"collect({cycle}): the current cycle is {self.cycle}")
        now = time.monotonic()
        deadline = now + (self.frame_deadline_s if timeout_s is None else timeout_s)
        zero_at = None if zero_after_s is None else now + zero_after_s
        have = self._have
        for channel, (first, end) in self._reads:
            while False in have[first:end]:
                now = time.monotonic()
                drives = first == 0 and zero_at is not None
                if drives and now >= zero_at and False in have[:3]:
                    zero_at = None
                    self.zero_demands([i for i in range(3) if have[i]])
                    continue
                until = min(deadline, zero_at) if drives else deadline
                if channel.read(max(0.0, until - now)) is None and time.monotonic() >= deadline:
                    break
        for channel, _ in self._reads:
            while channel.read(0) is not None:
                pass
        sample = CycleSample(cycle, np.array(self._encoder), np.array(self._gyro), np.array(self._current),
                             np.array(self._statusword, dtype=np.int64),
                             () if False not in have else
                             tuple(f"{'amplifier' if k < 3 else 'board'}:{AXES[k % 3]}"
                                   for k in range(6) if not have[k]),
                             tuple(self._flags))
        if self._cst:  # the rate only converts voltages to CST torque demands
            self._update_encoder_rate(cycle, sample.encoder_rad)
        self._raise_new_fault()
        if sample.missing:
            self.missed_cycles += 1
            self.missed_frames += len(sample.missing)
        self.watch.check(self.amplifiers, have, self._statusword, self.actuators.synchronous)
        return sample

    def _update_encoder_rate(self, cycle: int, encoder_rad: np.ndarray) -> None:
        """Axis rate at this sample: the second-order backward difference (3θ_k − 4θ_k−1 + θ_k−2)
        / 2dt where the last three cycles' angles are in, first-order where two are, else held."""
        if self._last_encoder_cycle != cycle - 1:
            self._earlier_encoder = (np.full(3, np.nan), np.full(3, np.nan))
        previous, before = self._earlier_encoder
        second = (3.0 * encoder_rad - 4.0 * previous + before) / (2.0 * self.dt_s)
        first = (encoder_rad - previous) / self.dt_s
        self.encoder_rate_rad_s = np.where(np.isfinite(second), second,
                                           np.where(np.isfinite(first), first, self.encoder_rate_rad_s))
        self._earlier_encoder, self._last_encoder_cycle = (encoder_rad, previous), cycle

    def _raise_new_fault(self) -> None:
        for i, amp in enumerate(self.amplifiers):
            if len(amp.faults) > self._raised[i]:
                self._raised[i] += 1
                raise amp.faults[self._raised[i] - 1]

    def send_voltages(self, u_V, targets=None) -> None:
        """RPDO1 to each amplifier, applied at the next SYNC: voltage axes get `u_V` (V, sent as mV);
        CST axes the motor torque `u_V` gives at the measured encoder rate (`motor_torque_Nm`);
        CSP axes `targets` = (position_rad (3,), velocity_rad_s (3,)), the state for the END of
        the coming period (read only at the CSP axes' indices; required when there are any)."""
        u = _three_floats(u_V)
        if u is None or not all(map(math.isfinite, u)):
            raise SafetyTrip(f"voltage command {np.asarray(u_V)!r} is not three finite numbers")
        if self._csp:
            if targets is None:
                raise UsageError(f"send_voltages: {', '.join(AXES[i] for i in self._csp)} run in CSP: "
                                 f"pass targets=(position_rad, velocity_rad_s)")
            position, velocity = (_three_floats(x) for x in targets)
            if (position is None or velocity is None
                    or not all(math.isfinite(position[i]) and math.isfinite(velocity[i]) for i in self._csp)):
                raise SafetyTrip(f"CSP targets {np.asarray(targets[0])!r}, {np.asarray(targets[1])!r} are "
                                 f"not finite for {', '.join(AXES[i] for i in self._csp)}")
        for i, (amp, mode) in enumerate(zip(self.amplifiers, self.modes)):
            if mode == cia402.MODE_VOLTAGE:
                msg = amp.rpdo_voltage(u[i])
            elif mode == cia402.MODE_CYCLIC_SYNC_TORQUE:
                msg = amp.rpdo_torque(motor_torque_Nm(self._motors[i], u[i],
                                                      float(self.encoder_rate_rad_s[i])))
            else:
                msg = amp.rpdo_position(position[i], velocity[i])
            self._send(self.actuators, msg)

    # --- stopping -------------------------------------------------------------------------------
    def zero_demands(self, drives) -> None:
        """A drive has gone missing mid-cycle: the demand (0x2000 / 0x6071) of the drives at indices
        `drives` set to 0 by SDO at once, so none holds its last one while the bench waits; then the
        buses are taken back into the caller's thread. Failures are logged (the wait decides)."""
        missing = ", ".join(amp.axis for i, amp in enumerate(self.amplifiers) if i not in drives)
        log.warning("no TPDO1 from %s yet: zeroing the demand of the others", missing)
        for i in drives:
            try:
                self.amplifiers[i].zero_demand()
            except BenchError as exc:
                log.error("%s", exc)
        for channel in self._channels():
            channel.take()

    def safe_stop(self) -> SafeStopReport:
        """Every drive touched since `start()` to the safe state, each statusword read back
        (drivers/can_safe_state.py); the report names the drives that did not confirm."""
        self.watch.disarm()
        return self.safe_state.stop()

    def close(self) -> None:
        """The safe state for any drive touched and not yet stopped, then the wall-clock heartbeat
        stopped, the receive threads stopped, the buses shut, the CAN log closed: each step tried
        whatever the one before raised (its failure raised once the later steps have run). Idempotent."""
        try:
            if self.safe_state.pending and self.actuators is not None and self.actuators.bus is not None:
                self.safe_stop()
        finally:
            try:
                if self.heartbeat is not None:  # the last frame the bench sends
                    self.heartbeat.stop()
            finally:
                self._close_channels()

    def _close_channels(self) -> None:
        """Every channel closed, then the CAN log, even when one of them fails (the first failure
        raised once all are closed)."""
        failures: list[BaseException] = []
        for channel in self._channels():
            try:
                channel.close()
            except BaseException as exc:  # noqa: BLE001 - the other channels and the log close first
                failures.append(exc)
        try:
            if self.recorder is not None:
                self.recorder.close()
        finally:
            if failures:
                raise failures[0]

    def __enter__(self) -> "BenchCan":
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    # --- state ----------------------------------------------------------------------------------
    @property
    def faults(self) -> list[AmplifierFault]:
        """Every EMCY fault seen, per amplifier in axis order."""
        return [fault for amp in self.amplifiers for fault in amp.faults]

    @property
    def counters(self) -> dict[str, int]:
        channels = self._channels()
        boards = self.boards
        return {
            "cycles": self.cycle,
            "frames_rx": sum(c.rx_frames for c in channels),
            "frames_tx": sum(c.tx_frames for c in channels),
            "tx_overruns": sum(c.tx_overruns for c in channels),
            "violations": (boards.violation_count if boards else 0) + self.tpdo_violations,
            "counter_jumps": boards.counter_jumps if boards else 0,
            "missed_cycles": self.missed_cycles,
            "missed_frames": self.missed_frames,
            "stale_frames": self.stale_frames,
            "faults": len(self.faults),
            "torque_clips": sum(amp.torque_clips for amp in self.amplifiers),
        }


def _three_floats(x) -> list[float] | None:
    """A 3-vector (array or sequence) as three Python floats; None if it is not one."""
    values = x.tolist() if isinstance(x, np.ndarray) else x
    try:
        if len(values) != 3:
            return None
        return [float(v) for v in values]
    except (TypeError, ValueError):
        return None
