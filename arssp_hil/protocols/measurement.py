"""Making measurements: a `Measurement` (runtime/record.py: name, value, unit, limits, passed — OpenHTF
style) from a profile's limits, and the before/after notes of a compare run."""

from __future__ import annotations

from arssp_hil.runtime.record import Measurement, RunRecord

__all__ = ["Measurement", "compare_notes", "measure"]


def measure(name: str, value: float, unit: str, limits: dict | None = None) -> Measurement:
    """A Measurement whose limits come from a profile's `limits` mapping (name → [low, high])."""
    low, high = (limits or {}).get(name, (None, None))
    return Measurement(name, float(value), unit, low, high)


def compare_notes(record: RunRecord, suffix: str, fmt: str) -> None:
    """In a before/after (compare) record, add a note per measurement ending in `suffix`:
    `name: decoupling off X → on Y` with the values formatted by `fmt` (e.g. "{:.2f}″")."""
    if len(record.variants) != 2:
        return
    off, on = ({m.name: m.value for m in v.measurements} for v in record.variants)
    for name in sorted(off):
        if name.endswith(suffix) and name in on:
            record.notes.append(f"{name}: decoupling off {fmt.format(off[name])} → on {fmt.format(on[name])}")
