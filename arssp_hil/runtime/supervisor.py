"""The safety supervisor: checked inside every control cycle, it trips the run on the first hazard.

Trips (each raises `SafetyTrip` with one line saying what happened): an axis outside its profile
angle limits, a voltage command that is not finite or beyond its limit, an axis driven hard that does
not move (stuck encoder or jammed axis), sensor frames missing for more than `max_missing_cycles`
consecutive cycles, the turntable interlock opening; and the operator's stop (SIGINT, SIGTERM,
SIGHUP: `request_stop`), raised as `OperatorStop`, a `SafetyTrip` of its own name. An
amplifier's EMCY and its own state are not checked here: `BenchCan.collect` raises them in the same
cycle, an EMCY as a typed `AmplifierFault`, a statusword out of OPERATION ENABLED, a warning bit or
a heartbeat that lapsed or left NMT OPERATIONAL as `DriveStateFault` (drivers/can_drive_watch.py);
a drive's missing TPDO is a missing frame here. What to do on a trip — the drives to their safe
state, the turntable safe, the data flushed — is the session's and the protocol's `finally`, so it
happens whatever trips.
"""

from __future__ import annotations

import math

import numpy as np

from arssp_hil import AXES
from arssp_hil.control.knowledge import controller_model
from arssp_hil.errors import OperatorStop, SafetyTrip
from arssp_hil.units import deg_to_rad, rad_to_deg


class Supervisor:
    """Per-cycle safety checks against the profile's `axes` limits."""

    def __init__(self, data: dict, max_missing_cycles: int = 5):
        axes = data["axes"]
        self.low_rad = np.array([deg_to_rad(axes[a]["limits_deg"][0]) for a in AXES])
        self.high_rad = np.array([deg_to_rad(axes[a]["limits_deg"][1]) for a in AXES])
        self.u_max_V = np.array([axes[a]["voltage_limit_V"] for a in AXES])
        self.max_missing_cycles = max_missing_cycles
        self.missing_run = 0
        self._stop_reason: str | None = None
        self._stuck_cycles = [0, 0, 0]
        self._stuck_ref_rad = [0.0, 0.0, 0.0]
        breakaway_V = np.array(breakaway_voltages_V(data))
        self._driven_V = np.maximum(self.STUCK_VOLTAGE_FRACTION * self.u_max_V,
                                    STUCK_BREAKAWAY_MARGIN * breakaway_V).tolist()
        # the per-cycle checks compare Python floats (numpy scalars cost more than the comparisons)
        self._low, self._high = self.low_rad.tolist(), self.high_rad.tolist()
        self._u_limit_V = (self.u_max_V * (1 + 1e-9)).tolist()

    def request_stop(self, reason: str) -> None:
        """The operator's stop: the next check raises `OperatorStop` (safe to call from a signal handler)."""
        self._stop_reason = reason

    def check_sample(self, t_s: float, encoder_rad, missing) -> None:
        if self._stop_reason:
            raise OperatorStop(f"stopped at t = {t_s:.3f} s: {self._stop_reason}")
        if missing:
            self.missing_run += 1
            if self.missing_run > self.max_missing_cycles:
                raise SafetyTrip(f"sensor frames missing for {self.missing_run} consecutive cycles at "
                                 f"t = {t_s:.3f} s: {', '.join(missing)}")
            return
        self.missing_run = 0
        for i, angle in enumerate(np.asarray(encoder_rad).tolist()):
            if not self._low[i] <= angle <= self._high[i]:
                axis = AXES[i]
                raise SafetyTrip(
                    f"{axis} axis at {rad_to_deg(encoder_rad[i]):.2f}° is outside its limits "
                    f"[{rad_to_deg(self.low_rad[i]):.1f}°, {rad_to_deg(self.high_rad[i]):.1f}°] at t = {t_s:.3f} s")

    def check_command(self, t_s: float, u_V) -> None:
        for i, u in enumerate(np.asarray(u_V).tolist()):
            if not math.isfinite(u) or abs(u) > self._u_limit_V[i]:
                axis = AXES[i]
                raise SafetyTrip(f"{axis} voltage command {u_V[i]:.3f} V exceeds its limit "
                                 f"±{self.u_max_V[i]:.1f} V at t = {t_s:.3f} s")

    STUCK_VOLTAGE_FRACTION = 0.5  # of the axis's voltage limit
    STUCK_CYCLES = 20
    STUCK_MOTION_RAD = 1e-7

    def check_motion(self, t_s: float, encoder_rad, u_V) -> None:
        """A stuck encoder or a jammed axis: an axis commanded for `STUCK_CYCLES` cycles at ≥ half its
        voltage limit and ≥ `STUCK_BREAKAWAY_MARGIN` × the voltage that breaks it free in the
        controllers' model, whose encoder has not moved by `STUCK_MOTION_RAD`, cannot be real, so
        the run is stopped. Where the limit is below that voltage the check is off (`unchecked_axes`)."""
        cycles, ref = self._stuck_cycles, self._stuck_ref_rad
        for i, (u, angle) in enumerate(zip(np.asarray(u_V).tolist(), np.asarray(encoder_rad).tolist())):
            if abs(u) >= self._driven_V[i] and abs(angle - ref[i]) < self.STUCK_MOTION_RAD:
                cycles[i] += 1
                if cycles[i] >= self.STUCK_CYCLES:
                    raise SafetyTrip(f"{AXES[i]} axis: stuck encoder or jammed axis — commanded "
                                     f"{u:+.1f} V for {self.STUCK_CYCLES} cycles without moving at t = {t_s:.3f} s")
            else:
                cycles[i], ref[i] = 0, angle

    def check_interlock(self, t_s: float, closed: bool) -> None:
        if not closed:
            raise SafetyTrip(f"turntable interlock opened at t = {t_s:.3f} s")


STUCK_BREAKAWAY_MARGIN = 2.0  # an axis driven this many times its breakaway voltage must move


def breakaway_voltages_V(data: dict) -> list[float]:
    """Per axis, the voltage at rest that gives the model's breakaway torque at the axis,
    R F_m / (n k_t) (no back-EMF at rest): what the controllers believe frees the joint."""
    model = controller_model(data)
    return [float(model["motors"][a]["R_ohm"]) * float(model["friction"][a]["F_m_Nm"])
            / (float(model["motors"][a]["n"]) * float(model["motors"][a]["k_t"])) for a in AXES]


def unchecked_axes(data: dict) -> list[str]:
    """One line per axis whose voltage limit is below `STUCK_BREAKAWAY_MARGIN` × its breakaway
    voltage: the stuck-axis check cannot tell friction from a jam there, so it is off for it (and
    the axis may not move at all)."""
    lines = []
    for axis, breakaway_V in zip(AXES, breakaway_voltages_V(data)):
        limit_V, needed_V = data["axes"][axis]["voltage_limit_V"], STUCK_BREAKAWAY_MARGIN * breakaway_V
        if limit_V < needed_V:
            lines.append(f"axes.{axis}.voltage_limit_V {limit_V:g} V is below {needed_V:.3g} V, "
                         f"{STUCK_BREAKAWAY_MARGIN:g} × the {breakaway_V:.3g} V that frees {axis} in the "
                         "controllers' model (R·F_m/(n·k_t)): "
                         f"{axis} may not move, and the stuck-axis check is off for it")
    return lines
