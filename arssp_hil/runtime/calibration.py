"""Instrument calibration dates: which of the bench's instruments are past their `calibration_due`.

A profile may give `calibration_due: YYYY-MM-DD` on `devices.turntable`, `devices.autocollimator`
and `devices.sensor_boards` (the gyros and encoders). An instrument is expired from the day after its
due date. Every instrument of the profile counts, whatever the protocol: a bench with an instrument
out of calibration is out of calibration. An expired instrument is a warning on the console, in the
record (`calibration`, and a note) and in the report; with `--require-calibration` or the profile's
`require_calibration: true` it is a refusal (exit 2) before anything moves.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import asdict, dataclass

from arssp_hil.errors import UsageError

INSTRUMENTS = ("turntable", "autocollimator", "sensor_boards")


@dataclass(frozen=True)
class CalibrationState:
    """One instrument's calibration due date (ISO) and whether it had passed on `checked` (ISO)."""

    instrument: str
    due: str
    checked: str
    expired: bool

    def as_dict(self) -> dict:
        return asdict(self)

    def warning(self) -> str:
        return f"warning: {self.instrument} calibration expired: due {self.due} (run on {self.checked})"


def as_date(value) -> dt.date:
    """A profile's date: a YAML date, or an ISO `YYYY-MM-DD` string."""
    if isinstance(value, dt.datetime):
        return value.date()
    if isinstance(value, dt.date):
        return value
    return dt.date.fromisoformat(str(value))


def calibration_states(data: dict, today: dt.date | None = None) -> list[CalibrationState]:
    """Every instrument of profile `data` that has a `calibration_due`, as of `today` (local date)."""
    today = today or dt.date.today()
    out = []
    for name in INSTRUMENTS:
        due = data["devices"][name].get("calibration_due")
        if due is not None:
            due = as_date(due)
            out.append(CalibrationState(name, due.isoformat(), today.isoformat(), today > due))
    return out


def check_calibration(data: dict, require: bool, today: dt.date | None = None) -> list[CalibrationState]:
    """The calibration states; with `require` (or the profile's `require_calibration`) an expired
    instrument is a UsageError naming each one and its due date."""
    states = calibration_states(data, today)
    expired = [s for s in states if s.expired]
    if expired and (require or data.get("require_calibration", False)):
        names = "; ".join(f"devices.{s.instrument}.calibration_due {s.due} has passed" for s in expired)
        why = "--require-calibration" if require else "require_calibration: true"
        raise UsageError(f"{names} (today is {expired[0].checked}): {why} refuses a run with an "
                         "instrument out of calibration")
    return states
