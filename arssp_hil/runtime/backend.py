"""What a run's control loop runs on: one `Backend` base class, three kinds, one factory (SPEC §5).

- `bare` (`--bare`): the plant model stepped directly by `BareIO`, no buses; the serial twins still
  run on ptys for protocols that use the turntable and the autocollimator.
- `virtual` (profile `backend: virtual`): the in-process virtual bench — the twins of `sim/bench.py`
  on the profile's CAN channels and ptys — driven through `BenchCan` and the serial drivers exactly
  as a rig would be.
- `external` (profile `backend: external`): devices in another process (`arssp-hil sim serve`) or
  the real rig. Only the drivers live here: no plant, so `truth` is None — the cycle CSV's truth
  columns stay empty and the boresight is known from the autocollimator alone. Before anything
  starts, every CAN channel and serial port is looked for (`presence.py`): what is missing is named
  in one message (exit 3), and nothing is left running.

Prescribed axes (paper-sim's roll and azimuth, `prescribed`: axis index → t_s -> (θ, θ', θ'')): the
bare model builds them into its plant; on the CAN backends their drives run in cyclic synchronous
position (CiA 402 mode 8) and the loop sends each period the reference's angle and rate for the end
of the coming period, so the motion reaches a served plant over CAN exactly as it reaches the
in-process one (the twin drive follows it as an ideal position drive, drivers/README.md).

Every kind gives `io` (the cycle I/O: `sync`, `collect`, `send_voltages(u_V, targets)`), `instruments` (the
turntable and autocollimator drivers, when the protocol asked for them), `truth`, `fault_targets`,
`safe_stop()`, `amplifier_states()`, `counters()` and `close()`. `open_backend` builds the one the
profile and options name. Imports go one way: runtime → sim.

Missing frames: realtime pacing holds the profile's `frame_deadline_ms`; a cycle whose frames miss it
is counted and its values held (the supervisor trips after several in a row). In lockstep the bench
waits instead. In process, on the rig's synchronous bus (`arssp_rig`, the `sim` profile's), the twins
have answered inside the SYNC's send (their frames dispatched before it returns), so `collect`
waits for nothing (timeout 0): a frame a fault dropped is missing at once, held and counted like a
realtime miss, and however slow the host nothing else is — lockstep does not read the wall clock. (In-process twins
on a bus with receive threads — python-can `virtual`, SocketCAN — are waited for up to the profile's
`frame_deadline_ms`, like realtime: that is not deterministic under load.) On an external backend
it waits up to `ExternalBackend.FRAME_TIMEOUT_S`, and a frame still missing then stops the run
(`DeviceTimeout`, exit 3): an external device is never silently held; a drive missing for
`CanIO.ZERO_AFTER_S` of that wait has the other drives' demand zeroed by SDO first.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from arssp_hil import AXES
from arssp_hil.control.nominal import axis_nominals
from arssp_hil.drivers import can_cia402 as cia402
from arssp_hil.drivers.can_bench import BenchCan
from arssp_hil.drivers.can_channel import LOG_FORMATS
from arssp_hil.drivers.can_errors import DriveNotStopped
from arssp_hil.drivers.device_models import DeviceModels
from arssp_hil.errors import BenchError, DeviceTimeout, storage_error
from arssp_hil.runtime.bare_io import BareIO
from arssp_hil.runtime.instruments import Instruments
from arssp_hil.runtime.pacing import devices_clock
from arssp_hil.runtime.presence import require_present
from arssp_hil.runtime.start_up_stop import interrupting

log = logging.getLogger(__name__)


class CanIO:
    """The cycle I/O the control loop drives, on top of `BenchCan`.

    `frame_timeout_s`: how long `collect` waits for a cycle's frames (None: the profile's
    `frame_deadline_ms`; 0: only the frames already queued). `strict`: a frame still missing then
    raises `DeviceTimeout` instead of being held; with `zero_others` (devices on the wall clock,
    which go on moving while the bench waits) a drive's TPDO missing for `ZERO_AFTER_S` first
    zeroes the other drives' demand, so none holds its last torque through the wait. SYNC-clocked
    devices do not advance while no SYNC comes: nothing is zeroed there, and the wall clock
    decides nothing of a lockstep run's data.
    """

    ZERO_AFTER_S = 0.1  # strict: a drive's TPDO missing this long zeroes the others' demand

    def __init__(self, bench: BenchCan, frame_timeout_s: float | None, strict: bool = False,
                 zero_others: bool = False):
        self.bench = bench
        self.frame_timeout_s = frame_timeout_s
        self.strict = strict
        self._zero_after_s = self.ZERO_AFTER_S if strict and zero_others else None
        self._last_encoder = np.zeros(3)
        self._last_gyro = np.zeros(3)

    def sync(self) -> int:
        return self.bench.sync()

    def collect(self, cycle: int):
        log_file = self.bench.recorder
        if log_file is not None and log_file.error is not None:
            raise storage_error(log_file.path, log_file.error)
        sample = self.bench.collect(cycle, self.frame_timeout_s, self._zero_after_s)
        if sample.missing:
            if self.strict:
                raise DeviceTimeout(f"no frame from {', '.join(sample.missing)} for cycle {cycle} within "
                                    f"{self.frame_timeout_s} s of SYNC (external lockstep waits for every "
                                    "frame and holds none)")
            enc = np.where(np.isnan(sample.encoder_rad), self._last_encoder, sample.encoder_rad)
            gyro = np.where(np.isnan(sample.gyro_rad_s), self._last_gyro, sample.gyro_rad_s)
            cur = np.nan_to_num(sample.current_A)
            sample = type(sample)(sample.cycle, enc, gyro, cur, sample.statusword, sample.missing, sample.flags)
        self._last_encoder, self._last_gyro = sample.encoder_rad, sample.gyro_rad_s
        return sample

    def send_voltages(self, u_V, targets=None) -> None:
        self.bench.send_voltages(u_V, targets)


class Backend:
    """The base of the three kinds; see the module docstring for what each attribute holds."""

    kind = ""

    def __init__(self):
        self.io = None
        self.instruments: Instruments | None = None
        self.models: DeviceModels | None = None  # the run's instrument models, when it has instruments
        self.can: BenchCan | None = None
        self.can_log_name: str | None = None
        self.stop_report = None  # the drives' SafeStopReport once `safe_stop` ran

    @property
    def truth(self):
        """The simulated plant when it runs in this process (base angles, boresight), else None."""
        return None

    @property
    def fault_targets(self) -> dict:
        """The twins fault injection acts on: `can`, `boards` (the sensor boards' measurement:
        the CAN rig, or the bare model's boards), `turntable`, `autocollimator` (None: absent)."""
        return {"can": None, "boards": None, "turntable": None, "autocollimator": None}

    @property
    def autocollimator_twin(self):
        """The autocollimator twin when it runs in this process (its `bytes_written`), else None."""
        return None

    def _open_can(self, opts, can_log_path: Path | None, strict: bool, prescribed) -> None:
        csp_axes = tuple(AXES[j] for j in sorted(prescribed or {}))
        lockstep = opts.pacing == "lockstep"
        external = self.kind == "external"
        self.can = BenchCan(opts.profile.data, motors=axis_nominals(opts.profile.data),
                            log_path=can_log_path, log_format=opts.can_log,
                            csp_axes=csp_axes, bench_time_log=lockstep and not external,
                            heartbeat_clock=devices_clock(opts.profile.data) if external else "sync").open()
        self.can_log_name = can_log_path.name if can_log_path is not None else None
        try:
            self.can.start()
        except BaseException as exc:  # start-up failed part way: every drive touched is stopped
            self.stop_report = self.can.safe_stop()
            exc.safe_stop_report = self.stop_report
            raise
        self.io = CanIO(self.can, self._lockstep_frame_timeout() if lockstep else None,
                        strict=strict and lockstep,
                        zero_others=external and devices_clock(opts.profile.data) == "wall")

    def _lockstep_frame_timeout(self) -> float | None:
        """How long lockstep's `collect` waits for a cycle's frames (None: `frame_deadline_ms`)."""
        return None

    def safe_stop(self) -> None:
        """Every drive to the safe state (zero demand, Disable voltage, NMT pre-operational, the
        statusword read back: `stop_report`), then stop the turntable (interlock open) and the
        autocollimator stream. Every device is tried; `DriveNotStopped` names any drive that did
        not confirm."""
        try:
            if self.can is not None:
                self.stop_report = self.can.safe_stop()
                unconfirmed = self.stop_report.unconfirmed
                if unconfirmed:
                    raise DriveNotStopped("the safe state was not confirmed by " + "; ".join(
                        f"{d.axis} (node {d.node_id}: {d.problem})" for d in unconfirmed))
        finally:
            if self.instruments is not None:
                self.instruments.safe()

    def stopped_summary(self) -> str | None:
        """The console's line on the motors (`SafeStopReport.summary`), None without CAN drives."""
        return self.stop_report.summary() if self.stop_report is not None else None

    def identities(self) -> dict:
        """Every device's identity as it reports it, read at start-up: amplifiers (SDO 0x1018,
        0x1008, 0x100A), sensor boards (identity frames), turntable and autocollimator; and `notes`,
        what the drives' start-up skipped or clamped (`BenchCan.notes`), when there is any."""
        out = dict(self.can.identities()) if self.can is not None else {}
        if self.can is not None and self.can.notes:
            out["notes"] = list(self.can.notes)
        if self.instruments is not None:
            out.update(self.instruments.identities())
        return out

    def amplifier_states(self) -> dict:
        """Each amplifier's CiA 402 state at the end, by axis (read by SDO from the drives)."""
        if self.can is None:
            return {}
        states = {}
        for amp in self.can.amplifiers:
            try:
                states[amp.axis] = amp.state()
            except BenchError as exc:
                states[amp.axis] = f"unknown ({exc})"
        return states

    def counters(self) -> dict:
        """The bench's CAN counters: frames, violations, counter jumps, missed cycles, overruns."""
        return dict(self.can.counters) if self.can is not None else {}

    def amplifier_modes(self) -> dict:
        """Each amplifier's mode of operation by axis: voltage, cst or csp (none without CAN)."""
        if self.can is None:
            return {}
        names = {code: name for name, code in cia402.MODES.items()}
        return {axis: names[mode] for axis, mode in zip(AXES, self.can.modes)}

    def close(self) -> None:
        """Close the drivers (CAN channels, CAN log, serial ports). Idempotent."""
        if self.can is not None:
            self.can.close()
        if self.instruments is not None:
            self.instruments.close()

    def can_log_error(self):
        """A StorageError naming the CAN log if the disk refused a write to it, else None."""
        log_file = self.can.recorder if self.can is not None else None
        if log_file is None or log_file.error is None:
            return None
        return storage_error(log_file.path, log_file.error)


class _InProcess(Backend):
    """A backend whose devices are the twins of a `VirtualBench` in this process."""

    def __init__(self):
        super().__init__()
        self.sim = None

    @property
    def truth(self):
        return self.sim.plant if self.sim is not None else None

    @property
    def fault_targets(self) -> dict:
        return self.sim.fault_targets if self.sim is not None else super().fault_targets

    @property
    def autocollimator_twin(self):
        return self.sim.autocollimator if self.sim is not None else None

    def _open_bench(self, opts, can: bool, prescribed, instruments: bool) -> None:
        from arssp_hil.sim.bench import VirtualBench

        data = opts.profile.data
        self.models = DeviceModels.from_profile(data)
        self.sim = VirtualBench(data, opts.seed, can=can, prescribed=prescribed, models=self.models)
        if instruments:
            self.instruments = Instruments(data, {"turntable": self.sim.turntable.slave_path,
                                                  "autocollimator": self.sim.autocollimator.slave_path},
                                           self.models)

    def close(self) -> None:
        try:
            super().close()
        finally:
            if self.sim is not None:
                self.sim.close()


class BareBackend(_InProcess):
    """The plant model alone (`--bare`): stepped directly, no CAN buses."""

    kind = "bare"

    def __init__(self, opts, *, prescribed=None, instruments=False):
        super().__init__()
        try:
            self._open_bench(opts, can=False, prescribed=prescribed, instruments=instruments)
            self.io = BareIO(self.sim.stepped, opts.profile.data, opts.seed)
        except BaseException:
            self.close()
            raise

    @property
    def fault_targets(self) -> dict:
        return {**super().fault_targets, "boards": self.io}

    def safe_stop(self) -> None:
        self.io.quick_stop()
        super().safe_stop()


class VirtualBackend(_InProcess):
    """The in-process virtual bench: the twins on the profile's CAN channels and ptys."""

    kind = "virtual"

    def __init__(self, opts, can_log_path: Path | None, *, prescribed=None, instruments=False):
        super().__init__()
        try:
            self._open_bench(opts, can=True, prescribed=None, instruments=instruments)
            self._open_can(opts, can_log_path, strict=False, prescribed=prescribed)
        except BaseException:
            self.close()
            raise

    def _lockstep_frame_timeout(self) -> float | None:
        """0 on the rig's synchronous bus (everything is in when SYNC's send returns), else
        the profile's `frame_deadline_ms`."""
        return 0.0 if all(c.synchronous for c in (self.can.actuators, self.can.sensors)) else None

    def amplifier_states(self) -> dict:
        """The virtual amplifiers' CiA 402 states by axis (what the motors ended in)."""
        return {axis: amp.state for axis, amp in self.sim.rig.amplifiers.items()}


class ExternalBackend(Backend):
    """Devices in another process (`arssp-hil sim serve`) or the real rig: the drivers only."""

    kind = "external"
    FRAME_TIMEOUT_S = 10.0  # lockstep: a served device under emulation may take seconds; then exit 3

    def __init__(self, opts, can_log_path: Path | None, *, prescribed=None, instruments=False):
        super().__init__()
        data = opts.profile.data
        if instruments:
            self.models = DeviceModels.from_profile(data)
        ports = require_present(data, serial=instruments)
        try:
            if instruments:
                self.instruments = Instruments(data, ports, self.models)
            self._open_can(opts, can_log_path, strict=True, prescribed=prescribed)
        except BaseException:
            self.close()
            raise

    def _lockstep_frame_timeout(self) -> float:
        return self.FRAME_TIMEOUT_S


def backend_kind(opts) -> str:
    """`bare`, `virtual` or `external`: what `open_backend` builds for these options."""
    return "bare" if opts.bare else opts.profile.data["backend"]


def open_backend(opts, variant_slug: str, *, prescribed=None, instruments: bool = False) -> Backend:
    """The backend for one variant: `prescribed` (axis index → t_s -> (θ, θ', θ'')) axes that follow a
    given motion; `instruments`: open the turntable and the autocollimator too. A stop signal while
    it starts raises `StartUpStopped` (exit 3) at once, every drive touched stopped."""
    kind = backend_kind(opts)
    with interrupting():  # a stop signal during the start-up stops it at once (start_up_stop.py)
        if kind == "bare":
            return BareBackend(opts, prescribed=prescribed, instruments=instruments)
        log_path = (Path(opts.out_dir) / f"can-{variant_slug}{LOG_FORMATS[opts.can_log][0]}"
                    if opts.can_log != "none" else None)
        cls = VirtualBackend if kind == "virtual" else ExternalBackend
        return cls(opts, log_path, prescribed=prescribed, instruments=instruments)
