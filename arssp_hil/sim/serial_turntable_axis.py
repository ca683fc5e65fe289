"""One turntable axis moving in virtual time within the paper's Table 1 limits (SI inside).

The axis holds the angle its encoder reports (`angle_rad`), its rate and acceleration. Every mode
computes a desired rate for the end of each substep; the rate then moves towards it by at most
`accel_rad_s2 · h`, is capped at `max_rate_rad_s`, and near either end of travel is capped by the
braking curve, so the axis stops at the limit instead of passing it. Within a substep the
acceleration is constant: the rate changes linearly and the angle advances by its exact integral,
(rate_old + rate_new)/2 · h, so the motion is continuous (`motion_at` gives it at any moment of the
last `advance`; the plant samples its base there at every RK4 stage). The braking curve is the
exact discrete-time one for that motion — the largest end rate of this substep from which steps of
a·h down to rest cover, with this substep's own (rate_old + rate_new)/2 · h, no more than the
distance left — so positioning ends exactly on the demand (the last step's rate 2·error/h −
rate_old, which is 0 there), without overshoot or chatter.

Rotation accuracy (±15″) is the difference between the true angle of the table top and the angle the
encoder reports: a smooth cyclic error `e(θ) = 0.8·accuracy·sin(2πθ/10° + φ)` (φ from the seed), well
inside the bound; `true_motion()` adds it (and its derivatives) to the encoder's motion.
"""

import math

from arssp_hil.units import deg_to_rad

ERROR_PERIOD_RAD = deg_to_rad(10.0)
ERROR_FRACTION = 0.8
SINE_GAIN_1_S = 20.0  # position-error feedback that pulls the sine mode onto its demand
MAX_SUBSTEP_S = 0.001
LANDING_TOLERANCE_RAD = 1e-12  # a stop this close to the demand or the limit lands on it exactly


class TurntableAxis:
    def __init__(self, angle_limit_rad, max_rate_rad_s, accel_rad_s2, accuracy_rad, in_position_rad,
                 error_phase_rad):
        self.angle_limit_rad = angle_limit_rad
        self.max_rate_rad_s = max_rate_rad_s
        self.accel_rad_s2 = accel_rad_s2
        self.in_position_rad = in_position_rad
        self._error_amplitude_rad = ERROR_FRACTION * accuracy_rad
        self._error_phase_rad = error_phase_rad
        self.mode = "OFF"
        self.angle_rad = 0.0
        self.rate_rad_s = 0.0
        self.accel_now_rad_s2 = 0.0
        self.target_rad = 0.0
        self.slew_rate_rad_s = max_rate_rad_s
        self.rate_demand_rad_s = 0.0
        self.sine = (0.0, 0.0, 0.0, 0.0)  # center_rad, amplitude_rad, omega_rad_s, t0_s
        self._knots = [(0.0, 0.0)]   # (angle, rate) at the substep boundaries of the last advance
        self._moved = False          # a knot's rate was not 0
        self._knot_h = 0.0

    def set_mode(self, mode: str, t_s: float) -> None:
        """Enter a mode holding still where the axis is (a demand follows)."""
        self.mode = mode
        self.target_rad = self.angle_rad
        self.rate_demand_rad_s = 0.0
        self.sine = (self.angle_rad, 0.0, 0.0, t_s)

    def start_sine(self, amplitude_rad: float, omega_rad_s: float, t_s: float) -> None:
        self.sine = (self.angle_rad, amplitude_rad, omega_rad_s, t_s)

    def in_position(self) -> bool:
        return (self.mode == "POS" and abs(self.target_rad - self.angle_rad) <= self.in_position_rad
                and self.rate_rad_s == 0.0)

    def at_limit(self) -> bool:
        return abs(self.angle_rad) >= self.angle_limit_rad - 1e-12

    def advance(self, t_s: float, dt_s: float) -> None:
        """Move for dt_s of virtual time starting at t_s (in substeps of at most 1 ms)."""
        steps = max(1, math.ceil(dt_s / MAX_SUBSTEP_S - 1e-9))
        h = dt_s / steps
        self._knots, self._knot_h = [(self.angle_rad, self.rate_rad_s)], h
        moved = self.rate_rad_s != 0.0
        for k in range(steps):
            self._substep(t_s + k * h, h)
            self._knots.append((self.angle_rad, self.rate_rad_s))
            moved = moved or self.rate_rad_s != 0.0
        self._moved = moved

    def moved(self) -> bool:
        """Whether the axis moved at any moment of the last advance (a knot's rate was not 0)."""
        return self._moved

    def motion_at(self, fraction: float) -> tuple[float, float, float]:
        """(angle, rate, acceleration) of the encoder at `fraction` (0…1) of the last advance: the rate
        linear within each substep, the angle its integral; 1 is the axis's state now."""
        n = len(self._knots) - 1
        if fraction >= 1.0 or n == 0:
            return self.angle_rad, self.rate_rad_s, self.accel_now_rad_s2
        h = self._knot_h
        tau = max(0.0, fraction) * n * h
        k = min(int(tau / h), n - 1)
        tau -= k * h
        (angle, v0), (_, v1) = self._knots[k], self._knots[k + 1]
        accel = (v1 - v0) / h
        return angle + v0 * tau + 0.5 * accel * tau * tau, v0 + accel * tau, accel

    def true_motion(self, fraction: float = 1.0) -> tuple[float, float, float]:
        """(angle, rate, acceleration) of the table top at `fraction` of the last advance (`motion_at`):
        the encoder's plus the cyclic error."""
        angle, v, a = self.motion_at(fraction)
        k = 2.0 * math.pi / ERROR_PERIOD_RAD
        arg = k * angle + self._error_phase_rad
        e = self._error_amplitude_rad * math.sin(arg)
        de = self._error_amplitude_rad * k * math.cos(arg)
        dde = -self._error_amplitude_rad * k * k * math.sin(arg)
        return angle + e, v * (1.0 + de), a * (1.0 + de) + dde * v * v

    def _braking_rate(self, distance_rad: float, h: float) -> float:
        """The largest speed v for which v·h/2 plus the braking from v to rest (steps of a·h, each
        covering the mean of its two rates times h) stays within distance_rad."""
        if distance_rad <= 0.0:
            return 0.0
        ah = self.accel_rad_s2 * h
        steps = math.floor(math.sqrt(0.25 + 2.0 * distance_rad / (ah * h)) - 0.5)
        rest = (distance_rad / h - ah * steps * (steps + 1) / 2.0) / (steps + 1)
        return steps * ah + min(rest, ah)

    def _stop_speed(self, distance_rad: float, toward_rad_s: float, h: float) -> float:
        """The largest end-of-substep speed towards a point distance_rad ahead, from `toward_rad_s`
        now, that still stops there: this substep covers (toward + speed)/2 · h, the braking curve the
        rest. Negative when even stopping in this substep would pass it (2·distance/h − toward)."""
        left = distance_rad - 0.5 * toward_rad_s * h
        return self._braking_rate(left, h) if left > 0.0 else 2.0 * left / h

    def _desired_rate(self, t_s: float, h: float) -> float:
        if self.mode == "POS":
            error = self.target_rad - self.angle_rad
            toward = math.copysign(1.0, error) * self.rate_rad_s
            speed = min(self.slew_rate_rad_s, self._stop_speed(abs(error), toward, h))
            return math.copysign(speed, error) if error else -self.rate_rad_s
        if self.mode == "RATE":
            return self.rate_demand_rad_s
        if self.mode == "SINE":
            center, amplitude, omega, t0 = self.sine
            phase = omega * (t_s + h - t0)
            demand = center + amplitude * math.sin(phase)
            return amplitude * omega * math.cos(phase) + SINE_GAIN_1_S * (demand - self.angle_rad)
        return 0.0

    def _substep(self, t_s: float, h: float) -> None:
        angle = self.angle_rad
        if (self.mode == "OFF" and self.rate_rad_s == 0.0 and abs(angle) < self.angle_limit_rad
                and abs(math.copysign(self.angle_limit_rad, angle) - angle) > LANDING_TOLERANCE_RAD):
            # off and at rest clear of the limits: `_integrate` keeps it so, these exact values
            self.angle_rad, self.rate_rad_s, self.accel_now_rad_s2 = angle + 0.0, 0.0, 0.0
            return
        self._integrate(t_s, h)

    def _integrate(self, t_s: float, h: float) -> None:
        """One substep of the motion law (module doc)."""
        desired = max(-self.max_rate_rad_s, min(self.max_rate_rad_s, self._desired_rate(t_s, h)))
        upper = self.angle_limit_rad - self.angle_rad
        lower = self.angle_rad + self.angle_limit_rad
        desired = min(desired, self._stop_speed(upper, self.rate_rad_s, h))
        desired = max(desired, -self._stop_speed(lower, -self.rate_rad_s, h))
        step = self.accel_rad_s2 * h
        old = self.rate_rad_s
        rate = old + max(-step, min(step, desired - old))
        angle = self.angle_rad + 0.5 * (old + rate) * h
        stop = self._landing(angle, rate, h)
        if stop is not None:
            angle, rate = stop, 0.0
        self.accel_now_rad_s2 = (rate - old) / h
        self.rate_rad_s = rate
        self.angle_rad = angle

    def _landing(self, angle: float, rate: float, h: float) -> float | None:
        """The demand (POS) or the end of travel where a stop ends within rounding: lands there at rest."""
        if abs(rate) * h > LANDING_TOLERANCE_RAD:
            return None
        stops = [math.copysign(self.angle_limit_rad, angle)]
        if self.mode == "POS":
            stops.append(self.target_rad)
        return next((stop for stop in stops if abs(stop - angle) <= LANDING_TOLERANCE_RAD), None)
