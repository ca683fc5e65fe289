"""Encoders cross-checked against the gyros and the turntable: a stuck encoder is a safety stop.

Each gyro measures its frame's inertial rate, g = K(θ) ω_b + L(θ) θ' (`kinematics.gyro_matrices`), so
with the base rate known the gyros give the joint rates, θ' = L⁻¹(g − K ω_b); the gyros alone cannot
separate θ' from ω_b. The base rate comes from the turntable's reported angles: between two reports
(`end_interval` where the angles were read, then `base_report` with them, every instrument poll) the base turned by Δ, at the mean rate Δ / Δt. Over each such
interval the encoders' displacement is compared with the gyros' joint displacement, and the
disagreements of the last `WINDOW_INTERVALS` intervals are summed per axis: an encoder that does not
follow its axis (stuck, slipping, counting wrong) piles up the whole axis motion there and trips
the run once the sum passes `DISAGREEMENT_RAD`.

Why these numbers: in pointing-accuracy the base slews between steps at `move_rate_deg_s` (20°/s on
`sim`), so a stuck encoder disagrees by 0.35 rad/s, past 2 mrad in the first poll of a move; a gyro bias of b rad/s adds b × 0.5 s to the sum, so the
degrade-only gyro faults (`gyro-bias-step` 1e-3 rad/s, `gyro-noise-burst` σ 1e-3 rad/s) stay a
quarter of the threshold and below — only a bias beyond 4 mrad/s (0.23°/s, a broken gyro) would trip.
The interval's small-angle approximations (K, L at the interval's end, the base rate constant over
20–50 ms) cost well under 0.1 mrad per interval in the platform's ±10° range. An interval with a
missing sensor frame (the sample held) is left out. Without a turntable (paper-sim, the bare
model's base motion) there is no base rate, and only the jammed-axis check of the supervisor runs.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from arssp_hil import AXES
from arssp_hil.model.gyro_output import mean_rates
from arssp_hil.errors import SafetyTrip
from arssp_hil.model.base_motion import euler_base_state
from arssp_hil.model.kinematics import gyro_matrices
from arssp_hil.units import rad_to_deg

_ZERO3 = np.zeros(3)


class EncoderGyroCheck:
    """Sums, per axis, how far the encoders and the gyros (less the base rate) disagree; the gyros
    integrated by the boards' `gyro_output` rule, as the estimator does."""

    DISAGREEMENT_RAD = 2.0e-3
    WINDOW_INTERVALS = 10  # at the session's 50 ms poll: the last 0.5 s

    def __init__(self, dt_s: float, *, gyro_output: str):
        self._mean_rates = mean_rates(gyro_output, "EncoderGyroCheck")
        self.dt_s = float(dt_s)
        self._window = deque(maxlen=self.WINDOW_INTERVALS)
        self._start = None  # (t_s, encoder_rad, base_angles_rad) at the interval's first report
        self._end = None  # (t_s, encoder_rad, gyro joint integral, valid) where the interval ended
        self._gyro_joint_rad = np.zeros(3)  # ∫ L⁻¹ g dt over the interval
        self._encoder_rad = None  # the latest sample's encoder angles
        self._valid = True
        self._last_joint = None  # sampled rates: the previous sample's gyro joint rates, for the trapezoid

    def observe(self, encoder_rad, gyro_rad_s, missing) -> None:
        """One cycle's sample (every cycle, after the supervisor's sample check)."""
        if missing:
            self._valid = False
            self._last_joint = None
            return
        g = np.asarray(gyro_rad_s, dtype=float)
        self._encoder_rad = np.array(encoder_rad, dtype=float)
        sp = math.sin(self._encoder_rad[1])
        joint = np.array([g[0], g[1], g[2] + sp * g[0]])
        if self._mean_rates:   # the period's mean rate: its turn
            self._gyro_joint_rad += joint * self.dt_s
            return
        # rates at the SYNCs: the trapezoid between this sample and the last — the rectangle rule on
        # samples lags half a period, (v_end − v_start)·dt/2 per window, 3 mrad at the 3 rad/s swings
        # of identify's azimuth multisine, a false trip
        last = joint if self._last_joint is None else self._last_joint
        self._gyro_joint_rad += 0.5 * (joint + last) * self.dt_s
        self._last_joint = joint

    def end_interval(self, t_s: float) -> None:
        """The turntable's angles were read in this cycle, at bench time `t_s`: the interval the next
        `base_report` closes ends here, and the samples from now on count into the next one."""
        encoder = None if self._encoder_rad is None else self._encoder_rad.copy()
        self._end = (t_s, encoder, self._gyro_joint_rad, self._valid)
        self._gyro_joint_rad = np.zeros(3)
        self._valid = True

    def base_report(self, base_angles_rad) -> None:
        """The turntable's reported base angles [roll, pitch, 0] (rad), read where `end_interval` was
        last called: closes the interval since the last report and trips if the window's
        disagreement is too large."""
        base = np.asarray(base_angles_rad, dtype=float)
        end, self._end = self._end, None
        if end is None or end[1] is None:
            return
        t_s, encoder, gyro_joint_rad, valid = end
        if self._start is not None and valid:
            t0, enc0, base0 = self._start
            span_s = t_s - t0
            if span_s > 0:
                rate = (base - base0) / span_s
                omega_b = euler_base_state(0.5 * (base + base0), rate, _ZERO3).omega_b
                k, _ = gyro_matrices(encoder)
                sp = math.sin(encoder[1])
                kw = k @ omega_b * span_s
                gyro_joint = gyro_joint_rad - np.array([kw[0], kw[1], kw[2] + sp * kw[0]])
                self._window.append((encoder - enc0) - gyro_joint)
                self._check(t_s)
        self._start = (t_s, encoder, base)

    def _check(self, t_s: float) -> None:
        total = np.abs(np.sum(self._window, axis=0))
        worst = int(np.argmax(total))
        if total[worst] > self.DISAGREEMENT_RAD:
            raise SafetyTrip(
                f"{AXES[worst]} axis: encoder disagrees with the gyros and the turntable by "
                f"{rad_to_deg(total[worst]):.3f}° over the last {len(self._window)} turntable reports "
                f"(stuck or slipping encoder) at t = {t_s:.3f} s")
