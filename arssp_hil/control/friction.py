"""Friction compensation per axis: the Stribeck torque as a feedforward voltage (SPEC §3).

u = R/(n k_t) · ([F_c + (F_m − F_c) e^(−|v|/v_s)] tanh(v/v_smooth) + k_v v), v the measured axis
rate. tanh(v/v_smooth) replaces sgn(v) so that the compensation passes zero speed smoothly instead
of chattering between ±F_m on sensor noise; v_smooth = `smooth_rate_rad_s`.
"""

from __future__ import annotations

import math

from arssp_hil.model.friction import StribeckParams, sliding_friction_Nm
from arssp_hil.model.motor import MotorParams


class FrictionCompensator:
    """The voltage that supplies the Stribeck friction torque at axis rate v."""

    def __init__(self, stribeck: StribeckParams, motor: MotorParams, smooth_rate_rad_s: float):
        self.stribeck = stribeck
        self.smooth_rate_rad_s = float(smooth_rate_rad_s)
        self._volt_per_Nm = motor.volts_per_Nm

    def reset(self) -> None:
        """Stateless: nothing to reset."""

    def step(self, rate_rad_s: float) -> float:
        """Compensation voltage at measured axis rate `rate_rad_s`, V."""
        sign = math.tanh(rate_rad_s / self.smooth_rate_rad_s)
        return self._volt_per_Nm * sliding_friction_Nm(self.stribeck, rate_rad_s, sign)
