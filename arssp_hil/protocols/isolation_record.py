"""isolation's record extension: its plan, and per variant the frequency points it measured.

Schema 4: the quantity is the attenuation 20·log10(base / residual) (`attenuation_db`, band limits on
`<axis>_attenuation_db`); an older record's `isolation_db` = 20·log10(residual / base) and its band
limits read converted (`from_schema`), its measurements as recorded.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from arssp_hil.runtime.record import RunRecord, VariantRecord, when_set


def _as_attenuation(raw, version: int):
    """A schema < 4 point or band in schema 4's terms: `isolation_db` (residual / base) as
    `attenuation_db` (its negative), a band's `<axis>_isolation_db: [lo, hi]` as
    `<axis>_attenuation_db: [-hi, -lo]`."""
    if version >= 4 or not isinstance(raw, dict):
        return raw
    out = dict(raw)
    if "isolation_db" in out:
        value = out.pop("isolation_db")
        out["attenuation_db"] = -value if _number(value) else value
    limits = out.get("limits")
    if isinstance(limits, dict):
        out["limits"] = {k.replace("_isolation_db", "_attenuation_db"): _flipped(v) if k.endswith("_isolation_db") else v
                         for k, v in limits.items()}
    return out


def _number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _flipped(pair):
    if not (isinstance(pair, list) and len(pair) == 2):
        return pair
    return [None if v is None else -v if _number(v) else v for v in reversed(pair)]


@dataclass(slots=True)
class IsolationPoint:
    """isolation: one frequency on one axis — the fitted base and boresight-residual amplitudes (rad)
    and attenuation_db = 20·log10(base / residual), positive when the residual is below the base."""

    axis: str
    frequency_hz: float
    base_amplitude_rad: float
    residual_amplitude_rad: float
    attenuation_db: float

    from_schema = staticmethod(_as_attenuation)


@dataclass(slots=True)
class IsolationBand:
    """One frequency band of isolation's limits: low ≤ f < high (Hz), and the limits on its points."""

    band_hz: tuple[float, float]
    limits: dict[str, tuple[float | None, float | None]]

    from_schema = staticmethod(_as_attenuation)


@dataclass(slots=True)
class IsolationPlan:
    """isolation's plan, so `report` can judge the completed points of a cut-off run."""

    axes: list[str]
    frequencies_hz: list[float]
    bands: list[IsolationBand]


@dataclass(slots=True)
class IsolationRecord(RunRecord):
    isolation_plan: IsolationPlan | None = field(default=None, metadata=when_set())


@dataclass(slots=True)
class IsolationVariant(VariantRecord):
    isolation: list[IsolationPoint] | None = field(default=None, metadata=when_set())
