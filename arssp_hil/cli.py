"""The `arssp-hil` command line (SPEC §7).

Exit codes: 0 all measurements within limits; 1 a measurement out of limits; 2 bad usage, bad profile
or bad input (one message naming what is wrong, no traceback); 3 a device fault or safety stop.
An unexpected internal error prints its traceback and exits 4 (a bug to report, not a bench verdict);
running out of memory or file descriptors is a message and exit 3, a closed output pipe (`| head`)
a quiet end (exit 1: the output was cut).
`arssp-hil` with no command prints the help and exits 0; `--version` prints `arssp-hil X.Y.Z`.
"""

from __future__ import annotations

import argparse
import os
import sys
import traceback
from pathlib import Path

from arssp_hil.errors import BenchError, ProfileError, UsageError, resource_problem
from arssp_hil.profile import builtin_names, load_profile
from arssp_hil.protocols import registry
from arssp_hil.text import excerpt

EXIT_INTERNAL = 4
MAX_PROBLEMS_SHOWN = 50  # a profile's problems printed; the rest counted
EXIT_CLOSED_PIPE = 1  # as Python's documented recipe and rich's Console end on a closed pipe



class _Parser(argparse.ArgumentParser):
    """argparse, but a usage mistake is a UsageError (exit 2, one message) like every other bad input."""

    def error(self, message):
        command = self.prog.removeprefix("arssp-hil").strip()
        where = f"{command}: " if command else ""
        raise UsageError(f"{where}{message} (see `{self.prog} --help`)")


class _HelpFormatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    """The epilog as written; each option's default appended, unless its help says it or it has
    none worth printing (a flag, None, an empty list)."""

    def _get_help_string(self, action):
        text = action.help or ""
        default = action.default
        if ("default" in text or not action.option_strings or default is None or default is False
                or default == [] or default is argparse.SUPPRESS):
            return text
        return f"{text} (default: %(default)s)".lstrip()


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("arssp-hil")
    except PackageNotFoundError:
        return "unknown (not installed)"


def _protocols_epilog() -> str:
    """Each registered protocol: its bench time on the `sim` profile (the loop's cycles × period of a
    lockstep run, one variant: `--decoupling compare` runs two, paper-sim the paper's three) and what
    it does."""
    rows = [f"  {p.name:17s} {p.bench_time:>7s}  {p.description}" for p in registry.protocols().values()]
    return ("protocols, their bench time on the sim profile (one variant) and what they do:\n"
            + "\n".join(rows) + "\n\nA run refused before it starts (a bad option, controller or "
            "profile; a device not found)\nwrites no run directory and no index entry.")


def _seed(text: str) -> int:
    """A `--seed`: a whole number ≥ 0 (numpy's generators take no negative seed)."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise UsageError(f"--seed {text}: expected a whole number ≥ 0")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="arssp-hil", description="HIL test bench for a three-axis aerial-camera "
                     "stabilization platform (ARSSP)")
    parser.add_argument("--version", action="version", version=f"arssp-hil {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = sub.add_parser("run", help="run a bench protocol", formatter_class=_HelpFormatter,
                         description="Run a bench protocol; writes a run directory and indexes it.",
                         epilog=_protocols_epilog())
    run.add_argument("protocol", help=f"one of: {', '.join(registry.names())} (below)")
    run.add_argument("--profile", default=None, help="built-in profile name or YAML path (default: sim)")
    run.add_argument("--controller", default=None, help="pid | cmac-pid | smc | smc-cmac (default: the "
                     "profile's controllers.default; paper-sim: the paper's three variants)")
    run.add_argument("--decoupling", choices=("on", "off", "compare"), default=None,
                     help="compare: off, then on (default: on; paper-sim: the paper's three variants)")
    run.add_argument("--pacing", choices=("lockstep", "realtime"), default=None,
                     help="lockstep: as fast as the devices answer, bit-identical; realtime: the wall clock "
                          "(default: lockstep for virtual devices and external ones declared SYNC-clocked, "
                          "devices.clock: sync; realtime for external devices on the wall clock)")
    run.add_argument("--rt-priority", type=int, default=None, metavar="N",
                     help="realtime pacing: run the loop under SCHED_FIFO priority N where permitted "
                          "(default: normal scheduling)")
    run.add_argument("--cpu", type=int, default=None, metavar="N",
                     help="realtime pacing: pin the loop to CPU N (default: not pinned)")
    run.add_argument("--out", default=None, help="run directory, new or empty (default runs/<UTC time>-<protocol>-<suffix>)")
    run.add_argument("--force", action="store_true", help="--out names a non-empty directory: clear it first")
    run.add_argument("--seed", type=_seed, default=0, help="seed of the virtual bench's noise")
    run.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                     help="override a profile field, e.g. --set axes.pitch.voltage_limit_V=12 "
                          "(repeatable; default: the profile as it is)")
    run.add_argument("--bare", action="store_true", help="run the bare plant model, no virtual buses")
    run.add_argument("--fault", dest="faults", action="append", default=[], metavar="NAME:KEY=VALUE,...",
                     help="inject a fault into the virtual bench, e.g. board-mute:at_s=0.8,axis=pitch "
                          "(repeatable, added to the profile's faults; default: the profile's faults only)")
    run.add_argument("--quiet", action="store_true", help="print only the verdict")
    run.add_argument("--can-log", choices=("candump", "blf", "asc", "none"), default="candump",
                     help="the CAN log's format (blf for Vector tools; none: no log)")
    run.add_argument("--dut", default=None, metavar="SERIAL",
                     help="the device under test's serial number (default: none recorded)")
    run.add_argument("--operator", default=None, metavar="NAME", help="who runs the test (default: login name)")
    run.add_argument("--require-calibration", action="store_true",
                     help="refuse to run when an instrument's calibration_due has passed")
    run.add_argument("--db", default=None, metavar="URL", help="results database to index the run into "
                     "(default $ARSSP_HIL_DB, the profile's results_db, else index.sqlite beside the run directory)")

    report = sub.add_parser("report", help="re-render the reports from a run's recorded data")
    report.add_argument("run_dir", type=Path)

    sim = sub.add_parser("sim", help="virtual devices")
    sim_sub = sim.add_subparsers(dest="sim_command", required=True, parser_class=_Parser)
    serve = sim_sub.add_parser("serve", help="run the virtual devices alone until Ctrl-C")
    serve.add_argument("--profile", default="vcan")
    serve.add_argument("--seed", type=_seed, default=0)
    serve.add_argument("--clock", choices=("wall", "sync"), default=None,
                       help="wall: the devices keep the monotonic clock like hardware; "
                            "sync: they advance one period per SYNC (the bench's lockstep); "
                            "default: the profile's devices.clock, else wall")
    serve.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                       help="override a profile field, e.g. --set devices.can.actuators.interface=udp_multicast")
    serve.add_argument("--state-file", type=Path, default=None, metavar="PATH",
                       help="where to publish the channels and pty paths (default: "
                            "$XDG_RUNTIME_DIR/arssp-hil-serve.json, where `port: auto` looks)")

    devices = sub.add_parser("devices", help="devices of a profile")
    dev_sub = devices.add_subparsers(dest="devices_command", required=True, parser_class=_Parser)
    check = dev_sub.add_parser("check", help="find and identify every device")
    check.add_argument("--profile", default=None)

    faults = sub.add_parser("faults", help="the faults the virtual bench can inject")
    faults_sub = faults.add_subparsers(dest="faults_command", required=True, parser_class=_Parser)
    faults_sub.add_parser("list", help="each fault's name, parameters and the bench's reaction")

    profiles = sub.add_parser("profiles", help="bench profiles")
    prof_sub = profiles.add_subparsers(dest="profiles_command", required=True, parser_class=_Parser)
    prof_sub.add_parser("list", help="the built-in profiles")
    show = prof_sub.add_parser("show", help="a profile after merging and validation, as YAML")
    show.add_argument("name")
    validate = prof_sub.add_parser("validate", help="check a profile file")
    validate.add_argument("path")

    from arssp_hil.campaign.cli import register_cli as register_sweep

    register_sweep(sub, registry.names(), _seed)
    from arssp_hil.imaging.cli import register_cli as register_sharpness

    register_sharpness(sub)
    from arssp_hil.results.cli import register_cli as register_runs

    register_runs(sub)
    from arssp_hil.rig.cli import register_cli as register_rig

    register_rig(sub, _seed)
    return parser


def cmd_run(args) -> int:
    from dataclasses import replace

    from arssp_hil.model.jit import ensure_compiled
    from arssp_hil.progress import make_progress
    from arssp_hil.protocols.runner import RunOptions, preflight, run
    from arssp_hil.report import render
    from arssp_hil.results.indexer import RunIndexer
    from arssp_hil.runtime.calibration import check_calibration
    from arssp_hil.runtime.calibration import warning as calibration_warning
    from arssp_hil.runtime.faults import check_applicable, schedule_from
    from arssp_hil.runtime.provenance import check_label, login_name
    from arssp_hil.runtime.record_json import RECORD_NAME
    from arssp_hil.runtime.rundir import RunDir
    from arssp_hil.runtime.supervisor import unchecked_axes

    protocol = registry.protocol(args.protocol)
    _check_run_args(args)
    profile = load_profile(args.profile, args.overrides)
    _resolve_pacing(args, profile.data)
    dut = check_label("--dut", args.dut)
    operator = check_label("--operator", args.operator) or login_name()
    faults = schedule_from(profile.data["faults"], args.faults)
    check_applicable(faults, "bare" if args.bare else profile.data["backend"],
                     has_instruments=protocol.uses_instruments)
    opts = RunOptions(protocol=args.protocol, profile=profile, out_dir=None, controller=args.controller,
                      decoupling=args.decoupling, pacing=args.pacing, seed=args.seed, bare=args.bare,
                      faults=faults, rt_priority=args.rt_priority, cpu=args.cpu, can_log=args.can_log,
                      dut=dut, operator=operator)
    check = "arssp-hil devices check" + (f" --profile {args.profile}" if args.profile else "")
    preflight(opts, check)   # every refusal before the run directory exists
    for state in check_calibration(profile.data, args.require_calibration):
        if state.expired:
            print(f"arssp-hil: {calibration_warning(state)}", file=sys.stderr)
    for line in unchecked_axes(profile.data):
        print(f"arssp-hil: warning: {line}", file=sys.stderr)
    indexer = RunIndexer.prepare(args.db, profile.data.get("results_db"))
    progress = make_progress(args.quiet)
    try:
        ensure_compiled()  # before the run directory (a kernel that cannot load leaves none); says so on stderr
    except (ImportError, OSError, MemoryError) as exc:
        progress.close()
        raise UsageError(f"cannot load the plant model's compiled kernel ({excerpt(exc) or type(exc).__name__}): "
                         "too little memory or too few file descriptors for this process (ulimit -v / -n)?") from None
    claim = RunDir.claim(args.out, args.protocol, args.force)
    with claim as out:
        indexer.try_open(out.parent)
        opts = replace(opts, out_dir=out)
        refused = False
        try:
            record = run(opts, progress)
        except UsageError:  # refused before the record was written: no run to keep or index
            refused = True
            raise
        finally:
            progress.close()
            if refused or not claim.holds(RECORD_NAME):  # stopped before its record: no run
                claim.discard()   # the directory goes only if it is empty and this claim made it
            else:
                indexer.index(out)
                _say_where_indexed(indexer)
        try:
            render(out)
        except BenchError as exc:
            unrendered = exc
        else:
            unrendered = None
            print_verdict(record, out, args.quiet)
    motors = next((v.motors_stopped for v in reversed(record.variants) if v.motors_stopped), "motors stopped")
    for fault in record.faults:  # exit 1: the run ended, but its data gave no result (identify)
        what = "failed" if record.exit_code == 1 else "stopped"
        print(f"arssp-hil: {what}: {fault.message} ({motors}; data in {out})", file=sys.stderr)
    if unrendered is not None:  # the run is over and recorded; its reports could not be written
        print(f"arssp-hil: stopped: reports not written: {unrendered} (record and data in {out})",
              file=sys.stderr)
        return 3
    return record.exit_code


def _say_where_indexed(indexer) -> None:
    """Name the SQLite index a run went into when `arssp-hil runs` would not read it by default (a
    run `--out` elsewhere is indexed beside its directory; `runs` reads runs/index.sqlite here)."""
    import shlex

    from arssp_hil.results.cli import RUNS_ROOT
    from arssp_hil.results.url import DEFAULT_NAME
    from arssp_hil.text import visible

    if indexer.problem is not None or indexer.setting is not None or indexer.url is None:
        return
    where = Path(indexer.url.database)
    if where.resolve() != (RUNS_ROOT / DEFAULT_NAME).resolve():
        shown = visible(str(where))
        print(f"arssp-hil: indexed in {shown}: `arssp-hil runs list --db {shlex.quote(shown)}` lists it",
              file=sys.stderr)


def _resolve_pacing(args, data: dict) -> None:
    """The run's pacing: --pacing, else the devices' clock's (`default_pacing`); --cpu and
    --rt-priority only with realtime (exit 2); a warning for lockstep against wall-clock devices."""
    from arssp_hil.runtime.pacing import default_pacing, lockstep_warning

    if args.pacing is None:
        args.pacing = default_pacing(data, args.bare)
    for flag, value in (("--cpu", args.cpu), ("--rt-priority", args.rt_priority)):
        if value is not None and args.pacing != "realtime":
            raise UsageError(f"{flag}: applies to --pacing realtime only (this run is {args.pacing})")
    if (warning := lockstep_warning(data, args.pacing, args.bare)) is not None:
        print(f"arssp-hil: warning: {warning}", file=sys.stderr)


def _check_run_args(args) -> None:
    """Refuse --cpu values this process may not use and --rt-priority outside SCHED_FIFO (exit 2)."""
    import os

    if args.cpu is not None and hasattr(os, "sched_getaffinity"):
        allowed = sorted(os.sched_getaffinity(0))
        if args.cpu not in allowed:
            raise UsageError(f"--cpu {args.cpu}: this process may run on CPU {', '.join(map(str, allowed))}")
    if args.rt_priority is not None and hasattr(os, "SCHED_FIFO"):
        low, high = os.sched_get_priority_min(os.SCHED_FIFO), os.sched_get_priority_max(os.SCHED_FIFO)
        if not low <= args.rt_priority <= high:
            raise UsageError(f"--rt-priority {args.rt_priority}: SCHED_FIFO priorities are {low} … {high}")


def print_verdict(record, out: Path, quiet: bool = False) -> None:
    """The measurements (not with `quiet`): a compare run's one off→on table, else a table per
    variant; then one verdict line with its reason (report/answer.py)."""
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    from arssp_hil.report import answer
    from arssp_hil.text import visible

    # not a terminal (a log, a pipe): wide enough for the off→on table, names never cut
    console = Console(highlight=False, soft_wrap=True, width=None if sys.stdout.isatty() else 132)

    def table(title, header, rows):
        t = Table(title=escape(visible(title)), title_justify="left")
        for k, col in enumerate(header):
            t.add_column(col, no_wrap=k == 0)
        for row in rows:
            t.add_row(*(escape(visible(c)) for c in row))
        console.print(t)

    variants = [] if quiet else record.variants
    if record.decoupling == "compare" and len(variants) == 2:
        off, on = variants
        table(f"{off.label} → {on.label}", answer.COMPARE_HEADER,
              answer.compare_rows(off.measurements, on.measurements, digits=4))
    else:
        for variant in (v for v in variants if v.measurements):
            table(variant.label, ("measurement", "value", "unit", "limits", "verdict"),
                  [(m.name, f"{m.value:.4g}", m.unit, answer.limits_text(m), answer.state(m))
                   for m in variant.measurements])
    for line in [] if quiet else registry.for_record(record.protocol).console_lines(record):
        console.print(line)
    verdict = {0: "PASS", 1: "FAIL", 3: "ABORTED"}.get(record.exit_code, str(record.exit_code))
    first = record.faults[0].message.splitlines()[0] if record.faults else None
    labels = {v.slug: v.label for v in record.variants}
    why = answer.reason(verdict, list(record.measurements), visible(first) if first else None,
                        (lambda m: labels.get(m.variant)) if len(record.variants) > 1 else None)
    console.print(escape(f"{record.protocol}: {verdict} — {visible(why)} — report: {visible(out / 'report.html')}"))


def cmd_report(args) -> int:
    from arssp_hil.report import render
    from arssp_hil.report.record import load_run

    paths = render(args.run_dir)
    print("\n".join(str(p) for p in paths))
    run = load_run(args.run_dir)
    if run.cut_off:
        print(f"arssp-hil: {args.run_dir}: the run was cut off before it closed its record (killed or "
              "power lost); the report holds what its files kept", file=sys.stderr)
    return run.record.exit_code if run.record.exit_code is not None else 0


def cmd_profiles(args) -> int:
    import yaml

    if args.profiles_command == "list":
        for name in builtin_names():
            data = load_profile(name).data
            print(f"{name:12s} {data.get('description', '')}")
        return 0
    if args.profiles_command == "show":
        from arssp_hil.password_mask import masked_tree

        print(yaml.safe_dump(masked_tree(load_profile(args.name).data), sort_keys=False), end="")
        return 0
    path = Path(args.path)
    if not path.is_file() and args.path not in builtin_names():
        raise UsageError(f"profile file {args.path!r} not found")
    profile = load_profile(args.path)
    print(f"{args.path}: valid profile {profile.name!r}")
    return 0


def cmd_faults(args) -> int:
    from rich.console import Console
    from rich.table import Table

    from arssp_hil.runtime.faults import describe_faults

    table = Table(title="faults the virtual bench can inject (--fault NAME:KEY=VALUE,... or profile `faults:`)",
                  title_justify="left")
    for col in ("fault", "parameters (defaults)", "bench reaction", "what happens"):
        table.add_column(col)
    for row in describe_faults():
        table.add_row(*row)
    Console(highlight=False, soft_wrap=True).print(table)
    return 0


def cmd_sim(args) -> int:
    from arssp_hil.runtime.pacing import devices_clock
    from arssp_hil.sim.serve import serve

    profile = load_profile(args.profile, args.overrides)
    return serve(profile, seed=args.seed, clock=args.clock or devices_clock(profile.data),
                 state_path=args.state_file)


def cmd_devices(args) -> int:
    from arssp_hil.runtime.devices import check_devices

    return check_devices(load_profile(args.profile))


COMMANDS = {"run": cmd_run, "report": cmd_report, "profiles": cmd_profiles, "sim": cmd_sim,
            "devices": cmd_devices, "faults": cmd_faults}


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        parser = build_parser()
        if not argv:
            parser.print_help()
            return 0
        args = parser.parse_args(argv)
        handler = COMMANDS.get(args.command) or args.func
        code = handler(args)
        sys.stdout.flush()  # here, where a closed pipe is caught, not at the interpreter's exit
        return code
    except ProfileError as exc:
        for problem in exc.problems[:MAX_PROBLEMS_SHOWN]:
            print(f"arssp-hil: profile error: {problem}", file=sys.stderr)
        if len(exc.problems) > MAX_PROBLEMS_SHOWN:
            print(f"arssp-hil: profile error: … and {len(exc.problems) - MAX_PROBLEMS_SHOWN} more problems",
                  file=sys.stderr)
        return exc.exit_code
    except BenchError as exc:
        print(f"arssp-hil: {'error' if exc.exit_code == 2 else 'stopped'}: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("arssp-hil: stopped: interrupted", file=sys.stderr)
        return 3
    except BrokenPipeError:
        return _closed_pipe()
    except Exception as exc:  # noqa: BLE001 - the last resort: a bug, shown in full
        if (problem := resource_problem(exc)) is not None:
            print(f"arssp-hil: stopped: {problem}", file=sys.stderr)
            return 3
        traceback.print_exc()
        return EXIT_INTERNAL


def _closed_pipe() -> int:
    """The reader of our output went away (`| head`): end quietly (Python's documented recipe: the
    rest of the output to devnull, so the flush at exit cannot fail again)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass
    return EXIT_CLOSED_PIPE


if __name__ == "__main__":
    sys.exit(main())
