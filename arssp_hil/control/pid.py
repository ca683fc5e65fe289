"""PID per axis with a filtered derivative, anti-windup and output saturation (SPEC §3 `pid`).

- P and I act on the error e = θ_ref − θ.
- D acts on the measurement: the measured rate passes a first-order low-pass at
  `derivative_filter_hz`; the reference enters the D term only through its own rate θ_ref', so a
  step (whose reference rate is 0) gives no derivative kick while a moving reference is followed.
- Anti-windup, both classic guards: the integral (held in volts, ki ∫e dt) is clamped to
  ±`integral_limit_V`, and it is not integrated while the output is saturated and the error would
  drive it further into saturation (conditional integration).
- The output is clipped to ±`output_limit_V` (the axis voltage limit when built by the control law).
  It is all correction (`correction_V`: what a CMAC beside it learns, see `cmac_control.py`).
"""

from __future__ import annotations

import math

from arssp_hil.control.nominal import AxisMeas, AxisRef


def lowpass_gain(dt_s: float, cutoff_hz: float) -> float:
    """Smoothing gain a of the first-order filter y += a (x − y) (backward Euler), 0 < a ≤ 1."""
    tau_s = 1.0 / (2.0 * math.pi * cutoff_hz)
    return dt_s / (dt_s + tau_s)


class PID:
    """u = kp e + ki ∫e + kd (θ_ref' − LPF(θ')), clamped integral, clipped output, volts."""

    def __init__(self, kp: float, ki: float, kd: float, dt_s: float, derivative_filter_hz: float,
                 integral_limit_V: float, output_limit_V: float = math.inf):
        self.kp, self.ki, self.kd = float(kp), float(ki), float(kd)
        self.dt_s = float(dt_s)
        self.integral_limit_V = float(integral_limit_V)
        self.output_limit_V = float(output_limit_V)
        self._a = lowpass_gain(self.dt_s, derivative_filter_hz)
        self.reset()

    def reset(self) -> None:
        """Forget the integral and the derivative filter's state."""
        self.integral_V = 0.0
        self.correction_V = 0.0
        self._rate_f = None

    def step(self, ref: AxisRef, meas: AxisMeas) -> float:
        """One control period: the voltage for reference `ref` and measurement `meas`."""
        e = ref.angle_rad - meas.angle_rad
        if self._rate_f is None:
            self._rate_f = meas.rate_rad_s
        else:
            self._rate_f += self._a * (meas.rate_rad_s - self._rate_f)
        u_pd = self.kp * e + self.kd * (ref.rate_rad_s - self._rate_f)
        limit = self.output_limit_V
        u_before = u_pd + self.integral_V
        saturated = u_before >= limit or u_before <= -limit
        if not saturated or (e > 0.0) != (u_before > 0.0):
            lim = self.integral_limit_V
            self.integral_V = min(lim, max(-lim, self.integral_V + self.ki * e * self.dt_s))
        u = min(limit, max(-limit, u_pd + self.integral_V))
        self.correction_V = u
        return u
