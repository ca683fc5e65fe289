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

Written on floats and tuples, marked `jitable` (`jit`): the plant's step and the decoupler's nominal
model run these functions, as Python or compiled.
"""

import numpy as np

from arssp_hil.errors import UsageError
from arssp_hil.model.jit import entry, jitable
from arssp_hil.model.kinematics import (_ZERO3, _as3, _carried, _chain, _cross, _rot_x, _rot_x_t,
                                        _rot_z, _rot_z_t, _trig)


class GimbalDynamics:
    """Inverse/forward dynamics of the roll–pitch–azimuth gimbal; inertias in kg·m².

    `jit=True`: `bias_and_mass_rows` and `bias_mass_rows_carried` run compiled (the same functions,
    `bias_and_mass_rows_of` and `bias_mass_rows_carried_of`, compiled); everything else, and the
    default, runs them as Python."""

    def __init__(self, roll, pitch, azimuth, jit: bool = False):
        self.j_r = tuple(float(v) for v in roll)
        self.j_p = tuple(float(v) for v in pitch)
        self.j_y = tuple(float(v) for v in azimuth)
        for name, j in (("roll", self.j_r), ("pitch", self.j_p), ("azimuth", self.j_y)):
            if len(j) != 3 or min(j) <= 0.0:
                raise UsageError(f"GimbalDynamics {name} inertia: expected three positive "
                                 f"moments (Jx, Jy, Jz) in kg·m², got {j}")
        self._rows, self._rows_carried = bias_and_mass_rows_of, bias_mass_rows_carried_of
        if jit:
            from arssp_hil.model.jit import compiled   # numba only when asked for

            self._rows, self._rows_carried = compiled(self._rows), compiled(self._rows_carried)

    def __repr__(self):
        return f"GimbalDynamics(roll={self.j_r}, pitch={self.j_p}, azimuth={self.j_y})"

    def bias_and_mass_rows(self, theta, theta_dot, omega_b, omega_b_dot):
        """(h, M rows) as float tuples from float 3-tuples, one trig evaluation: what the decoupler
        needs each period, without numpy's per-call overhead (the same numbers as `bias` and
        `mass_matrix`)."""
        return self._rows(self.j_r, self.j_p, self.j_y, *theta, *theta_dot, *omega_b, *omega_b_dot)

    def bias_mass_rows_carried(self, theta, theta_dot, theta_ddot, omega_b, omega_b_dot):
        """`bias_and_mass_rows` and the frames' carried accelerations (kinematics `_carried`) as
        float tuples: what the inertial-measure decoupler needs each period."""
        return self._rows_carried(self.j_r, self.j_p, self.j_y, *theta, *theta_dot, *theta_ddot,
                                  *omega_b, *omega_b_dot)

    # -- public numpy API ----------------------------------------------------------------------
    def inverse(self, theta, theta_dot, theta_ddot, omega_b, omega_b_dot):
        """Joint torques [T_roll, T_pitch, T_az] (N·m) for the given motion and base motion."""
        return np.array(_torques(self.j_r, self.j_p, self.j_y, _trig(_as3(theta)), _as3(theta_dot),
                                 _as3(theta_ddot), _as3(omega_b), _as3(omega_b_dot)))

    def bias(self, theta, theta_dot, omega_b, omega_b_dot):
        """h(θ, θ', ω_b, ω_b'): the torques with θ'' = 0 (interaxle and base coupling), N·m."""
        return np.array(_torques(self.j_r, self.j_p, self.j_y, _trig(_as3(theta)), _as3(theta_dot),
                                 _ZERO3, _as3(omega_b), _as3(omega_b_dot)))

    def mass_matrix(self, theta):
        """M(θ) (3, 3), kg·m²: symmetric positive definite; diagonal at zero angles."""
        return np.array(_mass_rows(self.j_r, self.j_p, self.j_y, _trig(_as3(theta))))

    def forward(self, theta, theta_dot, torque, omega_b, omega_b_dot):
        """θ'' = M⁻¹ (T − h) (rad/s²) for the net joint torques T (motor minus friction)."""
        trig = _trig(_as3(theta))
        jr, jp, jy = self.j_r, self.j_p, self.j_y
        h = _torques(jr, jp, jy, trig, _as3(theta_dot), _ZERO3, _as3(omega_b), _as3(omega_b_dot))
        t = _as3(torque)
        return np.array(solve3(_mass_rows(jr, jp, jy, trig), (t[0] - h[0], t[1] - h[1], t[2] - h[2])))

    def kinetic_energy(self, theta, theta_dot, omega_b):
        """½ Σ_k ω_kᵀ J_k ω_k over the three frames, with inertial rates (J)."""
        w = _chain(_trig(_as3(theta)), _as3(theta_dot), _ZERO3, _as3(omega_b), _ZERO3)
        return 0.5 * sum(j[0] * v[0] ** 2 + j[1] * v[1] ** 2 + j[2] * v[2] ** 2
                         for j, v in zip((self.j_r, self.j_p, self.j_y), w[:3]))


@jitable
def _euler(j, w, wd):
    """Euler's equation J ω' + ω × J ω for a diagonal J, as a tuple."""
    jw = (j[0] * w[0], j[1] * w[1], j[2] * w[2])
    g = _cross(w, jw)
    return (j[0] * wd[0] + g[0], j[1] * wd[1] + g[1], j[2] * wd[2] + g[2])


@jitable
def _torques(jr, jp, jy, trig, qd, qdd, wb, wbd):
    """[T_roll, T_pitch, T_az] by the recursion, for the frames' inertias jr, jp, jy (3-tuples)."""
    w_r, w_p, w_y, wd_r, wd_p, wd_y = _chain(trig, qd, qdd, wb, wbd)
    cp, sp, cy, sy = trig[2], trig[3], trig[4], trig[5]
    t_y = _euler(jy, w_y, wd_y)
    t_p = _euler(jp, w_p, wd_p)
    ty_p = _rot_z_t(cy, sy, t_y)
    t_p = (t_p[0] + ty_p[0], t_p[1] + ty_p[1], t_p[2] + ty_p[2])
    t_r = _euler(jr, w_r, wd_r)
    tp_r = _rot_x_t(cp, sp, t_p)
    return (t_r[1] + tp_r[1], t_p[0], t_y[2])


@jitable
def _static_torques(jr, jp, jy, trig, qdd):
    """The recursion with all rates and base accelerations zero: T = M(θ) θ''."""
    cr, sr, cp, sp, cy, sy = trig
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


@jitable
def _mass_rows(jr, jp, jy, trig):
    """M(θ) as three row tuples: column j is the recursion with θ'' = e_j and no rates."""
    c0 = _static_torques(jr, jp, jy, trig, (1.0, 0.0, 0.0))
    c1 = _static_torques(jr, jp, jy, trig, (0.0, 1.0, 0.0))
    c2 = _static_torques(jr, jp, jy, trig, (0.0, 0.0, 1.0))
    return ((c0[0], c1[0], c2[0]), (c0[1], c1[1], c2[1]), (c0[2], c1[2], c2[2]))


@jitable
def solve3(m, b):
    """Solve the 3×3 system m x = b (row tuples) by Cramer's rule; m is well conditioned here."""
    a, bb, c = m[0]
    d, e, f = m[1]
    g, h, i = m[2]
    co0 = e * i - f * h
    co1 = f * g - d * i
    co2 = d * h - e * g
    det = a * co0 + bb * co1 + c * co2
    x0 = (b[0] * co0 + bb * (b[2] * f - b[1] * i) + c * (b[1] * h - b[2] * e)) / det
    x1 = (a * (b[1] * i - b[2] * f) + b[0] * co1 + c * (b[2] * d - b[1] * g)) / det
    x2 = (a * (e * b[2] - h * b[1]) + bb * (g * b[1] - d * b[2]) + b[0] * co2) / det
    return (x0, x1, x2)


def _nominal_signature(n_vectors):
    return lambda t: (t.UniTuple(t.float64, 3),) * 3 + (t.float64,) * (3 * n_vectors)


@entry(signature=_nominal_signature(4))
def bias_and_mass_rows_of(jr, jp, jy, q0, q1, q2, v0, v1, v2, w0, w1, w2, d0, d1, d2):
    """(h, M rows) for the inertias jr, jp, jy and θ, θ', ω_b, ω_b' given as scalars."""
    trig = _trig((q0, q1, q2))
    return (_torques(jr, jp, jy, trig, (v0, v1, v2), _ZERO3, (w0, w1, w2), (d0, d1, d2)),
            _mass_rows(jr, jp, jy, trig))


@entry(signature=_nominal_signature(5))
def bias_mass_rows_carried_of(jr, jp, jy, q0, q1, q2, v0, v1, v2, a0, a1, a2, w0, w1, w2, d0, d1, d2):
    """(h, M rows, the frames' carried accelerations) for the inertias jr, jp, jy and θ, θ', θ'',
    ω_b, ω_b' given as scalars."""
    trig = _trig((q0, q1, q2))
    qd, wb, wbd = (v0, v1, v2), (w0, w1, w2), (d0, d1, d2)
    return (_torques(jr, jp, jy, trig, qd, _ZERO3, wb, wbd), _mass_rows(jr, jp, jy, trig),
            _carried(trig, qd, (a0, a1, a2), wb, wbd))
