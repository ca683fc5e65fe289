"""Making measurements: a `Measurement` (runtime/record.py: name, value, unit, limits, passed — OpenHTF
style) from a profile's limits."""

from __future__ import annotations

from arssp_hil.runtime.record import Measurement

__all__ = ["Measurement", "measure"]


def measure(name: str, value: float, unit: str, limits: dict | None = None) -> Measurement:
    """A Measurement whose limits come from a profile's `limits` mapping (name → [low, high])."""
    low, high = (limits or {}).get(name, (None, None))
    return Measurement(name, float(value), unit, low, high)
