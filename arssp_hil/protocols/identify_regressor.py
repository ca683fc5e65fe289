"""Every moment of inertia by least squares on the Newton–Euler model's linearity in them.

The gimbal's joint torques are linear in its nine principal moments π = (Jrx, Jry, Jrz, Jpx, Jpy,
Jpz, Jyx, Jyy, Jyz): τ = Y(θ, θ', θ'', ω_b, ω_b') π. Column m of Y is the recursion's torque with
moment m doubled less that with the prior (exact, by linearity; `GimbalDynamics` takes no zero
moment), with ω_b = ω_b' = 0 (the turntable holds still). The measured joint torque of each axis is
n k_t ī − D θ' − F_c sgn θ' − τ₀ with that axis's single-axis fit (`identify_fit`), rows where the
axis moves faster than `V_MIN_RAD_S` (stiction is no model), every column through the same
low-pass, every `DECIMATE`-th sample.

Identifiability: in units of the prior (x = π/π_prior) the least-squares directions are the right
singular vectors of Y·diag(π_prior); a direction is identified when its standard error is below
`MAX_SE` (of the prior's size). The estimate moves the prior only along those directions, so what
the data cannot see stays at the prior. Per moment, `identified_fraction` = |projection of e_m on
the identified directions|²: 1 identified alone, 0 not at all, between: only in combination (as
the zero-angle sums M(0)_ii, which single-axis motion gives).
"""

from __future__ import annotations

import numpy as np

from arssp_hil import AXES
from arssp_hil.model.dynamics import GimbalDynamics
from arssp_hil.protocols.identify_fit import V_MIN_RAD_S, AxisData, _trim, lowpass

MOMENT_NAMES = ("Jrx", "Jry", "Jrz", "Jpx", "Jpy", "Jpz", "Jyx", "Jyy", "Jyz")
DECIMATE = 5
MAX_SE = 0.02


def regressor(theta, rate, acc, prior_moments) -> np.ndarray:
    """Y (n, 3, 9) for samples of θ, θ', θ'' (n, 3) about the prior's nine moments."""
    prior = np.asarray(prior_moments, dtype=float)
    base = GimbalDynamics(prior[0:3], prior[3:6], prior[6:9])
    bumped = []
    for m in range(9):
        p = prior.copy()
        p[m] *= 2
        bumped.append(GimbalDynamics(p[0:3], p[3:6], p[6:9]))
    zero = (0.0, 0.0, 0.0)
    y = np.zeros((len(theta), 3, 9))
    for k in range(len(theta)):
        args = (tuple(theta[k]), tuple(rate[k]), tuple(acc[k]), zero, zero)
        t0 = np.asarray(base.inverse(*args))
        for m, dyn in enumerate(bumped):
            y[k, :, m] = (np.asarray(dyn.inverse(*args)) - t0) / prior[m]
    return y


def fit_moments(c: dict, segments: list, axis_params: dict, prior_moments, dt_s: float) -> dict:
    """The nine moments from every excitation segment, with what is identifiable (see module doc)."""
    data = [AxisData(c, axis, dt_s) for axis in AXES]
    rows = _trim(data[0].rows(segments, ("multisine", "passes", "coupled")))
    f = [{name: lowpass(x, dt_s) for name, x in (("theta", d.theta), ("v", d.v), ("a", d.a),
                                                 ("sgn", np.sign(lowpass(d.v, dt_s))))} for d in data]
    tau = np.zeros((c["t_s"].size, 3))
    moving = np.zeros((c["t_s"].size, 3), dtype=bool)
    for j, (axis, d) in enumerate(zip(AXES, data)):
        p = axis_params[axis]
        tau[:, j] = p["n_k_t"] * lowpass(d.mean_current(p["n_k_e"] / p["R_ohm"]), dt_s) \
            - p["D"] * f[j]["v"] - p["F_c"] * f[j]["sgn"] - p["torque_offset_Nm"]
        moving[:, j] = np.abs(f[j]["v"]) > V_MIN_RAD_S
    keep = np.flatnonzero(rows & moving.any(axis=1))[::DECIMATE]
    stack = [np.column_stack([f[j][name][keep] for j in range(3)]) for name in ("theta", "v", "a")]
    prior = np.asarray(prior_moments, dtype=float)
    y = regressor(*stack, prior) * prior  # in units of the prior
    mask = moving[keep]
    a, b = y[mask], tau[keep][mask]
    u, s, vt = np.linalg.svd(a, full_matrices=False)
    r = b - a @ np.ones(9)
    coef = u.T @ r
    resid = r - u @ coef
    sigma = float(np.sqrt(resid @ resid / max(1, len(b) - 9)))
    with np.errstate(divide="ignore"):
        se = np.where(s > 0, sigma / s, np.inf)
    ok = se < MAX_SE
    x = 1.0 + vt[ok].T @ (coef[ok] / s[ok])
    fraction = np.sum(vt[ok] ** 2, axis=0)
    pred = a @ x
    return {"moments": (prior * x).tolist(), "identified_fraction": dict(zip(MOMENT_NAMES, fraction.tolist())),
            "directions_identified": int(ok.sum()), "singular_se": se.tolist(),
            "torque_rms_pct": float(100 * np.sqrt(np.mean((b - pred) ** 2) / np.mean(b**2))),
            "rows": int(len(b))}
