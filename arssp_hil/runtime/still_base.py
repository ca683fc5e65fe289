"""Did the base stand still between two turntable polls? (docs/control.md "Pointing drift").

The estimator's still-base correction (`StateEstimator.base_still`) needs, for each poll interval,
to know that the base did not move. `StillBase.report` says it did not when, at both ends of the
interval, no table axis reports `moving` (status bit 2: its motion profile not at rest) and every
axis's reported angle changed by at most the tolerance. A tolerance, not exact equality: a real
table's encoder at rest dithers by a count or so (servo hold jitter), so equal readings are rare.
Both conditions, because each misses what the other sees: the status is sampled only at the ends
(a move that starts and stops in between shows in the angles), and a sine's turning point or a
creep can change the angle less than the tolerance while the table moves (the status says so).

The default tolerance, 1″: above twice the table's own in-position window (0.0001° = 0.36″: two
readings of an axis holding inside it differ by up to 0.72″), and below the 1.8″ that its slowest
commanded rate (0.01°/s) covers in one 50 ms poll, so the angles alone reveal every commanded motion
even if the status bit were wrong. `tolerance_problem` holds a profile to the second bound.
"""

from __future__ import annotations

from arssp_hil.units import arcsec_to_rad, deg_to_rad, rad_to_arcsec

INSTRUMENT_POLL_CYCLES = 50  # the session reads the instruments every this many control periods
DEFAULT_TOLERANCE_ARCSEC = 1.0


class StillBase:
    """The still-base decision, one turntable poll at a time."""

    def __init__(self, tolerance_rad: float):
        self.tolerance_rad = float(tolerance_rad)
        self._last = None  # (angles, moving) at the previous poll

    @classmethod
    def from_profile(cls, data: dict) -> "StillBase":
        """From `devices.turntable.still_tolerance_arcsec` (default `DEFAULT_TOLERANCE_ARCSEC`)."""
        tolerance = data["devices"]["turntable"].get("still_tolerance_arcsec", DEFAULT_TOLERANCE_ARCSEC)
        return cls(arcsec_to_rad(tolerance))

    def report(self, angles_rad, moving: bool) -> bool:
        """This poll's reported angles (rad) and whether any axis reports moving: True when the base
        stood still over the interval since the previous poll (False for the first)."""
        angles = tuple(angles_rad)
        last, self._last = self._last, (angles, bool(moving))
        if last is None:
            return False
        before, was_moving = last
        return not (moving or was_moving) and all(abs(a - b) <= self.tolerance_rad for a, b in zip(angles, before))


def tolerance_problem(tolerance_arcsec: float, sample_time_s: float, min_rate_deg_s: float) -> str | None:
    """Why a tolerance would take the table's slowest commanded motion (`min_rate_deg_s`, its command
    table's) for rest, or None."""
    poll_s = INSTRUMENT_POLL_CYCLES * sample_time_s
    slowest_arcsec = rad_to_arcsec(deg_to_rad(min_rate_deg_s) * poll_s)
    if tolerance_arcsec < slowest_arcsec:
        return None
    return (f"must be below {slowest_arcsec:.3g}″, the angle the turntable's slowest rate "
            f"({min_rate_deg_s:g}°/s) covers in one instrument poll ({poll_s * 1e3:g} ms): "
            f"a move that slow would be taken for rest wherever the table does not report it moving, "
            f"got {tolerance_arcsec:g}")
