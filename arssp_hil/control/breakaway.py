"""Breakaway compensation per axis: a torque ramp that frees a joint stuck off its reference.

Friction compensation (`friction.py`) follows the measured joint rate, so at rest it gives nothing;
the SMC inside its boundary layer asks for about η c e/δ0 · J — for a 0.05″ error 1e-4 N·m against
sim pitch's 0.06 N·m breakaway — and a frame that stops a few hundredths of an arcsecond off its
reference stays there (docs/control.md "Breakaway compensation"). Once the reference has held (its
rate and acceleration 0), the joint has been at rest (|θ'| < `rest_rate_rad_s`) and the controlled
error outside ±`error_rad` on the same side for `wait_s`, this block adds a torque toward the
reference that grows by `ramp_breakaways_per_s` × F_m per second (F_m the model's breakaway torque),
at most `CAP_BREAKAWAYS` × F_m. It drops to 0, and the wait starts over, in the period the reference
moves, the joint moves, or the error changes sign or comes inside ±`error_rad`. So a joint that stays
stuck breaks free just above its breakaway torque, moves a little, sticks again, and the ramp repeats
until the error is inside the band; one that sticks for a moment (a velocity reversal under a moving
base) is left alone. Part of friction compensation: off when it is.
"""

from __future__ import annotations

import math

from arssp_hil.model.friction import StribeckParams
from arssp_hil.model.motor import MotorParams


class BreakawayRamp:
    """The ramp above; `step` returns its voltage for one period."""

    CAP_BREAKAWAYS = 1.5  # the most the ramp adds, in the model's breakaway torques: frees a joint
    # whose true breakaway is up to 50 % above the model's

    def __init__(self, stribeck: StribeckParams, motor: MotorParams, dt_s: float, error_rad: float,
                 ramp_breakaways_per_s: float, rest_rate_rad_s: float, wait_s: float):
        self.error_rad = float(error_rad)
        self.rest_rate_rad_s = float(rest_rate_rad_s)
        self._step_Nm = float(ramp_breakaways_per_s) * stribeck.F_m_Nm * float(dt_s)
        self._cap_Nm = self.CAP_BREAKAWAYS * stribeck.F_m_Nm
        self._volt_per_Nm = motor.volts_per_Nm
        self._wait_periods = math.ceil(float(wait_s) / float(dt_s) - 1e-9)  # whole periods, at least wait_s
        self.reset()

    def reset(self) -> None:
        """No ramp under way, no wait counted."""
        self.torque_Nm = 0.0
        self._toward = 0.0  # the side of the reference toward which the stuck joint is to move
        self._stuck_periods = 0

    def step(self, error_rad: float, ref_rate_rad_s: float, ref_accel_rad_s2: float,
             joint_rate_rad_s: float) -> float:
        """The ramp's voltage this period, V, from the controlled error (measured − reference), the
        reference's rate and acceleration and the measured joint rate θ'."""
        torque = self.torque_Nm
        if (ref_rate_rad_s != 0.0 or ref_accel_rad_s2 != 0.0
                or abs(joint_rate_rad_s) >= self.rest_rate_rad_s or abs(error_rad) <= self.error_rad):
            self._toward, self._stuck_periods, torque = 0.0, 0, 0.0
        else:
            toward = -1.0 if error_rad > 0.0 else 1.0
            if toward != self._toward:  # stuck on this side from now on
                self._toward, self._stuck_periods, torque = toward, 0, 0.0
            self._stuck_periods += 1
            if self._stuck_periods > self._wait_periods:
                torque = toward * min(self._cap_Nm, abs(torque) + self._step_Nm)
        self.torque_Nm = torque
        return self._volt_per_Nm * torque
