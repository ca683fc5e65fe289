"""Rigid-body dynamics of the three-frame gimbal by the Newton–Euler recursion (SPEC §2, eqs. 6–10).

Each frame k has a diagonal inertia J_k in its own coordinates and turns about the common centre
(no translation). Outward pass: frame rates and inertial accelerations (kinematics._chain, with the
rotating-matrix terms). Inward pass:
    τ_y = J_y ω_y' + ω_y × J_y ω_y                   T_az    = τ_y[2]
    τ_p = J_p ω_p' + ω_p × J_p ω_p + C_pyᵀ τ_y       T_pitch = τ_p[0]
    τ_r = J_r ω_r' + ω_r × J_r ω_r + C_rpᵀ τ_p       T_roll  = τ_r[1]
T is affine in θ'': T = M(θ) θ'' + h(θ, θ', ω_b, ω_b'). M and h are computed by the recursion
itself: h is the recursion with θ'' = 0; column j of M is the recursion with θ'' = e_j and all
rates and base accelerations zero (then every velocity term vanishes, so this equals
inverse(θ', e_j) − bias for any rates). Not the hand-expanded eq. 11 of the paper.

Written on Python floats (tuples) rather than numpy for speed: the decoupler calls it at 1 kHz.
"""

import numpy as np

from arssp_hil.errors import UsageError
from arssp_hil.model.kinematics import (_ZERO3, _as3, _carried, _chain, _cross, _rot_x, _rot_x_t,
                                        _rot_z, _rot_z_t, _trig)


class GimbalDynamics:
    """Inverse/forward dynamics of the roll–pitch–azimuth gimbal; inertias in kg·m².

    `jit=True`: `bias_and_mass_rows` and `bias_mass_rows_carried` run compiled (plant_kernel's
    namesakes, the same arithmetic, tested equal); everything else, and the default, is this
    module's Python."""

    def __init__(self, roll, pitch, azimuth, jit: bool = False):
        self.j_r = tuple(float(v) for v in roll)
        self.j_p = tuple(float(v) for v in pitch)
        self.j_y = tuple(float(v) for v in azimuth)
        for name, j in (("roll", self.j_r), ("pitch", self.j_p), ("azimuth", self.j_y)):
            if len(j) != 3 or min(j) <= 0.0:
                raise UsageError(f"GimbalDynamics {name} inertia: expected three positive "
                                 f"moments (Jx, Jy, Jz) in kg·m², got {j}")
        self._compiled = self._compiled_carried = None
        if jit:
            from arssp_hil.model.jit import load_kernel   # numba only when asked for

            kernel = load_kernel()
            self._compiled, self._compiled_carried = kernel.bias_and_mass_rows, kernel.bias_mass_rows_carried

    def __repr__(self):
        return f"GimbalDynamics(roll={self.j_r}, pitch={self.j_p}, azimuth={self.j_y})"

    # -- scalar core (tuples in, tuples out) -------------------------------------------------
    def _torques(self, trig, qd, qdd, wb, wbd):
        w_r, w_p, w_y, wd_r, wd_p, wd_y = _chain(trig, qd, qdd, wb, wbd)
        cp, sp, cy, sy = trig[2], trig[3], trig[4], trig[5]
        jr, jp, jy = self.j_r, self.j_p, self.j_y
        t_y = _euler(jy, w_y, wd_y)
        t_p = _euler(jp, w_p, wd_p)
        ty_p = _rot_z_t(cy, sy, t_y)
        t_p = (t_p[0] + ty_p[0], t_p[1] + ty_p[1], t_p[2] + ty_p[2])
        t_r = _euler(jr, w_r, wd_r)
        tp_r = _rot_x_t(cp, sp, t_p)
        return (t_r[1] + tp_r[1], t_p[0], t_y[2])

    def _static_torques(self, trig, qdd):
        """The recursion with all rates and base accelerations zero: T = M(θ) θ''."""
        cr, sr, cp, sp, cy, sy = trig
        jr, jp, jy = self.j_r, self.j_p, self.j_y
        wd_r = (0.0, qdd[0], 0.0)
        b = _rot_x(cp, sp, wd_r)
        wd_p = (b[0] + qdd[1], b[1], b[2])
        c = _rot_z(cy, sy, wd_p)
        wd_y = (c[0], c[1], c[2] + qdd[2])
        t_y = (jy[0] * wd_y[0], jy[1] * wd_y[1], jy[2] * wd_y[2])
        ty_p = _rot_z_t(cy, sy, t_y)
        t_p = (jp[0] * wd_p[0] + ty_p[0], jp[1] * wd_p[1] + ty_p[1], jp[2] * wd_p[2] + ty_p[2])
        tp_r = _rot_x_t(cp, sp, t_p)
        return (jr[1] * wd_r[1] + tp_r[1], t_p[0], t_y[2])

    def _mass_rows(self, trig):
        """M(θ) as three row tuples: column j is the recursion with θ'' = e_j and no rates."""
        c0 = self._static_torques(trig, _UNIT[0])
        c1 = self._static_torques(trig, _UNIT[1])
        c2 = self._static_torques(trig, _UNIT[2])
        return ((c0[0], c1[0], c2[0]), (c0[1], c1[1], c2[1]), (c0[2], c1[2], c2[2]))

    def bias_and_mass_rows(self, theta, theta_dot, omega_b, omega_b_dot):
        """(h, M rows) as float tuples from float 3-tuples, one trig evaluation: what the decoupler
        needs each period, without numpy's per-call overhead (the same numbers as `bias` and
        `mass_matrix`)."""
        if self._compiled is not None:
            return self._compiled(self.j_r, self.j_p, self.j_y, *theta, *theta_dot, *omega_b,
                                  *omega_b_dot)
        trig = _trig(theta)
        return self._torques(trig, theta_dot, _ZERO3, omega_b, omega_b_dot), self._mass_rows(trig)

    def bias_mass_rows_carried(self, theta, theta_dot, theta_ddot, omega_b, omega_b_dot):
        """`bias_and_mass_rows` and the frames' carried accelerations (kinematics `_carried`) as
        float tuples: what the inertial-measure decoupler needs each period."""
        if self._compiled_carried is not None:
            return self._compiled_carried(self.j_r, self.j_p, self.j_y, *theta, *theta_dot,
                                          *theta_ddot, *omega_b, *omega_b_dot)
        trig = _trig(theta)
        return (self._torques(trig, theta_dot, _ZERO3, omega_b, omega_b_dot),
                self._mass_rows(trig), _carried(trig, theta_dot, theta_ddot, omega_b, omega_b_dot))

    # -- public numpy API ----------------------------------------------------------------------
    def inverse(self, theta, theta_dot, theta_ddot, omega_b, omega_b_dot):
        """Joint torques [T_roll, T_pitch, T_az] (N·m) for the given motion and base motion."""
        return np.array(self._torques(_trig(_as3(theta)), _as3(theta_dot), _as3(theta_ddot),
                                      _as3(omega_b), _as3(omega_b_dot)))

    def bias(self, theta, theta_dot, omega_b, omega_b_dot):
        """h(θ, θ', ω_b, ω_b'): the torques with θ'' = 0 (interaxle and base coupling), N·m."""
        return np.array(self._torques(_trig(_as3(theta)), _as3(theta_dot), _ZERO3,
                                      _as3(omega_b), _as3(omega_b_dot)))

    def mass_matrix(self, theta):
        """M(θ) (3, 3), kg·m²: symmetric positive definite; diagonal at zero angles."""
        return np.array(self._mass_rows(_trig(_as3(theta))))

    def forward(self, theta, theta_dot, torque, omega_b, omega_b_dot):
        """θ'' = M⁻¹ (T − h) (rad/s²) for the net joint torques T (motor minus friction)."""
        trig = _trig(_as3(theta))
        h = self._torques(trig, _as3(theta_dot), _ZERO3, _as3(omega_b), _as3(omega_b_dot))
        t = _as3(torque)
        return np.array(solve3(self._mass_rows(trig), (t[0] - h[0], t[1] - h[1], t[2] - h[2])))

    def kinetic_energy(self, theta, theta_dot, omega_b):
        """½ Σ_k ω_kᵀ J_k ω_k over the three frames, with inertial rates (J)."""
        w = _chain(_trig(_as3(theta)), _as3(theta_dot), _ZERO3, _as3(omega_b), _ZERO3)
        return 0.5 * sum(j[0] * v[0] ** 2 + j[1] * v[1] ** 2 + j[2] * v[2] ** 2
                         for j, v in zip((self.j_r, self.j_p, self.j_y), w[:3]))


_UNIT = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


def _euler(j, w, wd):
    """Euler's equation J ω' + ω × J ω for a diagonal J, as a tuple."""
    jw = (j[0] * w[0], j[1] * w[1], j[2] * w[2])
    g = _cross(w, jw)
    return (j[0] * wd[0] + g[0], j[1] * wd[1] + g[1], j[2] * wd[2] + g[2])


def solve3(m, b):
    """Solve the 3×3 system m x = b (row tuples) by Cramer's rule; m is well conditioned here."""
    (a, bb, c), (d, e, f), (g, h, i) = m
    co0 = e * i - f * h
    co1 = f * g - d * i
    co2 = d * h - e * g
    det = a * co0 + bb * co1 + c * co2
    x0 = (b[0] * co0 + bb * (b[2] * f - b[1] * i) + c * (b[1] * h - b[2] * e)) / det
    x1 = (a * (b[1] * i - b[2] * f) + b[0] * co1 + c * (b[2] * d - b[1] * g)) / det
    x2 = (a * (e * b[2] - h * b[1]) + bb * (g * b[1] - d * b[2]) + b[0] * co2) / det
    return (x0, x1, x2)
