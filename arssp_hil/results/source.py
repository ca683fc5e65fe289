"""A run directory as the index's rows. The one place the index reads `record.json`: through the
typed record's reader (`report/record.py`'s `load_run` over `runtime/record.py`'s `read_record`)."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from arssp_hil.report.record import load_run
from arssp_hil.runtime.record import VariantRecord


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
        "protocol": run.protocol, "dut": record.dut, "operator": record.operator,
        **{key: _text(getattr(record, key) or None) for key in ("profile", "profile_source", "controller",
                                                               "decoupling", "pacing", "backend")},
        "seed": record.seed, "started": _time(record.started), "finished": _time(record.finished),
        "passed": bool(record.passed), "exit_code": record.exit_code,
        "verdict": run.verdict, "cut_off": run.cut_off, "faults": len(faults),
        "first_fault": faults[0].message if faults else None,
    }
    variants, devices = [], []
    for position, v in enumerate(run.variants):
        variants.append({"position": position, "slug": v.slug, "label": v.label, "controller": v.controller,
                         "decoupling": v.decoupling, "counts": v.counts, "completed": v.completed,
                         "cycles_recorded": v.cycles_recorded, "backend": v.backend})
        devices += [(v.slug, d) for d in _devices(v)]
    rebuilt = {id(m) for m in run.rebuilt}
    measurements = [(m.variant, {"name": m.name, "value": None if math.isnan(m.value) else m.value,
                                 "unit": m.unit, "low": m.low, "high": m.high, "passed": m.passed,
                                 "rebuilt": id(m) in rebuilt})
                    for m in run.measurements]
    return RunRows(row, variants, measurements, devices)


def _devices(variant: VariantRecord) -> list[dict]:
    """A variant's devices: the amplifiers' modes and end states, the instruments' end state, and each
    device's identity as it reported it at start-up (`devices`, issue #14 part 2)."""
    modes = variant.amplifier_modes or {}
    states = variant.amplifier_end_states or {}
    ids = variant.devices or {}
    out = [{"role": "amplifier", "axis": axis, "mode": _text(modes.get(axis)), "end_state": _text(states.get(axis)),
            **_identity((ids.get("amplifiers") or {}).get(axis))}
           for axis in dict.fromkeys([*modes, *states, *(ids.get("amplifiers") or {})])]
    out += [{"role": "sensor-board", "axis": axis, "mode": None, "end_state": None, **_identity(identity)}
            for axis, identity in (ids.get("sensor_boards") or {}).items()]
    if variant.turntable_end_state is not None or "turntable" in ids:
        end = variant.turntable_end_state
        out.append({"role": "turntable", "axis": None, "mode": None,
                    "end_state": None if end is None else json.dumps(end, sort_keys=True),
                    **_identity(ids.get("turntable"))})
    if variant.autocollimator_data or "autocollimator" in ids:
        out.append({"role": "autocollimator", "axis": None, "mode": None, "end_state": None,
                    **_identity(ids.get("autocollimator"))})
    return out


def _identity(identity: dict | None) -> dict:
    """The index's identity columns from a device's recorded identity (absent: none)."""
    identity = identity or {}
    revision = identity.get("revision", identity.get("hardware_revision"))
    return {"vendor": _text(identity.get("vendor_id", identity.get("maker"))),
            "product": _text(identity.get("product_code", identity.get("model"))),
            "revision": _text(revision), "serial": _text(identity.get("serial")),
            "firmware": _text(identity.get("software_version", identity.get("firmware")))}


def _text(value) -> str | None:
    return None if value is None else str(value)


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
