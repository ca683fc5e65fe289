"""`identify`'s fits, from the recorded cycle CSV alone (commanded voltage, measured current, encoder).

Timing: row k holds the encoder and current sampled at t_k, after the plant ran period k on the
voltage of row k − 1; so the electrical law pairs u[k−1] with i[k] and θ'(t_k). θ'(t_k) and θ''(t_k)
are central differences of the encoder.

- Electrical, every fit row of the axis: u[k−1] = R i[k] + (n k_e) θ'[k] + u_0 (least squares).
- Torque scale: n k_t = n k_e (`torque_constant: k_e`, a BLDC's k_t = k_e in SI) or the prior's n k_t
  (`prior`); J, the viscous term and friction are identified *in amperes* and share that scale.
- Mechanical: ī = (J θ'' + D θ' + F_c sgn θ' + τ_0)/(n k_t), D = b_m + k_v the total viscous term,
  ī the current the central second difference at t_k integrates (`AxisData.mean_current`: the end
  sample i[k] alone leads θ'' by half a period, which reads as a viscous term J ω² dt/2 — measured:
  D twice the plant's on sim — and the static law's change within a period biases J by n² k_t k_e dt/2R),
  over the multisine and the passes where |θ'| > `V_MIN_RAD_S`, every column through the same
  zero-phase low-pass (`lowpass`, `FILTER_HZ`) so the encoder's second difference adds no noise.
- Breakaway F_m: the largest |friction| (n k_t i − J θ'' − D θ', unfiltered) from the end of each
  dwell until the axis moves at 5 v_s: only a lower bound when the loop's torque ramps in steps.
  The Stribeck speed v_s is not identifiable at these rates: kept at the prior.

Checks (each a problem naming the axis and what was not identified): the axis never moved, its
encoder froze while it was excited, the command sat at its clip, the excitation was abandoned, a
parameter came out non-positive or with a relative standard error above `MAX_REL_SE`.
"""

from __future__ import annotations

import math

import numpy as np

FILTER_HZ = 25.0
FILTER_TAPS = 201
V_MIN_RAD_S = 0.05
MAX_REL_SE = 0.05
FROZEN_S = 0.05  # the encoder repeating one reading this long while excited: frozen
MOVED_FRACTION = 0.3  # of the reference's RMS rate
SATURATED_FRACTION = 0.02  # of the fit rows at the clip


def lowpass(x: np.ndarray, dt_s: float) -> np.ndarray:
    """Zero-phase windowed-sinc low-pass at FILTER_HZ (edges: `valid` rows only, see `_trim`)."""
    n = np.arange(FILTER_TAPS) - FILTER_TAPS // 2
    fc = FILTER_HZ * dt_s
    h = 2 * fc * np.sinc(2 * fc * n) * np.hamming(FILTER_TAPS)
    return np.convolve(x, h / h.sum(), mode="same")


def _trim(mask: np.ndarray) -> np.ndarray:
    out = mask.copy()
    out[: FILTER_TAPS // 2] = False
    out[-(FILTER_TAPS // 2):] = False
    return out


def _lstsq(x: np.ndarray, y: np.ndarray):
    """Least squares y ≈ x p: (p, standard errors, residual)."""
    p, *_ = np.linalg.lstsq(x, y, rcond=None)
    res = y - x @ p
    dof = max(1, len(y) - x.shape[1])
    cov = np.linalg.pinv(x.T @ x) * float(res @ res) / dof
    return p, np.sqrt(np.maximum(np.diag(cov), 0.0)), res


def _longest_run(values: np.ndarray) -> int:
    """Length of the longest run of identical consecutive values."""
    if values.size == 0:
        return 0
    change = np.flatnonzero(np.diff(values) != 0)
    edges = np.concatenate(([-1], change, [values.size - 1]))
    return int(np.max(np.diff(edges)))


def rms(x) -> float:
    x = np.asarray(x)
    return float(np.sqrt(np.mean(x**2))) if x.size else float("nan")


class AxisData:
    """One axis's columns of the cycle CSV, with the derived rate and acceleration."""

    def __init__(self, c: dict, axis: str, dt_s: float):
        self.t = c["t_s"]
        self.theta = c[f"theta_{axis}_rad"]
        self.ref = c[f"ref_{axis}_rad"]
        self.u_prev = np.concatenate(([0.0], c[f"u_{axis}_V"][:-1]))
        self.u = c[f"u_{axis}_V"]
        self.i = c[f"current_{axis}_A"]
        self.v = np.gradient(self.theta, dt_s)
        self.a = np.zeros_like(self.theta)
        self.a[1:-1] = (self.theta[2:] - 2 * self.theta[1:-1] + self.theta[:-2]) / dt_s**2
        self.ref_v = np.gradient(self.ref, dt_s)
        self.dt_s = dt_s

    def mean_current(self, nke_over_r: float) -> np.ndarray:
        """The current the encoder's central second difference at t_k sees: the mean over periods k and
        k + 1 (the triangle around t_k). Each period's mean is its end sample i[k] plus
        (n k_e/R)·(θ'_k − θ'_(k−1))/2, the static law's change over the period (L = 0)."""
        period_mean = self.i + nke_over_r * self.a * self.dt_s / 2
        return np.concatenate(((period_mean[:-1] + period_mean[1:]) / 2, period_mean[-1:]))

    def rows(self, segments, kinds):
        m = np.zeros(self.t.size, dtype=bool)
        for s in segments:
            if s["kind"] in kinds:
                m |= (self.t >= s["t0_s"] - 1e-9) & (self.t < s["t1_s"] - 1e-9)
        return m


def fit_axis(c: dict, axis: str, segments: list, dt_s: float, prior: dict, cfg: dict, clip_V: float,
             aborted_t_s=None):
    """Identify one axis: (params dict, problems list, torque rows for the report)."""
    segs = [s for s in segments if s["axis"] == axis]
    d = AxisData(c, axis, dt_s)
    fit_rows = d.rows(segs, ("multisine", "passes"))
    val_rows = d.rows(segs, ("validation",))
    problems = []
    everything = "R, n·k_e, n·k_t, inertia, viscous and Coulomb friction"
    if not fit_rows.any():
        return None, [f"{axis}: no excitation recorded (the run ended first): {everything} not identified"], None
    if aborted_t_s is not None:
        problems.append(f"{axis}: the excitation was abandoned at t = {aborted_t_s:.3f} s (tracking error beyond "
                        f"abort_error_deg: stuck encoder or jammed axis?): {everything} not identified")
    ms = d.rows(segs, ("multisine",))
    moved, planned = rms(d.v[ms]), rms(d.ref_v[ms])
    if moved < MOVED_FRACTION * planned:
        problems.append(f"{axis}: the encoder never moved (jammed axis, stuck encoder or no drive; encoder rate RMS {moved:.2g} rad/s against "
                        f"{planned:.2g} rad/s commanded): {everything} not identified")
    frozen = _longest_run(d.theta[ms]) * dt_s
    if frozen >= FROZEN_S and moved >= MOVED_FRACTION * planned:
        problems.append(f"{axis}: the encoder reading froze for {frozen:.3f} s while the axis was excited "
                        f"(stuck encoder?): {everything} not identified")
    clipped = float(np.mean(np.abs(d.u[fit_rows]) >= clip_V * (1 - 1e-6)))
    if clipped > SATURATED_FRACTION:
        problems.append(f"{axis}: the command sat at its clip ±{clip_V:.2f} V in {100 * clipped:.1f} % of the "
                        f"excitation (saturated): {everything} not identified")
    if problems:
        return None, problems, None

    # electrical
    x_el = np.column_stack((d.i, d.v, np.ones_like(d.v)))[fit_rows]
    (r_ohm, nke, u0), se_el, _ = _lstsq(x_el, d.u_prev[fit_rows])
    nkt = nke if cfg["torque_constant"] == "k_e" else prior["n_k_t"]
    # mechanical, in amperes, filtered
    sgn = np.sign(lowpass(d.v, dt_s))
    cols = [lowpass(x, dt_s) for x in (d.a, d.v, sgn, np.ones_like(d.v), d.mean_current(nke / r_ohm))]
    xs, y = np.column_stack(cols[:4]), cols[4]
    mech_rows = _trim(fit_rows) & (np.abs(cols[1]) > V_MIN_RAD_S)
    (ja, da, fa, oa), se_m, _ = _lstsq(xs[mech_rows], y[mech_rows])
    J, D, F_c, tau0 = ja * nkt, da * nkt, fa * nkt, oa * nkt
    values = {"R_ohm": (r_ohm, se_el[0]), "n·k_e": (nke, se_el[1]), "inertia": (ja, se_m[0]),
              "viscous": (da, se_m[1]), "Coulomb friction": (fa, se_m[2])}
    bad = [name for name, (v, se) in values.items()
           if not (math.isfinite(v) and v > 0 and se <= MAX_REL_SE * v)]
    for name in bad:
        v, se = values[name]
        problems.append(f"{axis}: {name} not identifiable from this data (estimate {v:.4g}, standard error "
                        f"{se:.2g})")
    friction = nkt * d.i - J * d.a - D * d.v
    onset = _onset_rows(d, segs, prior["v_s"])
    F_m = max(F_c, float(np.max(np.abs(friction[onset])))) if onset.any() else F_c
    pred = xs @ np.array([ja, da, fa, oa])
    fit_m = mech_rows
    val_m = _trim(val_rows) & (np.abs(cols[1]) > V_MIN_RAD_S)  # the validation multisine, never fitted
    u_pred = r_ohm * d.i + nke * d.v + u0
    params = {
        "R_ohm": float(r_ohm), "n_k_e": float(nke), "n_k_t": float(nkt), "J": float(J), "D": float(D),
        "F_c": float(F_c), "F_m": float(F_m), "torque_offset_Nm": float(tau0), "voltage_offset_V": float(u0),
        "rel_se": {k: float(se / v) if v else float("inf") for k, (v, se) in values.items()},
        "torque_fit_rms_pct": _pct(y[fit_m], pred[fit_m]),
        "torque_validation_rms_pct": _pct(y[val_m], pred[val_m]),
        "voltage_validation_rms_pct": _pct(d.u_prev[val_rows], u_pred[val_rows]),
        "fit_rows": int(mech_rows.sum()), "validation_rows": int(val_m.sum()),
    }
    rows = [(d.t[k], 0 if fit_m[k] else 1, nkt * y[k], nkt * pred[k]) for k in np.flatnonzero(fit_m | val_m)]
    return params, problems, rows


def _onset_rows(d: AxisData, segs, v_s: float) -> np.ndarray:
    """Rows from each start of motion out of rest in the passes until |θ'| reaches 5 v_s."""
    passes = d.rows(segs, ("passes",))
    moving = np.abs(d.ref_v) > 1e-9
    starts = np.flatnonzero(passes[1:] & moving[1:] & ~moving[:-1]) + 1
    out = np.zeros_like(passes)
    for k in starts:
        end = k
        while end < d.t.size - 1 and abs(d.v[end]) < 5 * v_s and end - k < 200:
            end += 1
        out[max(0, k - 5): end + 1] = True
    return out


def _pct(measured, predicted) -> float:
    scale = rms(measured)
    return 100.0 * rms(measured - predicted) / scale if scale > 0 else float("nan")
