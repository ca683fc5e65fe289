"""A run directory as the index's rows. The one place the index reads `record.json`: through the
typed record's reader (`report/record.py`'s `load_run` over `runtime/record_json.py`'s `read_record`).

Every row is fitted to its table's columns (`_Fitter`): text with its control characters escaped
(`text.visible`, so the index holds only printable text), no longer than its column, whole numbers
within the column's range (INTEGER 32-bit, BIGINT 64-bit), so a record writes on SQLite and
PostgreSQL alike; a value that does not fit is a UsageError naming the record and the field."""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from sqlalchemy import BigInteger, Integer, String, Table

from arssp_hil.errors import UsageError
from arssp_hil.report.record import load_run
from arssp_hil.results import schema
from arssp_hil.runtime.record import VariantRecord
from arssp_hil.runtime.record_json import INT64, RECORD_NAME
from arssp_hil.text import excerpt, visible

INT32 = (-(2**31), 2**31 - 1)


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
    fit = _Fitter(Path(run_dir) / RECORD_NAME)
    row = fit(schema.runs, "", {
        "run_dir": str(Path(run_dir).resolve()), "name": Path(run_dir).resolve().name,
        "protocol": run.protocol, "dut": record.dut, "operator": record.operator,
        **{key: _text(getattr(record, key) or None) for key in ("profile", "profile_source", "controller",
                                                               "decoupling", "pacing", "backend")},
        "seed": record.seed, "started": _time(record.started), "finished": _time(record.finished),
        "passed": bool(record.passed), "exit_code": record.exit_code,
        "verdict": run.verdict, "cut_off": run.cut_off, "faults": len(faults),
        "first_fault": faults[0].message if faults else None,
    })
    variants, devices = [], []
    for position, v in enumerate(run.variants):
        where = f"variants[{position}]."
        variants.append(fit(schema.variants, where, {
            "position": position, "slug": v.slug, "label": v.label, "controller": v.controller,
            "decoupling": v.decoupling, "counts": v.counts, "completed": v.completed,
            "cycles_recorded": v.cycles_recorded, "backend": v.backend}))
        devices += [(variants[-1]["slug"], fit(schema.devices, f"{where}devices ({d['role']} {d['axis'] or ''}).", d))
                    for d in _devices(v)]
    rebuilt = {id(m) for m in run.rebuilt}
    measurements = [(None if m.variant is None else visible(m.variant),
                     fit(schema.measurements, f"measurement {excerpt(m.name, 40)}: ", {
                         "name": m.name, "value": None if math.isnan(m.value) else m.value, "unit": m.unit,
                         "low": m.low, "high": m.high, "passed": m.passed, "rebuilt": id(m) in rebuilt}))
                    for m in run.measurements]
    return RunRows(row, variants, measurements, devices)


@functools.cache
def _limits(table: Table) -> dict:
    """Each column's limit: a text column's length (None: unbounded), a whole-number column's range."""
    def limit(column):
        if isinstance(column.type, Integer):
            return INT64 if isinstance(column.type, BigInteger) else INT32
        return column.type.length if isinstance(column.type, String) else None
    return {column.name: limit(column) for column in table.columns}


_FIELD = {"run_dir": "the run directory", "name": "the run directory's name",
          "first_fault": "faults[0].message"}  # a runs column → the record field it comes from


class _Fitter:
    """Fits rows to their table's columns (the module docstring); `path` names the record in errors."""

    def __init__(self, path: Path):
        self.path = path

    def __call__(self, table: Table, where: str, row: dict) -> dict:
        names = _FIELD if table is schema.runs else {}
        limits = _limits(table)
        return {key: self._value(limits[key], value, where + names.get(key, key)) for key, value in row.items()}

    def _value(self, limit, value, field: str):
        if isinstance(value, str):
            value = visible(value)
            if limit is not None and len(value) > limit:
                self._refuse(field, f"{len(value)} characters, the index holds at most {limit}")
        elif isinstance(value, int) and not isinstance(value, bool) and isinstance(limit, tuple):
            if not limit[0] <= value <= limit[1]:
                self._refuse(field, f"{value} does not fit the index ({limit[0]} … {limit[1]})")
        return value

    def _refuse(self, field: str, why: str):
        raise UsageError(visible(f"{self.path}: {field}: {why}"))


def _devices(variant: VariantRecord) -> list[dict]:
    """A variant's devices: the amplifiers' modes and end states, the instruments' end state, and each
    device's identity as it reported it at start-up (`devices`)."""
    modes = variant.amplifier_modes or {}
    states = variant.amplifier_end_states or {}
    ids = variant.devices or {}
    amplifiers, boards = _object(ids.get("amplifiers")), _object(ids.get("sensor_boards"))
    out = [{"role": "amplifier", "axis": axis, "mode": _text(modes.get(axis)), "end_state": _text(states.get(axis)),
            **_identity(amplifiers.get(axis))}
           for axis in dict.fromkeys([*modes, *states, *amplifiers])]
    out += [{"role": "sensor-board", "axis": axis, "mode": None, "end_state": None, **_identity(identity)}
            for axis, identity in boards.items()]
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
    identity = _object(identity)
    revision = identity.get("revision", identity.get("hardware_revision"))
    return {"vendor": _text(identity.get("vendor_id", identity.get("maker"))),
            "product": _text(identity.get("product_code", identity.get("model"))),
            "revision": _text(revision), "serial": _text(identity.get("serial")),
            "firmware": _text(identity.get("software_version", identity.get("firmware")))}


def _object(value) -> dict:
    """`value` if it is a JSON object, else none (`devices` is free-form in the record)."""
    return value if isinstance(value, dict) else {}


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
