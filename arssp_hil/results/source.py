"""A run directory as the index's rows. The one place the index reads `record.json`: through
`report/record.py`'s reader today (json plus its checks), the typed record later."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from arssp_hil.report.record import load_run


@dataclass(frozen=True)
class RunRows:
    """One run's rows: `variants` in order; measurements and devices carry their variant's slug or None."""

    run: dict
    variants: list[dict]
    measurements: list[tuple[str | None, dict]]
    devices: list[tuple[str | None, dict]]


def read_run(run_dir) -> RunRows:
    """The rows of RUN_DIR (UsageError naming the file if it is not a run directory)."""
    run = load_run(run_dir)
    record = run.record
    faults = run.faults
    row = {
        "run_dir": str(Path(run_dir).resolve()), "name": Path(run_dir).resolve().name,
        "protocol": run.protocol, "dut": _text(record.get("dut")), "operator": _text(record.get("operator")),
        **{key: _text(record.get(key)) for key in ("profile", "profile_source", "controller", "decoupling",
                                                    "pacing", "backend")},
        "seed": record.get("seed") if isinstance(record.get("seed"), int) else None,
        "started": _time(record.get("started")), "finished": _time(record.get("finished")),
        "passed": bool(record.get("passed")), "exit_code": _int(record.get("exit_code")),
        "verdict": run.verdict, "cut_off": run.cut_off, "faults": len(faults),
        "first_fault": _text(faults[0].get("message")) if faults and isinstance(faults[0], dict) else None,
    }
    raw_variants = {v.get("slug"): v for v in record.get("variants") or [] if isinstance(v, dict)}
    variants, devices = [], []
    for position, v in enumerate(run.variants):
        raw = raw_variants.get(v.slug, {})
        variants.append({"position": position, "slug": v.slug, "label": v.label, "controller": v.controller,
                         "decoupling": v.decoupling, "counts": raw.get("counts"), "completed": v.completed,
                         "cycles_recorded": _int(raw.get("cycles_recorded")), "backend": _text(raw.get("backend"))})
        devices += [(v.slug, d) for d in _devices(raw)]
    rebuilt = {id(m) for m in run.rebuilt}
    measurements = [(m.variant, {"name": m.name, "value": None if math.isnan(m.value) else m.value,
                                 "unit": m.unit, "low": m.low, "high": m.high, "passed": m.passed,
                                 "rebuilt": id(m) in rebuilt})
                    for m in run.measurements]
    return RunRows(row, variants, measurements, devices)


def _devices(variant: dict) -> list[dict]:
    """What a variant's record says of its devices today: the amplifiers' modes and end states, the
    instruments' end state (identities come with issue #14 part 2)."""
    modes = variant.get("amplifier_modes") or {}
    states = variant.get("amplifier_end_states") or {}
    out = [{"role": "amplifier", "axis": axis, "mode": _text(modes.get(axis)), "end_state": _text(states.get(axis))}
           for axis in dict.fromkeys([*modes, *states])]
    if variant.get("turntable_end_state") is not None:
        out.append({"role": "turntable", "axis": None, "mode": None,
                    "end_state": json.dumps(variant["turntable_end_state"], sort_keys=True)})
    if variant.get("autocollimator_data"):
        out.append({"role": "autocollimator", "axis": None, "mode": None, "end_state": None})
    return out


def _text(value) -> str | None:
    return None if value is None else str(value)


def _int(value) -> int | None:
    return value if isinstance(value, int) and not isinstance(value, bool) else None


def _time(value) -> datetime | None:
    """An ISO 8601 time of the record as naive UTC (the columns' convention); None if absent or bad."""
    if not isinstance(value, str):
        return None
    try:
        parsed = datetime.fromisoformat(value.replace("Z", "+00:00"))
    except ValueError:
        return None
    if parsed.tzinfo is not None:
        parsed = parsed.astimezone(timezone.utc).replace(tzinfo=None)
    return parsed
