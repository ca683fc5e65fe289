"""The `arssp-hil rig` commands."""

from __future__ import annotations

from arssp_hil import AXES


def register_cli(sub, seed_type) -> None:
    """Add `rig jog` to the top-level subparsers `sub`."""
    rig = sub.add_parser("rig", help="bring-up commands for a rig")
    rig_sub = rig.add_subparsers(dest="rig_command", required=True, parser_class=type(rig))
    jog = rig_sub.add_parser("jog", help="first motion: a small open-loop pulse each way on one axis, "
                             "the encoder and gyro sign checks, then the turntable's axis against it")
    jog.add_argument("axis", choices=AXES, help="the axis to move")
    jog.add_argument("--torque-limit", type=float, required=True, metavar="PCT",
                     help="the pulse, in %% of the axis's voltage_limit_V (on a CST drive the torque it gives)")
    jog.add_argument("--seconds", type=float, default=1.0, metavar="S",
                     help="the whole jog: +pulse, rest, -pulse, rest, a quarter each (default 1)")
    jog.add_argument("--profile", default=None, help="built-in profile name or YAML path (default: sim)")
    jog.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                     help="override a profile field (repeatable)")
    jog.add_argument("--pacing", choices=("lockstep", "realtime"), default=None,
                     help="default: as a run on this profile (realtime for wall-clock external devices)")
    jog.add_argument("--seed", type=seed_type, default=0, help="seed of the virtual bench's noise")
    jog.add_argument("--no-table", action="store_true",
                     help="skip the turntable check (roll, pitch: the table turns that axis at 2 °/s)")
    jog.set_defaults(func=cmd_jog)


def cmd_jog(args) -> int:
    from arssp_hil.profile import load_profile
    from arssp_hil.rig.jog import jog, table

    profile = load_profile(args.profile, args.overrides)
    check = "arssp-hil devices check" + (f" --profile {args.profile}" if args.profile else "")
    result = jog(profile, args.axis, args.torque_limit, args.seconds, seed=args.seed, pacing=args.pacing,
                 check_command=check, table=not args.no_table)
    print(table(result, args.torque_limit))
    return 0
