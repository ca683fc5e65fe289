"""Step-response and error metrics on sampled signals (SI in, SI out)."""

from __future__ import annotations

import numpy as np


def overshoot_pct(t_s: np.ndarray, y: np.ndarray, t_step_s: float, initial: float, final: float) -> float:
    """Peak excursion beyond `final` after the step, in percent of the step size."""
    after = y[t_s >= t_step_s]
    step = final - initial
    if after.size == 0 or step == 0:
        return float("nan")
    peak = np.max(after) if step > 0 else np.min(after)
    return max(0.0, float((peak - final) / step * 100.0))


def settling_time_s(t_s: np.ndarray, y: np.ndarray, t_step_s: float, t_end_s: float, initial: float,
                    final: float, band_pct: float) -> float:
    """Time after the step until y stays within ±band_pct % of the step size around `final`.

    Only samples in [t_step_s, t_end_s) count; returns inf when y never settles in that window.
    """
    window = (t_s >= t_step_s) & (t_s < t_end_s)
    tw, yw = t_s[window], y[window]
    band = abs(final - initial) * band_pct / 100.0
    outside = np.flatnonzero(np.abs(yw - final) > band)
    if outside.size == 0:
        return 0.0
    last = outside[-1]
    if last + 1 >= tw.size:
        return float("inf")
    return float(tw[last + 1] - t_step_s)


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else float("nan")


def peak(x: np.ndarray) -> float:
    return float(np.max(np.abs(x))) if x.size else float("nan")


def sine_amplitude(t_s: np.ndarray, y: np.ndarray, frequency_hz: float) -> float:
    """Amplitude of the component of y at `frequency_hz`: least-squares fit of a·sin(ωt) + b·cos(ωt)
    + c + d·t (an offset and a linear drift beside the sine), √(a² + b²); nan with fewer than 5 samples."""
    if t_s.size < 5:
        return float("nan")
    w = 2.0 * np.pi * frequency_hz
    tc = t_s - t_s.mean()
    basis = np.column_stack([np.sin(w * t_s), np.cos(w * t_s), np.ones_like(t_s), tc])
    (a, b, _, _), *_ = np.linalg.lstsq(basis, y, rcond=None)
    return float(np.hypot(a, b))
