"""`arssp-hil sweep PROTOCOL [run options] --runs N --vary SPEC … [--workers K | --scheduler ADDR] --out DIR`."""

from __future__ import annotations

import argparse
from pathlib import Path

MAX_WORKERS = 256  # local run processes at once


def register_cli(subparsers, protocol_names, seed_type) -> argparse.ArgumentParser:
    p = subparsers.add_parser("sweep", help="a campaign of runs over drawn profile parameters")
    p.add_argument("protocol", help=f"one of: {', '.join(protocol_names)}")
    p.add_argument("--profile", default=None, help="built-in profile name or YAML path (default: sim)")
    p.add_argument("--controller", default=None)
    p.add_argument("--decoupling", choices=("on", "off", "compare"), default=None)
    p.add_argument("--bare", action="store_true", help="every run on the bare plant model")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a profile value for every run (before the draws)")
    p.add_argument("--fault", dest="faults", action="append", default=[], metavar="NAME:KEY=VALUE,...",
                   help="inject a fault into every run, as `run --fault`")
    p.add_argument("--runs", type=int, default=1, metavar="N", help="runs (at every grid point)")
    p.add_argument("--vary", action="append", default=[], metavar="PATH=SPEC",
                   help="PATH=±20%%, PATH=a..b or PATH=[v1,v2]; * matches any key at one level")
    p.add_argument("--seed", type=seed_type, default=0, help="the campaign seed: every draw follows from it")
    engines = p.add_mutually_exclusive_group()
    engines.add_argument("--workers", type=int, default=None, metavar="K",
                         help="local worker processes (default: the number of cores)")
    engines.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT", help="a Dask scheduler")
    p.add_argument("--metric", default=None, help="the main measurement (default: the protocol's first)")
    p.add_argument("--out", required=True, type=Path, help="the campaign directory (resumable)")
    p.add_argument("--quiet", action="store_true", help="print only the verdict")
    p.set_defaults(func=cmd_sweep)
    return p


def cmd_sweep(args) -> int:
    from arssp_hil.campaign.sweep import SweepOptions, sweep
    from arssp_hil.errors import UsageError
    from arssp_hil.progress import make_progress
    from arssp_hil.protocols.registry import protocol

    protocol(args.protocol)
    if args.workers is not None and not 1 <= args.workers <= MAX_WORKERS:
        raise UsageError(f"--workers: expected 1 to {MAX_WORKERS} (each a run process), got {args.workers}")
    opts = SweepOptions(protocol=args.protocol, out=args.out, runs=args.runs, vary=args.vary, seed=args.seed,
                        profile=args.profile, overrides=args.overrides, controller=args.controller,
                        decoupling=args.decoupling, bare=args.bare, faults=args.faults, workers=args.workers,
                        scheduler=args.scheduler, metric=args.metric)
    progress = make_progress(args.quiet)
    try:
        return sweep(opts, progress)
    finally:
        progress.close()
