"""Three-frame kinematics of the gimbal (SPEC §2, paper eqs. 1–5).

Frames outer to inner: base b → roll r (about base Y by θr) → pitch p (about roll X by θp) →
azimuth y (about pitch Z by θy). A matrix C_ab gives a vector's coordinates in the child frame b
from its coordinates in the parent frame a. Every frame rate ω_k is the frame's inertial angular
velocity in its own coordinates; every ω_k' is its inertial derivative in its own coordinates
(which, for a frame's own rate, is the derivative of its components).

The gyros measure g = [ω_r[1], ω_p[0], ω_y[2]] = K(θ) ω_b + L(θ) θ'. K is a row permutation of
the identity at zero angles (the gyro order is roll/Y, pitch/X, azimuth/Z) with det K = −cos θp,
so ω_b is recoverable everywhere except at θp = ±90°.

The private scalar helpers (floats and tuples, `math`) are the maths itself, marked `jitable`:
the plant's step and `dynamics` call them, as Python or compiled (`jit`); the public functions take
and return numpy arrays.
"""

import math

import numpy as np

from arssp_hil.model.jit import entry, jitable

_ZERO3 = (0.0, 0.0, 0.0)


def _as3(x):
    """A 3-vector as a tuple of Python floats (fast to index and multiply)."""
    if isinstance(x, np.ndarray):
        return tuple(x.tolist())
    return (float(x[0]), float(x[1]), float(x[2]))


@jitable
def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@jitable
def _rot_y(c, s, v):
    """C_br(θ) v: parent → child coordinates for a turn about Y."""
    return (c * v[0] - s * v[2], v[1], s * v[0] + c * v[2])


@jitable
def _rot_x(c, s, v):
    """C_rp(θ) v."""
    return (v[0], c * v[1] + s * v[2], -s * v[1] + c * v[2])


@jitable
def _rot_x_t(c, s, v):
    """C_rp(θ)ᵀ v."""
    return (v[0], c * v[1] - s * v[2], s * v[1] + c * v[2])


@jitable
def _rot_z(c, s, v):
    """C_py(θ) v."""
    return (c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2])


@jitable
def _rot_z_t(c, s, v):
    """C_py(θ)ᵀ v."""
    return (c * v[0] - s * v[1], s * v[0] + c * v[1], v[2])


@jitable
def _trig(theta):
    """(cr, sr, cp, sp, cy, sy) for theta = (θr, θp, θy)."""
    return (math.cos(theta[0]), math.sin(theta[0]), math.cos(theta[1]), math.sin(theta[1]),
            math.cos(theta[2]), math.sin(theta[2]))


@jitable
def _rates(trig, qd, wb):
    """(ω_r, ω_p, ω_y), each frame's inertial rate in its own coordinates: the parent's rate turned
    into the frame, plus the frame's own joint rate about its axis."""
    cr, sr, cp, sp, cy, sy = trig
    a = _rot_y(cr, sr, wb)
    w_r = (a[0], a[1] + qd[0], a[2])
    b = _rot_x(cp, sp, w_r)
    w_p = (b[0] + qd[1], b[1], b[2])
    c = _rot_z(cy, sy, w_p)
    w_y = (c[0], c[1], c[2] + qd[2])
    return w_r, w_p, w_y


@jitable
def _chain(trig, qd, qdd, wb, wbd):
    """Frame rates and inertial accelerations, each in its own frame (SPEC §2 kinematics).

    ω_k' = C ω_parent' + (C ω_parent) × (q_k' e_k) + q_k'' e_k: the middle term is the
    derivative of the rotating matrix C (C ω_parent is ω_k less its joint's rate: the same
    components off the joint's axis). Returns (w_r, w_p, w_y, wd_r, wd_p, wd_y).
    """
    cr, sr, cp, sp, cy, sy = trig
    w_r, w_p, w_y = _rates(trig, qd, wb)
    ad = _rot_y(cr, sr, wbd)
    # (C_br ω_b) × (qd_r e2) = (-w_r2 qd_r, 0, w_r0 qd_r)
    wd_r = (ad[0] - w_r[2] * qd[0], ad[1] + qdd[0], ad[2] + w_r[0] * qd[0])
    bd = _rot_x(cp, sp, wd_r)
    # (C_rp ω_r) × (qd_p e1) = (0, w_p2 qd_p, -w_p1 qd_p)
    wd_p = (bd[0] + qdd[1], bd[1] + w_p[2] * qd[1], bd[2] - w_p[1] * qd[1])
    cd = _rot_z(cy, sy, wd_p)
    # (C_py ω_p) × (qd_y e3) = (w_y1 qd_y, -w_y0 qd_y, 0)
    wd_y = (cd[0] + w_y[1] * qd[2], cd[1] - w_y[0] * qd[2], cd[2] + qdd[2])
    return w_r, w_p, w_y, wd_r, wd_p, wd_y


@jitable
def _gyros(trig, qd, wb):
    """The three gyros (ω_r[1], ω_p[0], ω_y[2]) for θ (its cosines and sines), θ', ω_b."""
    w_r, w_p, w_y = _rates(trig, qd, wb)
    return (w_r[1], w_p[0], w_y[2])


@entry(signature=lambda t: (t.float64,) * 9)
def gyros_of(q0, q1, q2, v0, v1, v2, w0, w1, w2):
    """`gyro_rates` on scalars, as a float tuple: θ, θ', ω_b."""
    return _gyros(_trig((q0, q1, q2)), (v0, v1, v2), (w0, w1, w2))


@jitable
def _carried(trig, qd, qdd, wb, wbd):
    """Each frame's inertial acceleration about its own axis less its own joint's acceleration —
    what the base and the outer joints give it: (wd_r[1] − θr'', wd_p[0] − θp'', wd_y[2] − θy'')
    of `_chain`, written out (no frame's own θ'' enters its share, so none is added and taken off).
    Roll: the base's about Y; pitch: the roll frame's about X; azimuth: the pitch frame's about Z."""
    cr, sr, cp, sp = trig[0], trig[1], trig[2], trig[3]
    a = _rot_y(cr, sr, wb)
    ad = _rot_y(cr, sr, wbd)
    wd_r = (ad[0] - a[2] * qd[0], ad[1] + qdd[0], ad[2] + a[0] * qd[0])
    b1 = cp * (a[1] + qd[0]) + sp * a[2]          # the pitch frame's rate about its Y, C_rp ω_r
    return (ad[1], wd_r[0], -sp * wd_r[1] + cp * wd_r[2] - b1 * qd[1])


def carried_accelerations(theta, theta_dot, theta_ddot, omega_b, omega_b_dot):
    """φ'' − θ'' (rad/s²): each frame's inertial acceleration about its own axis (its gyro's rate's
    derivative) less its joint's, for the joints' motion and the base's (`_carried`)."""
    return np.array(_carried(_trig(_as3(theta)), _as3(theta_dot), _as3(theta_ddot),
                             _as3(omega_b), _as3(omega_b_dot)))


def c_br(theta_r):
    """Base → roll frame, a turn by θr about the base Y axis."""
    c, s = math.cos(theta_r), math.sin(theta_r)
    return np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])


def c_rp(theta_p):
    """Roll → pitch frame, a turn by θp about the roll frame's X axis."""
    c, s = math.cos(theta_p), math.sin(theta_p)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])


def c_py(theta_y):
    """Pitch → azimuth frame, a turn by θy about the pitch frame's Z axis."""
    c, s = math.cos(theta_y), math.sin(theta_y)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


def c_by(theta):
    """Base → azimuth (camera) frame: C_py(θy) C_rp(θp) C_br(θr)."""
    return c_py(theta[2]) @ c_rp(theta[1]) @ c_br(theta[0])


def frame_rates(theta, theta_dot, omega_b):
    """(ω_r, ω_p, ω_y), each frame's inertial rate in its own coordinates (rad/s)."""
    w_r, w_p, w_y = _rates(_trig(_as3(theta)), _as3(theta_dot), _as3(omega_b))
    return np.array(w_r), np.array(w_p), np.array(w_y)


def gyro_rates(theta, theta_dot, omega_b):
    """The three gyros (eq. 5): g = [ω_r[1], ω_p[0], ω_y[2]] in rad/s."""
    return np.array(_gyros(_trig(_as3(theta)), _as3(theta_dot), _as3(omega_b)))


def gyro_matrices(theta):
    """(K, L) with g = K(θ) ω_b + L(θ) θ', read off the kinematics above."""
    cr, sr, cp, sp = math.cos(theta[0]), math.sin(theta[0]), math.cos(theta[1]), math.sin(theta[1])
    k = np.array([[0.0, 1.0, 0.0], [cr, 0.0, -sr], [cp * sr, -sp, cp * cr]])
    l_ = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-sp, 0.0, 1.0]])
    return k, l_


def base_rate_from_gyros(theta, theta_dot, g):
    """ω_b = K⁻¹(g − L θ') in base coordinates (rad/s), by the closed-form inverse of K.

    Row 0 gives ω_by; rows 1 and 2 give the roll-frame X and Z components of ω_b, turned back
    by θr. Singular only at θp = ±90° (far outside the ±10° pitch range).
    """
    qr, qp = float(theta[0]), float(theta[1])
    qd = _as3(theta_dot)
    g0, g1, g2 = _as3(g)
    cr, sr, cp, sp = math.cos(qr), math.sin(qr), math.cos(qp), math.sin(qp)
    wby = g0 - qd[0]
    x_r = g1 - qd[1]                      # roll-frame X component of C_br ω_b
    z_r = (g2 - qd[2] + sp * g0) / cp     # roll-frame Z component of C_br ω_b
    return np.array([cr * x_r + sr * z_r, wby, -sr * x_r + cr * z_r])
