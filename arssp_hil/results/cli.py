"""`arssp-hil runs list|show|trend|index`, and the index update around `arssp-hil run`.

The database is `--db`, else ARSSP_HIL_DB, else `runs/index.sqlite` (url.py). A query of a
database that does not exist yet is an error (exit 2), never a new empty file. The database code
is imported when a command runs, so building the CLI's parser stays cheap."""

from __future__ import annotations

import argparse
import fcntl
import os
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

from arssp_hil.errors import UsageError
from arssp_hil.text import visible

RUNS_ROOT = Path("runs")
INDEX_BATCH = 200  # runs written per transaction by `runs index`
DB_HELP = "results database: a file path, sqlite:///PATH or postgresql://… (default $ARSSP_HIL_DB, else runs/index.sqlite)"


def register_cli(subparsers) -> argparse.ArgumentParser:
    """Add `runs` to the CLI's subparsers; its handler is `func`."""
    runs = subparsers.add_parser("runs", help="the results database of indexed runs")
    sub = runs.add_subparsers(dest="runs_command", required=True, parser_class=type(runs))
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--db", default=None, help=DB_HELP)
    lst = sub.add_parser("list", parents=[common], help="indexed runs, oldest first")
    lst.add_argument("--dut", help="only runs of this DUT serial")
    lst.add_argument("--protocol", help="only runs of this protocol")
    lst.add_argument("--since", type=_since, help="only runs started at or after DATE (YYYY-MM-DD[THH:MM[:SS]], UTC)")
    lst.add_argument("--failed", action="store_true", help="only runs that did not pass (FAIL or ABORTED)")
    show = sub.add_parser("show", parents=[common], help="one run: facts, measurements, devices")
    show.add_argument("run", help="run name, directory, id or a unique start of its name")
    trend = sub.add_parser("trend", parents=[common], help="a measurement over time, printed and plotted")
    trend.add_argument("measurement")
    trend.add_argument("--dut", help="only runs of this DUT serial")
    trend.add_argument("--plot", type=Path, default=None, help="PNG to write (default ./trend-MEASUREMENT.png)")
    index = sub.add_parser("index", parents=[common], help="(re)index run directories into the database")
    index.add_argument("dirs", nargs="+", metavar="DIR", help="a run directory, or a folder of run directories")
    runs.set_defaults(func=cmd_runs)
    return runs


def _since(text: str) -> datetime:
    try:
        value = datetime.fromisoformat(text)
    except ValueError:
        raise UsageError(f"--since {text!r}: expected a date YYYY-MM-DD or YYYY-MM-DDTHH:MM[:SS] (UTC)") from None
    if value.tzinfo is not None:
        value = value.astimezone(timezone.utc).replace(tzinfo=None)
    return value


def cmd_runs(args) -> int:
    from arssp_hil.results import url as db_url
    from arssp_hil.results.database import ResultsDB

    url = db_url.resolve(db_url.chosen_setting(args.db), RUNS_ROOT)
    if args.runs_command == "index":
        return _index(args, url)
    with ResultsDB.open(url, create=False) as db:
        return {"list": _list, "show": _show, "trend": _trend}[args.runs_command](args, db)


def _list(args, db) -> int:
    rows = db.list_runs(dut=args.dut, protocol=args.protocol, since=args.since, failed=args.failed)
    if not rows:
        print(f"no indexed run matches (of {db.count_runs()} in {db.name})", file=sys.stderr)
        return 0
    print(f"{'id':>5}  {'started (UTC)':19}  {'protocol':17}  {'dut':12}  {'verdict':17}  run")
    for r in rows:
        verdict = r.verdict + (" (cut off)" if r.cut_off else f" (exit {r.exit_code})")
        print(f"{r.id:>5}  {_when(r.started):19}  {visible(r.protocol):17}  {visible(r.dut or '—'):12}  "
              f"{verdict:17}  {visible(r.name)}")
    return 0


def _show(args, db) -> int:
    run = db.find_run(args.run)
    if run is None:
        raise UsageError(f"no indexed run {args.run!r} in {db.name} (see `arssp-hil runs list`)")
    variants, measurements, devices = db.details(run.id)
    facts = [("run", run.name), ("directory", run.run_dir), ("protocol", run.protocol),
             ("profile", f"{run.profile} ({run.profile_source})"), ("dut", run.dut), ("operator", run.operator),
             ("controller", run.controller), ("decoupling", run.decoupling), ("pacing", run.pacing),
             ("backend", run.backend), ("seed", run.seed), ("started", _when(run.started)),
             ("finished", _when(run.finished) if run.finished else "— (cut off: killed before it closed its record)"),
             ("verdict", f"{run.verdict} (exit {run.exit_code})"), ("faults", run.faults),
             ("first fault", run.first_fault), ("indexed", _when(run.indexed_at))]
    for key, value in facts:
        if value is not None:
            print(f"{key + ':':12} {visible(value)}")
    for v in [*variants, None]:
        mine = [m for m in measurements if m.slug == (v.slug if v else None)]
        if v is None and not mine:
            continue
        print(f"\n{visible(v.label) if v else 'across variants'}"
              + (f" ({v.cycles_recorded} cycles)" if v and v.cycles_recorded else ""))
        for m in mine:
            print(f"  {visible(m.name):32} {_value(m.value):>12} {visible(m.unit):6} {_limits(m.low, m.high):24} "
                  f"{_state(m.name, m.value, m.low, m.high)}{' (rebuilt)' if m.rebuilt else ''}")
    if devices:
        print("\ndevices")
        for d in devices:
            identity = ", ".join(f"{k} {getattr(d, k)}" for k in ("vendor", "product", "revision", "serial", "firmware")
                                 if getattr(d, k) is not None) or "identity not recorded"
            print(visible(f"  {d.slug or 'run':24} {d.role:14} {d.axis or '':8} {d.mode or '':8} {d.end_state or '':24} "
                          f"{identity}"))
    return 0


def _state(name: str, value: float | None, low: float | None, high: float | None) -> str:
    """An indexed measurement's verdict as the report says it: PASS, FAIL, — (no limits), did not
    settle or no value (`report.answer.state`)."""
    from arssp_hil.report.answer import state
    from arssp_hil.runtime.record import Measurement

    return state(Measurement(name, float("nan") if value is None else float(value), "", low, high))


def _trend(args, db) -> int:
    from arssp_hil.results.trend_plot import plot_trend

    rows = db.trend(args.measurement, dut=args.dut)
    if not rows:
        known = db.measurement_names()
        where = f" for DUT {args.dut!r}" if args.dut else ""
        raise UsageError(f"no values of measurement {args.measurement!r}{where} in {db.name}; "
                         f"indexed measurements: {', '.join(known) or 'none'}")
    print(f"{'started (UTC)':19}  {'run':40}  {'dut':12}  {'variant':28}  {'value':>12}  {'limits':22}")
    for r in rows:
        print(f"{_when(r.started):19}  {visible(r.run):40}  {visible(r.dut or '—'):12}  {visible(r.variant or '—'):28}  "
              f"{_value(r.value):>12}  {_limits(r.low, r.high):22}  {visible(r.unit)}  {_state(args.measurement, r.value, r.low, r.high)}")
    plot = args.plot or Path(f"trend-{args.measurement}.png")
    try:
        plot_trend(rows, args.measurement, plot, f" — DUT {args.dut}" if args.dut else "")
    except OSError as exc:
        raise UsageError(f"{plot}: cannot write the plot ({exc.strerror or exc})") from None
    print(f"plot: {plot}")
    return 0


def _index(args, url) -> int:
    """Index the run directories named. A bad record (one the reader refuses, or one whose rows the
    database refuses) is one `bad record` line naming it and the field, and the others are indexed:
    exit 1; a DIR that holds no run directory is exit 2."""
    from arssp_hil.results.database import ResultsDB
    from arssp_hil.results.source import read_run
    from arssp_hil.results.url import shown

    found, problems = run_dirs(args.dirs)
    if url.get_backend_name() == "sqlite":
        try:
            Path(url.database).parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UsageError(f"{url.database}: cannot create the index there ({exc.strerror or exc})") from None
    started = time.perf_counter()
    batch, bad, running = [], [], 0
    for run_dir in found:
        if in_progress(run_dir):
            running += 1
            print(f"arssp-hil: {visible(run_dir)}: still running (its own run indexes it at its end)", file=sys.stderr)
            continue
        try:
            batch.append((run_dir, read_run(run_dir)))
        except UsageError as exc:
            bad.append(str(exc))
    indexed = []
    with ResultsDB.open(url) as db:
        for start in range(0, len(batch), INDEX_BATCH):
            part = batch[start:start + INDEX_BATCH]
            indexed += _index_part(db, part, bad)
    for problem in problems:
        print(f"arssp-hil: error: {visible(problem)}", file=sys.stderr)
    for problem in bad:
        print(f"arssp-hil: bad record: {visible(problem)}; not indexed", file=sys.stderr)
    cut_off = sum(rows.run["cut_off"] for rows in indexed)
    skipped = len(problems) + len(bad)
    print(f"indexed {len(indexed)} runs ({cut_off} cut off) into {shown(url)} in {time.perf_counter() - started:.2f} s"
          + (f"; {running} still running" if running else "") + (f"; {skipped} not indexed" if skipped else ""))
    return 2 if problems else 1 if bad else 0


def _index_part(db, part: list, bad: list) -> list:
    """Write one batch of (run_dir, rows) in one transaction; if the database refuses it, each run on its
    own, a run it refuses added to `bad`. The rows written. A database that refuses every run of the
    batch is the database's problem: its error is raised."""
    from arssp_hil.results.database import ResultsDBError

    try:
        db.index_all([rows for _, rows in part])
        return [rows for _, rows in part]
    except ResultsDBError as exc:
        first = exc
    written, refused = [], []
    for run_dir, rows in part:
        try:
            db.index(rows)
            written.append(rows)
        except ResultsDBError as exc:
            refused.append(f"{run_dir / 'record.json'}: the database refuses its rows ({exc})")
    if not written and len(part) > 1:
        raise first
    bad += refused
    return written


def run_dirs(dirs) -> tuple[list[Path], list[str]]:
    """The run directories named: each DIR holding a record.json, else each of its subdirectories
    that holds one; and a problem line for each DIR that is neither."""
    found, problems = [], []
    for text in dirs:
        path = Path(text)
        if (path / "record.json").is_file():
            found.append(path)
        elif path.is_dir():
            inner = sorted(p for p in path.iterdir() if (p / "record.json").is_file())
            found += inner
            if not inner:
                problems.append(f"{path}: no run directory there (no record.json in it or its subdirectories)")
        else:
            problems.append(f"{path}: no such directory")
    return found, problems


def in_progress(run_dir: Path) -> bool:
    """Whether a run still holds the directory's lock (runtime/rundir.py)."""
    lock = run_dir / ".lock"
    try:
        fd = os.open(lock, os.O_RDONLY | os.O_NONBLOCK | os.O_NOFOLLOW)  # a FIFO or link there: no wait
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except OSError:
        return True
    finally:
        os.close(fd)
    return False


def _when(value) -> str:
    return value.strftime("%Y-%m-%d %H:%M:%S") if value else "—"


def _value(value) -> str:
    return "—" if value is None else f"{value:.6g}"


def _limits(low, high) -> str:
    return "" if low is None and high is None else f"[{_value(low)}, {_value(high)}]"
