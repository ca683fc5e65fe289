"""One variant's bench session: backend, control law, estimator, supervisor, recorder and loop.

`VariantSession` is a context manager. It opens the backend (`runtime/backend.py`; with the
turntable and autocollimator drivers when the protocol asks for `instruments` — a protocol then
speaks to the turntable through `turntable`, the run's `TurntableQueue`, never the driver's
blocking calls), and on the way out — normal end, safety trip, device fault or Ctrl-C alike —
brings the drives to the safe state (`BenchCan.safe_stop`, its summary in `motors_stopped`; after
a start-up that failed part way, the summary the backend attached to the error), stops the
turntable (interlock open) and the autocollimator, closes the backend and the recorders (every
recorded cycle reaches disk), and stores the loop statistics, end states and counters in the
variant's `VariantRecord`.
"""

from __future__ import annotations

import logging
from pathlib import Path

from arssp_hil.control import StateEstimator, build_control_law
from arssp_hil.errors import BenchError, DeviceTimeout
from arssp_hil.model.gyro_output import gyro_output
from arssp_hil.runtime.backend import open_backend
from arssp_hil.runtime.encoder_check import EncoderGyroCheck
from arssp_hil.runtime.faults import FaultInjector
from arssp_hil.runtime.instruments import AutocollimatorRecorder
from arssp_hil.runtime.loop import ControlLoop
from arssp_hil.runtime.pacing import make_pacer
from arssp_hil.runtime.record import LoopStats, VariantRecord
from arssp_hil.runtime.recorder import CycleRecorder
from arssp_hil.runtime.still_base import INSTRUMENT_POLL_CYCLES, StillBase
from arssp_hil.runtime.supervisor import Supervisor
from arssp_hil.runtime.turntable_poll import TurntablePoll
from arssp_hil.runtime.turntable_queue import TurntableQueue

log = logging.getLogger(__name__)


class VariantSession:
    """Everything one variant of a protocol runs on; `loop` is ready inside the `with` block."""

    INSTRUMENT_POLL_CYCLES = INSTRUMENT_POLL_CYCLES  # every 50 ms of bench time: interlock, base angles
    # and moving flags read (the encoder check; the still-base correction), autocollimator lines to disk
    SERIAL_CATCH_UP_S = 30.0  # in-process lockstep: the most the reader thread may lag its twin (a stall)

    def __init__(self, opts, variant, result: VariantRecord, stop, *, controlled=(True, True, True),
                 measure: str = "axis", instruments: bool = False, prescribed=None, law=None):
        self.opts = opts
        self.variant = variant
        self.result = result
        self.stop = stop
        self.controlled = tuple(controlled)
        self.measure = measure
        self.want_instruments = instruments
        self.prescribed = prescribed
        self.law = law  # a protocol's own law (identify's excitation) instead of the variant's controller
        self.instruments = None
        self.injector = None
        self.ac_recorder = None
        self.turntable = None  # the TurntableQueue: a protocol's turntable requests during the session
        self.turntable_poll = None
        self.backend = None
        self.recorder = None
        self.loop = None
        self._pacer = None

    def __enter__(self):
        data = self.opts.profile.data
        dt_s = data["sample_time_s"]
        self.recorder = CycleRecorder(Path(self.opts.out_dir) / self.result.data)
        try:
            # everything the loop needs is built before the backend: the drives are enabled last
            law = self.law or build_control_law(data, self.variant.controller, self.variant.decoupling,
                                                controlled=self.controlled, measure=self.measure)
            supervisor = Supervisor(data)
            pacer = self._pacer = make_pacer(self.opts.pacing, dt_s, self.opts.rt_priority, self.opts.cpu)
            estimator = StateEstimator(dt_s, gyro_output=gyro_output(data.get("sensors", {})))
            pacer.prepare()
            self.backend = open_backend(self.opts, self.variant.slug, prescribed=self.prescribed,
                                        instruments=self.want_instruments)
            self.instruments = self.backend.instruments
            self.result.can_log = self.backend.can_log_name  # on disk from now, even if the run is killed
            self.result.devices = self.backend.identities()
            self.stop.attach(supervisor)
            self.loop = ControlLoop(self.backend.io, law, estimator, supervisor, self.recorder,
                                    pacer, dt_s, truth=self.backend.truth, prescribed=self.prescribed)
            self._add_hooks()
            pacer.start()
        except BaseException as exc:
            self._close(exc)
            raise
        return self

    def checkpoint(self) -> None:
        """Flush the recorded cycles, then rewrite the run record: a protocol step has completed."""
        self.recorder.flush()
        self.stop.checkpoint()

    def _add_hooks(self):
        inst = self.instruments
        if self.opts.faults:
            self.injector = FaultInjector(self.opts.faults, self.backend.fault_targets)
            self.loop.hooks.append(self.injector)
        if inst is not None:
            name = f"data/{self.variant.slug}-autocollimator.csv"
            self.ac_recorder = AutocollimatorRecorder(inst.autocollimator, Path(self.opts.out_dir) / name)
            self.result.autocollimator_data = name
            self.loop.encoder_check = EncoderGyroCheck(
                self.loop.dt_s, gyro_output=gyro_output(self.opts.profile.data.get("sensors", {})))
            still = StillBase.from_profile(self.opts.profile.data)

            def angles_read(loop):  # the still-base and cross-check intervals end in this cycle
                loop.encoder_check.end_interval(loop.t_s)
                loop.estimator.end_interval()

            def turntable_report(loop, report):
                loop.supervisor.check_interlock(report.t_s, report.interlock_closed)
                base = (*report.angles_rad, 0.0)
                loop.encoder_check.base_report(base)
                loop.estimator.base_still(still.report(base, any(report.moving)))

            # every turntable line of the run: one a cycle, no reply waited for in realtime, the poll's
            # and the protocol's alike (docs/decisions/turntable-queue.md)
            self.turntable = TurntableQueue(inst.turntable, wait=self.opts.pacing == "lockstep")
            self.turntable_poll = TurntablePoll(self.turntable, self.INSTRUMENT_POLL_CYCLES, angles_read,
                                                turntable_report)
            self.loop.hooks.append(self.turntable.before_sync)
            self.loop.after_io += [self.turntable_poll.after_io, self.turntable.after_io]

            def record_autocollimator(loop):
                if loop.cycle % self.INSTRUMENT_POLL_CYCLES == 0:
                    self.ac_recorder.poll(loop.t_s)
            self.loop.hooks.append(record_autocollimator)
            twin = self.backend.autocollimator_twin
            if twin is not None and self.opts.pacing == "lockstep":
                # each line counts in the cycle whose plant step wrote it, not when the reader saw it
                self.loop.after_io.append(lambda loop: inst.autocollimator.wait_for_bytes(
                    twin.bytes_written, self.SERIAL_CATCH_UP_S))
                # a command (continuous mode: no reply to wait for) acts before the next period,
                # not whenever the twin's thread gets to it: the stream's phase is the bench's
                self.loop.hooks.append(lambda loop: self._twin_caught_up(twin, inst.autocollimator))

    def _twin_caught_up(self, twin, driver) -> None:
        if not twin.wait_for_bytes_in(driver.bytes_sent, self.SERIAL_CATCH_UP_S):
            raise DeviceTimeout(f"autocollimator twin: the commands written were not read within "
                                f"{self.SERIAL_CATCH_UP_S} s (a stalled host)")

    def __exit__(self, exc_type, exc, tb):
        self._close(exc)
        return False

    def _close(self, cause: BaseException | None):
        """Stop and close everything, every step tried. While another error is on its way out, a
        device that also fails to stop is recorded (`stop_errors`) rather than allowed to replace
        the cause; otherwise the first such failure is raised once everything is closed."""
        errors = []

        def attempt(action):
            try:
                action()
            except BenchError as exc:
                self.result.stop_errors.append(str(exc))
                log.error("while stopping: %s", exc)
                errors.append(exc)

        try:
            if self.backend is not None:
                attempt(self.backend.safe_stop)
                self.result.motors_stopped = self.backend.stopped_summary()
            elif getattr(cause, "safe_stop_report", None) is not None:  # the backend's start-up failed
                self.result.motors_stopped = cause.safe_stop_report.summary()
            if self._pacer is not None and self.loop is None:  # prepared, never started
                self._pacer.stop()
            if self.loop is not None:
                self.loop.pacer.stop()
                stats = self.loop.pacer.stats()
                self.result.loop = LoopStats(period_s=self.loop.dt_s, **stats, syncs_sent=self.loop.cycle,
                                             cycles=self.loop.completed)
            if self.injector is not None:
                self.result.faults_injected = self.injector.applied
            if self.ac_recorder is not None:  # its last poll may meet an autocollimator error
                attempt(lambda: self.ac_recorder.close(self.loop.t_s))
                self.result.autocollimator_samples_recorded = self.ac_recorder.rows
            if self.backend is not None:
                self.result.backend = self.backend.kind
                self.result.amplifier_modes = self.backend.amplifier_modes()
                self.result.amplifier_end_states = self.backend.amplifier_states()
                self.result.can_counters = self.backend.counters()
                if self.instruments is not None:
                    self.result.turntable_end_state = self.instruments.end_state()
                    self.result.serial_counters = self.instruments.counters()
        finally:
            try:
                if self.backend is not None:
                    self.backend.close()
                    self.result.can_log = self.backend.can_log_name
                    log_error = self.backend.can_log_error()
                    if log_error is not None and str(log_error) != str(cause):
                        self.result.stop_errors.append(str(log_error))
                        errors.append(log_error)
            finally:
                attempt(self.recorder.close)
                self.result.cycles_recorded = self.recorder.rows
        if errors and cause is None:
            raise errors[0]
