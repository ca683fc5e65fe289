"""Run a bench protocol: plan its variants, run each on the chosen backend, write the run directory.

Whatever happens — limits passed or failed, a safety trip, a device fault, Ctrl-C — the runner stops
the motors, closes the recorders (every recorded cycle reaches disk) and writes `record.json` with
the outcome. Exit codes (SPEC §7): 0 all counted measurements within limits, 1 one out of limits,
3 a device fault or safety stop.

Which measurements count for the verdict: every variant's, except that in `--decoupling compare` the
"before" variant (decoupling off) is the baseline the paper compares against, so only the "after"
variant is judged; the baseline's measurements are still recorded with their limits. A protocol's
`analyse`, run once every variant has completed, may add run-wide measurements that count too
(paper-sim's binding claims, `paper_claims.py`). The protocol (`Protocol`, plugin.py) comes from the
registry by name; the record is its record type, each variant's its variant type.
"""

from __future__ import annotations

import os
import signal
from dataclasses import dataclass, field, replace
from pathlib import Path

from arssp_hil.control.knowledge import controller_knowledge
from arssp_hil.errors import BenchError, StorageError, resource_problem
from arssp_hil.profile import Profile
from arssp_hil.protocols.registry import protocol as registered_protocol
from arssp_hil.runtime.calibration import calibration_states, warning
from arssp_hil.runtime.provenance import PROFILE_FILE, resolved_profile, software, write_resolved_profile
from arssp_hil.runtime.record import Fault, LoopStats, RunRecord, Station, VariantRecord, utc_now
from arssp_hil.runtime.record_json import write_record


@dataclass
class RunOptions:
    """Everything the user chose for one run."""

    protocol: str
    profile: Profile
    out_dir: Path
    controller: str | None = None
    decoupling: str | None = None  # on | off | compare | None (protocol default)
    pacing: str = "lockstep"
    seed: int = 0
    bare: bool = False
    faults: list = field(default_factory=list)
    rt_priority: int | None = None  # SCHED_FIFO priority for realtime pacing, where permitted
    cpu: int | None = None  # CPU to pin the control loop to, realtime pacing
    dut: str | None = None  # the device under test: the platform's serial number
    operator: str | None = None
    can_log: str = "candump"  # the CAN log's format: candump | blf | asc | none (drivers/can_channel.py)


def preflight(opts: RunOptions, check_command: str) -> None:
    """The refusals (UsageError) a run makes before its run directory exists: the protocol's
    preflight checks, its variants (a controller unknown) and, on an external backend, every device
    there (`check_command` is the `devices check` that says why one is not)."""
    protocol = registered_protocol(opts.protocol)
    protocol.preflight(opts.profile.data)
    protocol.plan(opts)
    if not opts.bare and opts.profile.data["backend"] == "external":
        from arssp_hil.runtime.presence import refuse_missing

        refuse_missing(opts.profile.data, serial=protocol.uses_instruments, check_command=check_command)


class StopRequest:
    """SIGINT/SIGTERM/SIGHUP → a stop request the running variant's supervisor sees at its next check;
    `checkpoint()` writes the record as it stands (protocols call it as each step completes)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

    def __init__(self, save=None):
        self.supervisor = None
        self.reason = None
        self.running = None  # the slug of the session running, for the fault that stops it
        self._save = save
        self._old = {}
        self._tty_fds = []

    def __enter__(self):
        self._tty_fds = [fd for fd in (1, 2) if os.isatty(fd)]  # once hung up, a tty no longer says so
        for sig in self.SIGNALS:
            self._old[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, _frame):
        if signum == signal.SIGHUP:
            _detach_terminal(self._tty_fds)
        self.reason = f"{signal.Signals(signum).name} received (operator stop)"
        if self.supervisor is not None:
            self.supervisor.request_stop(self.reason)

    def attach(self, supervisor):
        self.supervisor = supervisor
        if self.reason:
            supervisor.request_stop(self.reason)

    def checkpoint(self) -> None:
        if self._save is not None:
            self._save()

    def __exit__(self, *exc):
        for sig, old in self._old.items():
            signal.signal(sig, old)


def _detach_terminal(fds) -> None:
    """The terminal hung up (a dropped ssh session): stdout/stderr on it (`fds`) now fail with EIO,
    so point them at /dev/null and let the stop run to its end; files and pipes are kept."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        for fd in fds:
            os.dup2(devnull, fd)
    finally:
        os.close(devnull)


def run(opts: RunOptions, progress) -> RunRecord:
    """Run the protocol's variants; returns the record (also written to RUN_DIR/record.json).

    The record is rewritten (atomically) before each variant starts, as its protocol completes each
    step, and after it ends, so a run killed outright leaves every finished step on disk. If the
    record itself cannot be written at the end, StorageError (exit 3) naming it is raised once the
    motors are stopped."""
    protocol = registered_protocol(opts.protocol)
    protocol.preflight(opts.profile.data)
    mode, variants = protocol.plan(opts)
    knowledge = controller_knowledge(opts.profile.data)
    station = opts.profile.data.get("station")
    calibration = calibration_states(opts.profile.data)
    profile_yaml, profile_sha256 = resolved_profile(opts.profile.data)
    record = protocol.record_type(
        protocol=opts.protocol, profile=opts.profile.name, profile_source=opts.profile.source,
        controller=", ".join(dict.fromkeys(v.controller for v in variants)), decoupling=mode,
        pacing=opts.pacing, backend="bare" if opts.bare else opts.profile.data["backend"],
        controller_model=knowledge, seed=opts.seed, started=utc_now(), exit_code=3,
        dut=opts.dut, operator=opts.operator, station=Station(**station) if station else None,
        software=software(), profile_file=PROFILE_FILE,
        profile_sha256=profile_sha256, calibration=calibration,
        notes=[warning(state) for state in calibration if state.expired])
    protocol.record_facts(opts, record)
    write_record(opts.out_dir, record)
    write_resolved_profile(opts.out_dir, profile_yaml)  # after the record, which a refusing disk fails first
    lost = None
    with StopRequest(lambda: write_record(opts.out_dir, record)) as stop:
        try:
            for variant in variants:
                result = protocol.variant_type(
                    label=variant.label, slug=variant.slug, controller=variant.controller,
                    decoupling=variant.decoupling, controller_model=knowledge, counts=variant.counts,
                    data=f"data/{variant.slug}.csv")
                record.variants.append(result)
                stop.running = variant.slug
                write_record(opts.out_dir, record)
                protocol.run_variant(opts, variant, progress, stop, result)
                result.completed = True
                if variant.counts:
                    record.measurements += [replace(m, variant=variant.slug) for m in result.measurements]
                write_record(opts.out_dir, record)
            protocol.analyse(opts, record, progress, stop)  # may add measurements that count
        except BenchError as exc:
            record.faults.append(Fault(getattr(exc, "t_s", None), stop.running, type(exc).__name__, str(exc)))
            record.exit_code = exc.exit_code
        except Exception as exc:  # a bug: recorded as such, then shown in full by the CLI (exit 4)
            if (problem := resource_problem(exc)) is None:
                record.faults.append(Fault(None, None, "InternalError", repr(exc)))
                record.exit_code = 4
                raise
            record.faults.append(Fault(None, stop.running, "ResourceExhausted", f"the system refused: {problem}"))
            record.exit_code = 3
        else:
            record.passed = all(m.passed for m in record.measurements)
            record.exit_code = 0 if record.passed else 1
            protocol.summarize(record)
        finally:
            for result in record.variants:
                record.notes += [n for n in (result.devices or {}).get("notes", []) if n not in record.notes]
                _note_injected(record, result)
            logs = [v.can_log for v in record.variants if v.can_log]
            record.can_log = ", ".join(logs) if logs else None
            record.loop = _merge_loop(record.variants, opts.profile.data["sample_time_s"])
            record.finished = utc_now()
            try:
                write_record(opts.out_dir, record)
            except StorageError as exc:
                lost = exc
    if lost is not None:
        cause = f"; the run had stopped: {record.faults[0].message}" if record.faults else ""
        ran = [v for v in record.variants if v.cycles_recorded is not None]  # sessions that opened and closed
        if not ran:
            raise StorageError(f"{lost}{cause}; no motor had been started")
        cycles = sum(v.cycles_recorded for v in ran)
        raise StorageError(f"{lost}{cause}; motors stopped; {cycles} cycles were recorded in "
                           f"{opts.out_dir / 'data'} before that")
    return record


def _note_injected(record: RunRecord, result: VariantRecord) -> None:
    """A warning line in the record for each injected fault the bench rode through or degraded on."""
    for fault in result.faults_injected or []:
        record.notes.append(f"warning: fault {fault['name']} injected at t = {fault['t_s']:.3f} s in "
                            f"{result.label}: {fault['reaction']}")


def _merge_loop(variants: list[VariantRecord], period_s: float) -> LoopStats:
    """The whole run's loop statistics: cycles and misses summed, jitter the worst variant's."""
    loops = [v.loop for v in variants if v.loop is not None]

    def worst(key):
        values = [getattr(l, key) for l in loops if getattr(l, key) is not None]
        return max(values) if values else None
    return LoopStats(period_s=period_s, cycles=sum(l.cycles or 0 for l in loops),
                     deadline_misses=sum(l.deadline_misses or 0 for l in loops), jitter_p50_s=worst("jitter_p50_s"),
                     jitter_p99_s=worst("jitter_p99_s"), jitter_max_s=worst("jitter_max_s"))
