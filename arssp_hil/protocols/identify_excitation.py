"""`identify`'s excitation: one axis at a time, the others held at 0, the turntable still.

Per axis, in order: a settle; a multisine in angle (the fit's inertia data); a second multisine
with other phases (the validation segment, never fitted); slow constant-rate passes in both
directions at each of `pass_rates_deg_s` between ±`pass_amplitude_deg` (the friction data); back to 0.
Then, if `coupled_s` > 0 and every axis is identified, all axes at once on disjoint harmonics (the
`coupled` segment, for the regression of every moment of inertia).
The multisine's components are the harmonics of 1/duration in `multisine_hz`, each with the same
rate amplitude, Schroeder phases (low crest factor), faded in and out over `FADE_S`; its peak angle
is `amplitude_fraction` of the axis's nearer angle limit, scaled down if the prior model says its
peak voltage would pass `voltage_fraction` of the limit. Everything is sampled on the control grid
(cycle k at t = k·dt) as [θ, θ', θ''] per axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from arssp_hil import AXES
from arssp_hil.units import deg_to_rad

SETTLE_S = 0.3
GAP_S = 0.2
FADE_S = 0.2
MOVE_S = 0.5
BLEND_S = 0.1  # rate transitions of the passes (quintic)
DWELL_S = 0.2  # at rest between passes: the next pass starts from stiction (breakaway)


@dataclass(frozen=True)
class Segment:
    """One excitation segment of one axis: `kind` multisine | validation | passes, [t0_s, t1_s)."""

    axis: str
    kind: str
    t0_s: float
    t1_s: float

    def as_dict(self) -> dict:
        return {"axis": self.axis, "kind": self.kind, "t0_s": self.t0_s, "t1_s": self.t1_s}


@dataclass
class Plan:
    """The whole excitation: refs[axis, (θ, θ', θ''), cycle] and its segments."""

    dt_s: float
    refs: np.ndarray
    segments: list

    @property
    def n_cycles(self) -> int:
        return self.refs.shape[2] - 1

    def reference(self, j: int):
        """Axis j's reference as the loop takes it: t_s -> (θ, θ', θ'')."""
        arr, last = self.refs[j], self.refs.shape[2] - 1

        def ref(t_s):
            k = min(last, max(0, int(round(t_s / self.dt_s))))
            return float(arr[0, k]), float(arr[1, k]), float(arr[2, k])
        return ref


def _quintic(x):
    """Smoothstep 10x³ − 15x⁴ + 6x⁵ on [0, 1] and its first two derivatives in x."""
    x = np.clip(x, 0.0, 1.0)
    return (10 * x**3 - 15 * x**4 + 6 * x**5, 30 * x**2 - 60 * x**3 + 30 * x**4, 60 * x - 180 * x**2 + 120 * x**3)


def multisine(t, duration_s, band_hz, phase_shift_rad=0.0, every=1, first=0):
    """Unit-peak multisine with fade (θ, θ', θ'' arrays over t ∈ [0, duration)); harmonics k of
    1/duration in the band with k ≡ first (mod every) — disjoint sets for simultaneous axes."""
    f0 = 1.0 / duration_s
    ks = [k for k in range(1, int(band_hz[1] / f0) + 1) if k * f0 >= band_hz[0] and k % every == first]
    n = len(ks)
    th, th1, th2 = np.zeros_like(t), np.zeros_like(t), np.zeros_like(t)
    for m, k in enumerate(ks):
        w = 2 * math.pi * k * f0
        phi = -math.pi * m * (m + 1) / n + phase_shift_rad * (m + 1)
        a = 1.0 / w  # equal rate amplitude per component
        th += a * np.sin(w * t + phi)
        th1 += a * w * np.cos(w * t + phi)
        th2 -= a * w * w * np.sin(w * t + phi)
    fade = min(FADE_S, duration_s / 4)
    s0, s1, s2 = _quintic(t / fade)
    e0, e1, e2 = _quintic((duration_s - t) / fade)
    w0 = s0 * e0
    w1 = s1 / fade * e0 - s0 * e1 / fade
    w2 = s2 / fade**2 * e0 - 2 * s1 * e1 / fade**2 + s0 * e2 / fade**2
    y0, y1, y2 = w0 * th, w1 * th + w0 * th1, w2 * th + 2 * w1 * th1 + w0 * th2
    peak = np.max(np.abs(y0))
    return y0 / peak, y1 / peak, y2 / peak


def _rate_profile(levels, dt_s):
    """θ' and θ'' from a list of (duration_s, rate from, rate to): quintic blends or holds."""
    v, a = [], []
    for duration, r0, r1 in levels:
        t = np.arange(int(round(duration / dt_s))) * dt_s
        s0, s1, _ = _quintic(t / duration)
        v.append(r0 + (r1 - r0) * s0)
        a.append((r1 - r0) * s1 / duration)
    return np.concatenate(v), np.concatenate(a)


def passes(amplitude_rad, rates_rad_s, dt_s):
    """Move 0 → −A, then per rate a pass −A → +A and back, then −A → 0: (θ, θ', θ'')."""
    levels = [(MOVE_S, 0.0, 0.0)]  # placeholder for the move, replaced below
    for rate in rates_rad_s:
        cruise = max(0.0, 2 * amplitude_rad / rate - BLEND_S)
        for sign in (1.0, -1.0):
            levels += [(BLEND_S, 0.0, sign * rate), (cruise, sign * rate, sign * rate),
                       (BLEND_S, sign * rate, 0.0), (DWELL_S, 0.0, 0.0)]
    v, a = _rate_profile(levels[1:], dt_s)
    th = -amplitude_rad + np.concatenate(([0.0], np.cumsum(v[:-1]) * dt_s))
    tm = np.arange(int(round(MOVE_S / dt_s))) * dt_s
    s0, s1, s2 = _quintic(tm / MOVE_S)
    move_in = (-amplitude_rad * s0, -amplitude_rad * s1 / MOVE_S, -amplitude_rad * s2 / MOVE_S**2)
    end = th[-1] + v[-1] * dt_s
    move_out = (end * (1 - s0), -end * s1 / MOVE_S, -end * s2 / MOVE_S**2)
    return tuple(np.concatenate((mi, x, mo)) for mi, x, mo in zip(move_in, (th, v, a), move_out))


def peak_voltage_V(prior_axis, th1, th2):
    """The prior model's peak |u| for a motion (θ', θ''): R/(n k_t)(J θ'' + D θ' + F_c sgn) + n k_e θ'."""
    j, nkt, nke, r, d, fc = (prior_axis[k] for k in ("J", "n_k_t", "n_k_e", "R_ohm", "D", "F_c"))
    u = r / nkt * (j * th2 + d * th1 + fc * np.sign(th1)) + nke * th1
    return float(np.max(np.abs(u))) if u.size else 0.0


def build_plan(cfg: dict, axes_cfg: dict, prior: dict, dt_s: float) -> Plan:
    """The excitation of every axis in turn. `prior`: axis → {J, n_k_t, n_k_e, R_ohm, D, F_c}."""
    pieces = [[np.zeros(1)] * 3 for _ in AXES]
    segments, t = [], 0.0

    def add(j, th, th1, th2, kind=None):
        nonlocal t
        for i in range(3):
            blocks = (th, th1, th2) if i == j else (np.zeros_like(th),) * 3
            for c in range(3):
                pieces[i][c] = np.concatenate((pieces[i][c], blocks[c]))
        if kind:
            segments.append(Segment(AXES[j], kind, round(t + dt_s, 9), round(t + len(th) * dt_s + dt_s, 9)))
        t += len(th) * dt_s

    def rest(seconds, j=0):
        z = np.zeros(int(round(seconds / dt_s)))
        add(j, z, z, z)

    def scaled(axis, y):
        low, high = axes_cfg[axis]["limits_deg"]
        scale = deg_to_rad(cfg["amplitude_fraction"] * min(-low, high))
        u_max = cfg["voltage_fraction"] * axes_cfg[axis]["voltage_limit_V"]
        peak = peak_voltage_V(prior[axis], y[1] * scale, y[2] * scale)
        if peak > u_max:
            scale *= 0.9 * u_max / peak
        return [c * scale for c in y]

    for j, axis in enumerate(AXES):
        if axis not in cfg["axes"]:
            continue
        low, high = axes_cfg[axis]["limits_deg"]
        rest(SETTLE_S, j)
        for kind, duration, shift in (("multisine", cfg["multisine_s"], 0.0),
                                      ("validation", cfg["validation_s"], 1.0)):
            tt = np.arange(int(round(duration / dt_s))) * dt_s
            add(j, *scaled(axis, multisine(tt, duration, cfg["multisine_hz"], shift)), kind=kind)
            rest(GAP_S, j)
        a_pass = deg_to_rad(min(cfg["pass_amplitude_deg"], cfg["amplitude_fraction"] * min(-low, high)))
        add(j, *passes(a_pass, [deg_to_rad(r) for r in cfg["pass_rates_deg_s"]], dt_s), kind="passes")
        rest(GAP_S, j)
    if cfg["coupled_s"] > 0 and len(cfg["axes"]) == len(AXES):
        _coupled(cfg, scaled, pieces, segments, t, dt_s)
    n = max(len(pieces[i][0]) for i in range(3))
    refs = np.array([[np.pad(pieces[i][c], (0, n - len(pieces[i][c]))) for c in range(3)] for i in range(3)])
    return Plan(dt_s, refs, segments)


def _coupled(cfg, scaled, pieces, segments, t, dt_s):
    """All axes at once, each on its own harmonics (k ≡ j mod 3): the segment `coupled`, for the
    regression of every moment of inertia (`identify_regressor`)."""
    duration = cfg["coupled_s"]
    tt = np.arange(int(round(duration / dt_s))) * dt_s
    rest = np.zeros(int(round(SETTLE_S / dt_s)))
    for j, axis in enumerate(AXES):
        y = scaled(axis, multisine(tt, duration, cfg["multisine_hz"], 0.5, every=3, first=j))
        for c in range(3):
            pieces[j][c] = np.concatenate((pieces[j][c], rest, y[c], rest))
    t0 = t + rest.size * dt_s
    segments.append(Segment("all", "coupled", round(t0 + dt_s, 9), round(t0 + tt.size * dt_s + dt_s, 9)))
