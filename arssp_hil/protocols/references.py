"""Reference trajectories: angle, rate and acceleration per axis as functions of time (rad, s).

Steps are smoothed over a short ramp so that their derivatives stay finite; the ramp length is
stated where each reference is built.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from arssp_hil.units import deg_to_rad


@dataclass(frozen=True)
class SmoothStep:
    """A step of height `height_rad` at `t0_s`, a quintic blend over `ramp_s` (C² continuous)."""

    t0_s: float
    height_rad: float
    ramp_s: float = 0.0

    def __call__(self, t_s: float):
        if t_s < self.t0_s:
            return 0.0, 0.0, 0.0
        if self.ramp_s <= 0.0 or t_s >= self.t0_s + self.ramp_s:
            return self.height_rad, 0.0, 0.0
        x = (t_s - self.t0_s) / self.ramp_s
        h, r = self.height_rad, self.ramp_s
        return (h * (10 * x**3 - 15 * x**4 + 6 * x**5),
                h * (30 * x**2 - 60 * x**3 + 30 * x**4) / r,
                h * (60 * x - 180 * x**2 + 120 * x**3) / r**2)


@dataclass(frozen=True)
class Ramp:
    """0 until t0, then a constant rate until `height_rad` is reached, then hold."""

    t0_s: float
    height_rad: float
    duration_s: float

    def __call__(self, t_s: float):
        if t_s < self.t0_s:
            return 0.0, 0.0, 0.0
        if t_s >= self.t0_s + self.duration_s:
            return self.height_rad, 0.0, 0.0
        rate = self.height_rad / self.duration_s
        return rate * (t_s - self.t0_s), rate, 0.0


@dataclass(frozen=True)
class Sine:
    """offset + amplitude·sin(2π f t + phase) inside [t0, t1), else `outside_rad`."""

    amplitude_rad: float
    frequency_hz: float
    phase_rad: float = 0.0
    offset_rad: float = 0.0
    t0_s: float = -math.inf
    t1_s: float = math.inf

    def __call__(self, t_s: float):
        w = 2 * math.pi * self.frequency_hz
        a = w * t_s + self.phase_rad
        return (self.offset_rad + self.amplitude_rad * math.sin(a),
                self.amplitude_rad * w * math.cos(a),
                -self.amplitude_rad * w * w * math.sin(a))


@dataclass(frozen=True)
class Piecewise:
    """The first segment whose start time has passed wins; before all of them, the first one."""

    segments: tuple  # ((t_start_s, reference), ...) in increasing t_start_s

    def __call__(self, t_s: float):
        current = self.segments[0][1]
        for start, ref in self.segments:
            if t_s >= start:
                current = ref
        return current(t_s)


def zero(_t_s: float):
    return 0.0, 0.0, 0.0


PAPER_STEP_TIME_S = 0.25  # paper-sim's pitch step: at 0.25 s, to 1°
PAPER_STEP_RAD = deg_to_rad(1.0)


def paper_sim_references(step_ramp_s: float = 0.005, prescribed_ramp_s: float = 0.05):
    """SPEC §6 paper-sim references (roll, pitch, azimuth), each returning (θ, θ', θ'') in rad.

    pitch: 0, then a step to 1° at 0.25 s; roll: a step to 2° at 0.5 s, then 2 sin(4πt) + 2 (deg)
    from 1 s; yaw: 0 until 1.5 s, then 2 sin(6πt + π) (deg). The pitch step (the controlled axis's
    reference) is blended over `step_ramp_s` (5 ms) so θ_ref'' stays finite. The roll step is also
    the roll axis's prescribed *motion* in paper-sim, so it is blended over `prescribed_ramp_s`
    (50 ms, the rise time of a roll loop of ≈ 30 rad/s bandwidth): a real axis cannot jump 2° in 5 ms.
    """
    two = deg_to_rad(2.0)
    pitch = SmoothStep(PAPER_STEP_TIME_S, PAPER_STEP_RAD, step_ramp_s)
    roll = Piecewise(((0.0, SmoothStep(0.5, two, prescribed_ramp_s)),
                      (1.0, Sine(two, 2.0, 0.0, two))))
    yaw = Piecewise(((0.0, zero), (1.5, Sine(two, 3.0, math.pi))))
    return roll, pitch, yaw


@dataclass(frozen=True)
class Sum:
    """The sum of several references (e.g. a hold plus a step down plus a ramp up)."""

    parts: tuple

    def __call__(self, t_s: float):
        total = [0.0, 0.0, 0.0]
        for part in self.parts:
            for i, v in enumerate(part(t_s)):
                total[i] += v
        return tuple(total)


@dataclass(frozen=True)
class Constant:
    value_rad: float

    def __call__(self, _t_s: float):
        return self.value_rad, 0.0, 0.0


def tracking_reference(amplitude_rad: float, segment_s: float, sine_hz: float):
    """The tracking test's 0 → A reference in three segments of `segment_s` each (SPEC §6).

    step: 0 until 0.2 s, then A (blended over 5 ms); ramp: back to 0 over 0.2 s, hold 0.2 s, then a
    ramp 0 → A over half a segment, hold; sine: A/2 + A/2·sin(…) within 0…A, starting at A.
    Returns (reference, segments) with segments [(kind, t0_s, t1_s)].
    """
    s, a = segment_s, amplitude_rad
    t_sine = 2 * s
    phase = math.pi / 2 - 2 * math.pi * sine_hz * t_sine
    ref = Piecewise((
        (0.0, SmoothStep(0.2, a, 0.005)),
        (s, Sum((Constant(a), SmoothStep(s, -a, 0.2), Ramp(s + 0.4, a, s / 2)))),
        (t_sine, Sine(a / 2, sine_hz, phase, a / 2)),
    ))
    return ref, [("step", 0.0, s), ("ramp", s, 2 * s), ("sine", 2 * s, 3 * s)]
