"""`Plant.step` as one numba kernel: the same arithmetic as `plant.py`, in the same order.

`plant.Plant` is the reference implementation; this module mirrors it expression by expression
(Newton–Euler recursion, motors, Stribeck friction, Karnopp stick/slip decision, constrained solve,
RK4 with substeps), so the two agree bit for bit (tested step by step in
tests/test_model_plant_kernel.py). Python callables cannot run here: `Plant` evaluates the base
motion and the prescribed motions at `stage_times` (each substep's start and midpoint, and the
step's end) and hands the kernel arrays. Imported only when the kernel is used (numba is slow to
import); compiled functions are cached on disk in `jit.cache_dir()` (never beside this file).

Parameters travel as one float64 vector (`pack_params`): inertias, then per axis the motor
(k_t, k_e, n, R_ohm, L_H, b_m) and the friction (F_c, F_m, v_s, k_v, alpha), then friction_enabled.
"""

import math

import numpy as np

from arssp_hil.model.jit import configure_cache

_CACHE = configure_cache() is not None   # before numba is imported: numba reads NUMBA_CACHE_DIR then

from numba import njit, types  # noqa: E402

_MOTOR = 9          # P[_MOTOR + 6 j :]: k_t, k_e, n, R_ohm, L_H, b_m of axis j
_FRICTION = 27      # P[_FRICTION + 5 j :]: F_c, F_m, v_s, k_v, alpha of axis j
_FRICTION_ON = 42
_ZERO3 = (0.0, 0.0, 0.0)


def pack_params(params):
    """The float64 parameter vector of a PlantParams."""
    out = [float(x) for j in params.inertia_kg_m2 for x in j]
    for m in params.motors:
        out += [m.k_t, m.k_e, m.n, m.R_ohm, m.L_H, m.b_m]
    for f in params.friction:
        out += [f.F_c_Nm, f.F_m_Nm, f.v_s_rad_s, f.k_v_Nms, f.alpha_rad_s]
    out.append(1.0 if params.friction_enabled else 0.0)
    return np.array(out, dtype=np.float64)


@njit(cache=_CACHE)
def _substep(t_start, t_end, h, n, k):
    """(t0, t1) of substep k, as plant.Plant.step computes them."""
    return t_start + k * h, (t_start + (k + 1) * h if k + 1 < n else t_end)


@njit(cache=_CACHE)
def stage_times(t_start, t_end, h, n):
    """[t0, tm] of each substep, then t_end: the times at which the plant samples its inputs."""
    out = np.empty(2 * n + 1)
    for k in range(n):
        t0, t1 = _substep(t_start, t_end, h, n, k)
        out[2 * k] = t0
        out[2 * k + 1] = t0 + 0.5 * (t1 - t0)
    out[2 * n] = t_end
    return out


# -- kinematics and dynamics (kinematics.py, dynamics.py) --------------------------------------
@njit(cache=_CACHE)
def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit(cache=_CACHE)
def _rot_y(c, s, v):
    return (c * v[0] - s * v[2], v[1], s * v[0] + c * v[2])


@njit(cache=_CACHE)
def _rot_x(c, s, v):
    return (v[0], c * v[1] + s * v[2], -s * v[1] + c * v[2])


@njit(cache=_CACHE)
def _rot_x_t(c, s, v):
    return (v[0], c * v[1] - s * v[2], s * v[1] + c * v[2])


@njit(cache=_CACHE)
def _rot_z(c, s, v):
    return (c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2])


@njit(cache=_CACHE)
def _rot_z_t(c, s, v):
    return (c * v[0] - s * v[1], s * v[0] + c * v[1], v[2])


@njit(cache=_CACHE)
def _euler(j, w, wd):
    jw = (j[0] * w[0], j[1] * w[1], j[2] * w[2])
    g = _cross(w, jw)
    return (j[0] * wd[0] + g[0], j[1] * wd[1] + g[1], j[2] * wd[2] + g[2])


@njit(cache=_CACHE)
def _torques(jr, jp, jy, trig, qd, qdd, wb, wbd):
    cr, sr, cp, sp, cy, sy = trig
    a = _rot_y(cr, sr, wb)
    w_r = (a[0], a[1] + qd[0], a[2])
    ad = _rot_y(cr, sr, wbd)
    wd_r = (ad[0] - a[2] * qd[0], ad[1] + qdd[0], ad[2] + a[0] * qd[0])
    b = _rot_x(cp, sp, w_r)
    w_p = (b[0] + qd[1], b[1], b[2])
    bd = _rot_x(cp, sp, wd_r)
    wd_p = (bd[0] + qdd[1], bd[1] + b[2] * qd[1], bd[2] - b[1] * qd[1])
    c = _rot_z(cy, sy, w_p)
    w_y = (c[0], c[1], c[2] + qd[2])
    cd = _rot_z(cy, sy, wd_p)
    wd_y = (cd[0] + c[1] * qd[2], cd[1] - c[0] * qd[2], cd[2] + qdd[2])
    t_y = _euler(jy, w_y, wd_y)
    t_p = _euler(jp, w_p, wd_p)
    ty_p = _rot_z_t(cy, sy, t_y)
    t_p = (t_p[0] + ty_p[0], t_p[1] + ty_p[1], t_p[2] + ty_p[2])
    t_r = _euler(jr, w_r, wd_r)
    tp_r = _rot_x_t(cp, sp, t_p)
    return (t_r[1] + tp_r[1], t_p[0], t_y[2])


@njit(cache=_CACHE)
def _static_torques(jr, jp, jy, trig, qdd):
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


@njit(cache=_CACHE)
def _mass_rows(jr, jp, jy, trig):
    c0 = _static_torques(jr, jp, jy, trig, (1.0, 0.0, 0.0))
    c1 = _static_torques(jr, jp, jy, trig, (0.0, 1.0, 0.0))
    c2 = _static_torques(jr, jp, jy, trig, (0.0, 0.0, 1.0))
    return ((c0[0], c1[0], c2[0]), (c0[1], c1[1], c2[1]), (c0[2], c1[2], c2[2]))


@njit(cache=_CACHE)
def _solve3(m, b):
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


@njit(cache=_CACHE)
def _with(t, j, x):
    """The tuple t with t[j] = x."""
    return (x if j == 0 else t[0], x if j == 1 else t[1], x if j == 2 else t[2])


@njit(cache=_CACHE)
def _constrained_solve(mm, rhs, on, acc):
    """θ'' with θ''_C = acc_C on the constrained axes C (on[j]), M_FF θ''_F = rhs_F − M_FC θ''_C."""
    n_on = int(on[0]) + int(on[1]) + int(on[2])
    if n_on == 0:
        return _solve3(mm, rhs)
    a = (acc[0] if on[0] else 0.0, acc[1] if on[1] else 0.0, acc[2] if on[2] else 0.0)
    if n_on == 3:
        return a
    j = 0 if not on[0] else (1 if not on[1] else 2)
    bj = 0.0
    for c in range(3):
        if on[c]:
            bj += mm[j][c] * a[c]
    bj = rhs[j] - bj
    if n_on == 2:
        return _with(a, j, bj / mm[j][j])
    k = 2 if on[1] or j == 1 else 1
    bk = 0.0
    for c in range(3):
        if on[c]:
            bk += mm[k][c] * a[c]
    bk = rhs[k] - bk
    det = mm[j][j] * mm[k][k] - mm[j][k] * mm[k][j]
    a = _with(a, j, (bj * mm[k][k] - mm[j][k] * bk) / det)
    return _with(a, k, (mm[j][j] * bk - mm[k][j] * bj) / det)


# -- motor and friction (motor.py, friction.py) -------------------------------------------------
@njit(cache=_CACHE)
def _axis_load(P, j, u, v, i, sign):
    """(motor torque − friction where sign != 0, i') of axis j."""
    m = _MOTOR + 6 * j
    k_t, k_e, n, r_ohm, l_h, b_m = P[m], P[m + 1], P[m + 2], P[m + 3], P[m + 4], P[m + 5]
    di = 0.0
    if l_h > 0.0:
        cur = i
        di = (u - k_e * n * v - r_ohm * cur) / l_h
    else:
        cur = (u - k_e * n * v) / r_ohm
    rhs = n * k_t * cur - b_m * v
    if sign != 0.0:
        f = _FRICTION + 5 * j
        f_c, f_m, v_s, k_v = P[f], P[f + 1], P[f + 2], P[f + 3]
        level = f_c + (f_m - f_c) * math.exp(-abs(v) / v_s)
        rhs -= level * sign + k_v * v
    return rhs, di


@njit(cache=_CACHE)
def _trig(q):
    return (math.cos(q[0]), math.sin(q[0]), math.cos(q[1]), math.sin(q[1]),
            math.cos(q[2]), math.sin(q[2]))


@njit(cache=_CACHE)
def _accels(P, wb, wbd, q, v, i, u, on, acc, sign):
    """(θ'', i', rhs, M) with the axes in `on` constrained to `acc`; friction where not constrained."""
    return _accels_at(P, wb, wbd, _trig(q), v, i, u, on, acc, sign)


@njit(cache=_CACHE)
def _accels_at(P, wb, wbd, trig, v, i, u, on, acc, sign):
    """`_accels` with θ's cosines and sines given."""
    r0, d0 = _axis_load(P, 0, u[0], v[0], i[0], 0.0 if on[0] else sign[0])
    r1, d1 = _axis_load(P, 1, u[1], v[1], i[1], 0.0 if on[1] else sign[1])
    r2, d2 = _axis_load(P, 2, u[2], v[2], i[2], 0.0 if on[2] else sign[2])
    jr, jp, jy = (P[0], P[1], P[2]), (P[3], P[4], P[5]), (P[6], P[7], P[8])
    hb = _torques(jr, jp, jy, trig, v, _ZERO3, wb, wbd)
    rhs = (r0 - hb[0], r1 - hb[1], r2 - hb[2])
    mm = _mass_rows(jr, jp, jy, trig)
    return _constrained_solve(mm, rhs, on, acc), (d0, d1, d2), rhs, mm


@njit(cache=_CACHE)
def _sgn(x):
    return float((x > 0.0) - (x < 0.0))


@njit(cache=_CACHE)
def _friction_modes(P, wb, wbd, q, v, i, u, on, acc, sign):
    """Stick/slip for one substep (plant._friction_modes): updates `sign` in place, returns
    (v with held rates zeroed, constrained axes, their θ'')."""
    if P[_FRICTION_ON] == 0.0:
        sign[0], sign[1], sign[2] = 0.0, 0.0, 0.0
        return v, on, acc
    prev = (sign[0], sign[1], sign[2])
    cand = (False, False, False)
    for j in range(3):
        sign[j] = 0.0 if on[j] else _sgn(v[j])
        cand = _with(cand, j, not on[j] and (abs(v[j]) < P[_FRICTION + 5 * j + 4]
                                             or v[j] * prev[j] < 0.0))
    v_held = v
    while cand[0] or cand[1] or cand[2]:
        for j in range(3):
            if cand[j]:
                v_held = _with(v_held, j, 0.0)
        trial_on = (on[0] or cand[0], on[1] or cand[1], on[2] or cand[2])
        trial_acc = (0.0 if cand[0] else acc[0], 0.0 if cand[1] else acc[1],
                     0.0 if cand[2] else acc[2])
        a, _, rhs, mm = _accels(P, wb, wbd, q, v_held, i, u, trial_on, trial_acc, sign)
        stick = True
        worst, worst_excess, worst_drive = -1, 0.0, 0.0
        for j in range(3):
            if not cand[j]:
                continue
            s = 0.0
            for k in range(3):
                s += mm[j][k] * a[k]
            drive = rhs[j] - s
            f_m = P[_FRICTION + 5 * j + 1]
            excess = abs(drive) - f_m
            stick = stick and abs(drive) <= f_m
            if worst < 0 or excess > worst_excess:
                worst, worst_excess, worst_drive = j, excess, drive
        if stick:
            break
        cand = _with(cand, worst, False)
        v_held = _with(v_held, worst, v[worst])
        sign[worst] = _sgn(worst_drive)
    for j in range(3):
        if cand[j]:
            v = _with(v, j, 0.0)
            sign[j] = 0.0
            on = _with(on, j, True)
            acc = _with(acc, j, 0.0)
    return v, on, acc


# -- the step -------------------------------------------------------------------------------------
@njit(cache=_CACHE)
def _row(base, r):
    """(ω_b, ω_b') at stage row r; a one-row table is a constant base motion."""
    k = r if base.shape[0] > 1 else 0
    return (base[k, 0], base[k, 1], base[k, 2]), (base[k, 3], base[k, 4], base[k, 5])


@njit(cache=_CACHE)
def _prescribe(presc, r, on, q, v, acc):
    """q, v and acc with the prescribed axes' θ, θ', θ'' at stage row r."""
    for j in range(3):
        if on[j]:
            q = _with(q, j, presc[r, j, 0])
            v = _with(v, j, presc[r, j, 1])
            acc = _with(acc, j, presc[r, j, 2])
    return q, v, acc


@njit(cache=_CACHE)
def _add(x, dx, c):
    return (x[0] + c * dx[0], x[1] + c * dx[1], x[2] + c * dx[2])


@njit(cache=_CACHE)
def _gyros(trig, v, wb):
    """kinematics.gyro_rates: (ω_r[1], ω_p[0], ω_y[2]) for θ (its cosines and sines), θ', ω_b."""
    a = _rot_y(trig[0], trig[1], wb)
    w_r = (a[0], a[1] + v[0], a[2])
    b = _rot_x(trig[2], trig[3], w_r)
    w_p = (b[0] + v[1], b[1], b[2])
    c = _rot_z(trig[4], trig[5], w_p)
    return (w_r[1], w_p[0], c[2] + v[2])


@njit(cache=_CACHE)
def _stage(P, base, presc, r, p_on, any_p, q, v, i, u, on, acc, sign):
    """One RK4 evaluation at stage row r: (θ', θ'', i', the gyros)."""
    if any_p:
        q, v, acc = _prescribe(presc, r, p_on, q, v, acc)
    wb, wbd = _row(base, r)
    trig = _trig(q)
    a, di, _, _ = _accels_at(P, wb, wbd, trig, v, i, u, on, acc, sign)
    return v, a, di, _gyros(trig, v, wb)


@njit(cache=_CACHE)
def _rk4_sum(x, h, k1, k2, k3, k4):
    c = h / 6.0
    return (x[0] + c * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
            x[1] + c * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
            x[2] + c * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]))


@njit(cache=_CACHE)
def step(P, n, t_start, t_end, h_sub, base, p_on, presc, u, theta, theta_dot, current, sign):
    """Advance one control period: returns [θ, θ', i_out, ∫ g dt over the period] (12,); updates
    `sign` (the sliding friction's sign per axis) in place. base: (2n+1, 6) [ω_b, ω_b'] at the stage times, or (1, 6)
    when constant; presc: (2n+1, 3, 3) [θ, θ', θ''] of the axes with p_on[j] at the stage times."""
    p_on = (p_on[0], p_on[1], p_on[2])
    any_p = p_on[0] or p_on[1] or p_on[2]
    q = (theta[0], theta[1], theta[2])
    v = (theta_dot[0], theta_dot[1], theta_dot[2])
    i = (current[0], current[1], current[2])
    uu = (u[0], u[1], u[2])
    turn = _ZERO3
    for k in range(n):
        r0 = 2 * k
        _, _, acc = _prescribe(presc, r0, p_on, q, v, _ZERO3)
        wb, wbd = _row(base, r0)
        v, on, acc = _friction_modes(P, wb, wbd, q, v, i, uu, p_on, acc, sign)
        t0, t1 = _substep(t_start, t_end, h_sub, n, k)
        h = t1 - t0
        k1 = _stage(P, base, presc, r0, p_on, any_p, q, v, i, uu, on, acc, sign)
        k2 = _stage(P, base, presc, r0 + 1, p_on, any_p, _add(q, k1[0], 0.5 * h),
                    _add(v, k1[1], 0.5 * h), _add(i, k1[2], 0.5 * h), uu, on, acc, sign)
        k3 = _stage(P, base, presc, r0 + 1, p_on, any_p, _add(q, k2[0], 0.5 * h),
                    _add(v, k2[1], 0.5 * h), _add(i, k2[2], 0.5 * h), uu, on, acc, sign)
        k4 = _stage(P, base, presc, r0 + 2, p_on, any_p, _add(q, k3[0], h), _add(v, k3[1], h),
                    _add(i, k3[2], h), uu, on, acc, sign)
        q = _rk4_sum(q, h, k1[0], k2[0], k3[0], k4[0])
        v = _rk4_sum(v, h, k1[1], k2[1], k3[1], k4[1])
        i = _rk4_sum(i, h, k1[2], k2[2], k3[2], k4[2])
        turn = _rk4_sum(turn, h, k1[3], k2[3], k3[3], k4[3])
        if any_p:
            q, v, _ = _prescribe(presc, r0 + 2, p_on, q, v, _ZERO3)
    out = np.empty(12)
    for j in range(3):
        m = _MOTOR + 6 * j
        out[j], out[3 + j], out[9 + j] = q[j], v[j], turn[j]
        if P[m + 4] > 0.0:
            out[6 + j] = i[j]
        else:
            out[6 + j] = (uu[j] - P[m + 1] * P[m + 2] * v[j]) / P[m + 3]
    return out


# -- the model's per-period evaluations outside the step (the decoupler's nominal model, the gyros):
# scalars in, so each has one signature, compiled when this module is imported (or loaded from the
# cache), and a Python int converts instead of compiling again
_V3 = types.UniTuple(types.float64, 3)
_F = types.float64


@njit((_V3, _V3, _V3) + (_F,) * 12, cache=_CACHE)
def bias_and_mass_rows(jr, jp, jy, q0, q1, q2, v0, v1, v2, w0, w1, w2, d0, d1, d2):
    """dynamics.GimbalDynamics.bias_and_mass_rows: (h, M rows) for θ, θ', ω_b, ω_b'."""
    trig = _trig((q0, q1, q2))
    return (_torques(jr, jp, jy, trig, (v0, v1, v2), _ZERO3, (w0, w1, w2), (d0, d1, d2)),
            _mass_rows(jr, jp, jy, trig))


@njit(cache=_CACHE)
def _carried(trig, qd, qdd, wb, wbd):
    cr, sr, cp, sp = trig[0], trig[1], trig[2], trig[3]
    a = _rot_y(cr, sr, wb)
    ad = _rot_y(cr, sr, wbd)
    wd_r = (ad[0] - a[2] * qd[0], ad[1] + qdd[0], ad[2] + a[0] * qd[0])
    b1 = cp * (a[1] + qd[0]) + sp * a[2]
    return (ad[1], wd_r[0], -sp * wd_r[1] + cp * wd_r[2] - b1 * qd[1])


@njit((_V3, _V3, _V3) + (_F,) * 15, cache=_CACHE)
def bias_mass_rows_carried(jr, jp, jy, q0, q1, q2, v0, v1, v2, a0, a1, a2, w0, w1, w2, d0, d1, d2):
    """dynamics.GimbalDynamics.bias_mass_rows_carried: (h, M rows, carried accelerations) for
    θ, θ', θ'', ω_b, ω_b'."""
    trig = _trig((q0, q1, q2))
    qd, wb, wbd = (v0, v1, v2), (w0, w1, w2), (d0, d1, d2)
    return (_torques(jr, jp, jy, trig, qd, _ZERO3, wb, wbd), _mass_rows(jr, jp, jy, trig),
            _carried(trig, qd, (a0, a1, a2), wb, wbd))


@njit((_F,) * 9, cache=_CACHE)
def gyro_rates(q0, q1, q2, v0, v1, v2, w0, w1, w2):
    """kinematics.gyro_rates: the gyros (ω_r[1], ω_p[0], ω_y[2]) for θ, θ', ω_b."""
    return _gyros(_trig((q0, q1, q2)), (v0, v1, v2), (w0, w1, w2))


def warm_up():
    """Compile `step` (or load it from the cache) for the argument types `Plant` passes."""
    params = np.ones(_FRICTION_ON + 1)
    state = np.zeros(9)
    step(params, 1, 0.0, 1e-3, 1e-3, np.zeros((1, 6)), np.zeros(3, dtype=np.bool_),
         np.zeros((1, 3, 3)), np.zeros(3), state[0:3], state[3:6], state[6:9], np.zeros(3))
