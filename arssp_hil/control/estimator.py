"""State estimate from the sensor boards: encoder angles and gyro rates (SPEC §2, §3).

- θ: the encoder angles as read.
- θ': backward difference of the encoder angles through a first-order low-pass at `rate_filter_hz`
  (zero on the first period after `reset()`).
- the gyro bias b, estimated while the base is still (below); every use of the gyros is g − b.
- ω_b: the base rate recovered from the gyros, K⁻¹(g − b − L θ') (`kinematics.base_rate_from_gyros`).
- inertial angles of the three frames about their own axes, for pointing: the gyros integrated
  every period including the first, from the encoder angles at t = 0 (the base taken as level): a
  base that starts turning in the first period counts from t = 0, as the boresight does. The rule
  is the board's (`gyro_output`, drivers/README.md "Sensor board"): a board that reports each
  period's mean rate (`mean`) gives the period's turn as mean × dt, exactly, whatever the frame did
  within the period; a board that samples the rate at the SYNC (`sample`) is integrated by the
  trapezoid rule from the gyros at rest before the first period, which misses motion between two
  samples — a joint that sticks mid-period while the base still turns (docs/control.md). The encoders at t = 0 are not read; the bench
  starts at rest, so near t = 0 each joint moves as θ₀ + ½ α t², and the first two readings give
  θ₀ = (4 θ₁ − θ₂) / 3 (θ₁ when nothing moved; exact for a constant acceleration from rest): the
  origin is taken as θ₁ in the first period and corrected by (θ₁ − θ₂) / 3 in the second. Taking
  θ₁ itself counted the first period's joint motion twice, once in the encoders and once in the
  gyros (0.2″ on pitch when the first move starts at once, docs/control.md). For sampled rates,
  the trapezoid, not the rectangle rule: the rectangle rule on samples is off by dt/2 · Δω for a
  gimbal frame still settling when the base comes to rest — 0.1–0.2″ per pointing step (measured,
  docs/control.md).

Still-base correction (`base_still`): whoever knows when the base stood still — the session, at
each instrument poll, from the turntable's moving flags and reported angles (`runtime/still_base.py`:
no axis moving at either end, each angle within `devices.turntable.still_tolerance_arcsec`) — says
so for the interval since its last report (`end_interval`: where the angles were read). With the
base still each frame turns in inertial space by exactly what its encoders say, L(θ) Δθ (the gyro equation with ω_b = 0), so the integral's error over that interval is known:
it is taken out of the inertial angles at once, and a fraction `bias_gain` of it, divided by the
interval, goes into the bias estimate. The correction uses the turntable only as "it did not move",
never its absolute angle (±15″ rotation accuracy, far outside the pointing budget): with no still
interval (a turning base) the estimate runs on the gyros alone, as before.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from arssp_hil.control.pid import lowpass_gain
from arssp_hil.model.gyro_output import mean_rates
from arssp_hil.model.kinematics import base_rate_from_gyros


class StateEstimate(NamedTuple):
    """One period's estimate; all (3,) arrays in axis order roll, pitch, azimuth."""

    theta: np.ndarray                # axis angles, rad
    theta_dot: np.ndarray            # axis rates, rad/s
    omega_b: np.ndarray              # base inertial rate in base coordinates, rad/s
    inertial_angle_rad: np.ndarray   # each frame's inertial angle about its own axis, rad
    inertial_rate_rad_s: np.ndarray  # each frame's inertial rate about its own axis (gyros − bias), rad/s


class StateEstimator:
    """Encoders + gyros → `StateEstimate`, once per control period; `base_still` between periods.
    `gyro_output`: what the boards' rates are, `mean` over the period or `sample` at the SYNC."""

    def __init__(self, dt_s: float, *, gyro_output: str, rate_filter_hz: float = 150.0,
                 bias_gain: float = 0.3):
        self._mean_rates = mean_rates(gyro_output, "StateEstimator")
        self.dt_s = float(dt_s)
        self._a = lowpass_gain(self.dt_s, rate_filter_hz)
        self.bias_gain = float(bias_gain)
        self.reset()

    def reset(self) -> None:
        """Forget the rate filter, the integrated inertial angles and the bias estimate."""
        self._prev_theta = None
        self._rate = [0.0, 0.0, 0.0]
        self._inertial = None
        self._second = False            # the next period is the second: the origin's correction
        self._prev_g = [0.0, 0.0, 0.0]  # sampled rates: the gyros before the first period, at rest
        self.bias_rad_s = np.zeros(3)
        self._ended = None  # (∫ (g − b) dt, Σ L(θ) Δθ, periods) of the interval `end_interval` ended
        self._open_interval()

    def _open_interval(self) -> None:
        self._gyro_sum = [0.0, 0.0, 0.0]   # ∫ (g − b) dt since the last report
        self._still_sum = [0.0, 0.0, 0.0]  # Σ L(θ) Δθ: the frames' inertial turn if the base was still
        self._periods = 0

    def step(self, encoder_rad, gyro_rad_s) -> StateEstimate:
        """The estimate for this period's encoder angles (3,) and gyro rates (3,), rad and rad/s.
        (Per component in Python floats, written out: numpy's per-call overhead dominates on
        3-vectors, and so would a comprehension's.)"""
        theta = np.asarray(encoder_rad, dtype=float).tolist()
        g0, g1, g2 = np.asarray(gyro_rad_s, dtype=float).tolist()
        b0, b1, b2 = self.bias_rad_s.tolist()
        g = [g0 - b0, g1 - b1, g2 - b2]
        if self._mean_rates:   # each period's mean rate: its turn exactly
            dt = self.dt_s
            turn = (dt * g[0], dt * g[1], dt * g[2])
        else:                  # rates at the SYNCs: the trapezoid
            half_dt, p = 0.5 * self.dt_s, self._prev_g
            turn = (half_dt * (g[0] + p[0]), half_dt * (g[1] + p[1]), half_dt * (g[2] + p[2]))
            self._prev_g = g
        prev = self._prev_theta
        if prev is not None:
            d0, d1, d2 = theta[0] - prev[0], theta[1] - prev[1], theta[2] - prev[2]
            if self._second:  # the origin θ₀ = (4 θ₁ − θ₂) / 3, not θ₁ (module doc)
                x = self._inertial
                self._inertial = [x[0] - d0 / 3.0, x[1] - d1 / 3.0, x[2] - d2 / 3.0]
                self._second = False
            a, dt, r = self._a, self.dt_s, self._rate
            self._rate = [r[0] + a * (d0 / dt - r[0]), r[1] + a * (d1 / dt - r[1]), r[2] + a * (d2 / dt - r[2])]
            # L(θ) Δθ (kinematics.gyro_matrices): the frames' inertial turn were the base still
            s_ = self._still_sum
            self._still_sum = [s_[0] + d0, s_[1] + d1, s_[2] + (d2 - math.sin(theta[1]) * d0)]
            y = self._gyro_sum
            self._gyro_sum = [y[0] + turn[0], y[1] + turn[1], y[2] + turn[2]]
            self._periods += 1
        self._prev_theta = theta
        if self._inertial is None:  # the bench starts at rest: θ₁ for now, corrected next period
            self._inertial, self._second = theta, True
        x = self._inertial
        self._inertial = [x[0] + turn[0], x[1] + turn[1], x[2] + turn[2]]
        return StateEstimate(np.array(theta), np.array(self._rate), base_rate_from_gyros(theta, self._rate, g),
                             np.array(self._inertial), np.array(g))

    def end_interval(self) -> None:
        """The interval the next `base_still` judges ends at this period (where the base's angles
        were read); the periods after it count into the next interval."""
        # (an interval ended and never judged is left as it is, as if the base had moved)
        self._ended = (self._gyro_sum, self._still_sum, self._periods)
        self._open_interval()

    def base_still(self, still: bool) -> None:
        """The base stood still (True) or may have moved (False) over the interval ended by the last
        `end_interval` (without one: the periods since the last call): a still interval corrects the
        inertial angles and the bias estimate (module doc)."""
        if self._ended is None:
            self.end_interval()
        (gyro_sum, still_sum, periods), self._ended = self._ended, None
        if still and periods and self._inertial is not None:
            error = [x - y for x, y in zip(gyro_sum, still_sum)]
            self._inertial = [x - e for x, e in zip(self._inertial, error)]
            self.bias_rad_s = self.bias_rad_s + self.bias_gain * np.array(error) / (periods * self.dt_s)
