"""The plant's step (SPEC §2, the integrator and stick/slip decision `plant` describes) as one
function on floats, tuples and arrays: `Plant.step` runs it as Python or compiled (`jit`).

The Newton–Euler recursion, the motors and the Stribeck friction are `dynamics`', `kinematics`',
`motor`'s and `friction`'s own functions; this module adds the Karnopp stick/slip decision, the
constrained solve and RK4 with substeps. Python callables cannot run compiled: `Plant` evaluates
the base motion and the prescribed motions at `stage_times` (each substep's start and midpoint,
and the step's end) and hands the step tables of them.

Parameters travel as one float vector (`pack_params`): inertias, then per axis the motor
(k_t, k_e, n, R_ohm, L_H, b_m) and the friction (F_c, F_m, v_s, k_v, alpha), then friction_enabled.
Tables are indexed row by row (`base[r][c]`), so the Python step takes nested lists as well as
the arrays the compiled one takes.
"""

import numpy as np

from arssp_hil.model.dynamics import _mass_rows, _torques, solve3
from arssp_hil.model.friction import _sliding_friction_Nm, _sticks
from arssp_hil.model.jit import entry, jitable
from arssp_hil.model.kinematics import _gyros, _trig
from arssp_hil.model.motor import _axis_torque_Nm, _current_rate_A_s, _static_current_A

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


@jitable
def _substep(t_start, t_end, h, n, k):
    """(t0, t1) of substep k of n, each h long; the last ends at t_end exactly."""
    return t_start + k * h, (t_start + (k + 1) * h if k + 1 < n else t_end)


@entry(example=lambda: (0.0, 1e-3, 2.5e-4, 4))
def stage_times(t_start, t_end, h, n):
    """[t0, tm] of each substep, then t_end: the times at which the plant samples its inputs."""
    out = np.empty(2 * n + 1)
    for k in range(n):
        t0, t1 = _substep(t_start, t_end, h, n, k)
        out[2 * k] = t0
        out[2 * k + 1] = t0 + 0.5 * (t1 - t0)
    out[2 * n] = t_end
    return out


@jitable
def _with(t, j, x):
    """The tuple t with t[j] = x."""
    return (x if j == 0 else t[0], x if j == 1 else t[1], x if j == 2 else t[2])


@jitable
def _constrained_solve(mm, rhs, on, acc):
    """θ'' with θ''_C = acc_C on the constrained axes C (on[j]), M_FF θ''_F = rhs_F − M_FC θ''_C."""
    n_on = int(on[0]) + int(on[1]) + int(on[2])
    if n_on == 0:
        return solve3(mm, rhs)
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


# -- the loads and the stick/slip decision ------------------------------------------------------
@jitable
def _axis_load(P, j, u, v, i, sign):
    """(motor torque − friction where sign != 0, i') of axis j."""
    m = _MOTOR + 6 * j
    k_t, k_e, n, r_ohm, l_h, b_m = P[m], P[m + 1], P[m + 2], P[m + 3], P[m + 4], P[m + 5]
    di = 0.0
    if l_h > 0.0:
        cur = i
        di = _current_rate_A_s(u, v, cur, k_e, n, r_ohm, l_h)
    else:
        cur = _static_current_A(u, v, k_e, n, r_ohm)
    rhs = _axis_torque_Nm(cur, v, k_t, n, b_m)
    if sign != 0.0:
        f = _FRICTION + 5 * j
        rhs -= _sliding_friction_Nm(v, sign, P[f], P[f + 1], P[f + 2], P[f + 3])
    return rhs, di


@jitable
def _accels(P, wb, wbd, q, v, i, u, on, acc, sign):
    """(θ'', i', rhs, M) with the axes in `on` constrained to `acc`; friction where not constrained."""
    return _accels_at(P, wb, wbd, _trig(q), v, i, u, on, acc, sign)


@jitable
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


@jitable
def _sgn(x):
    return float((x > 0.0) - (x < 0.0))


@jitable
def _friction_modes(P, wb, wbd, q, v, i, u, on, acc, sign):
    """Stick/slip at a substep's start (`plant` describes the decision): updates `sign` in place,
    returns (v with held rates zeroed, constrained axes, their θ'')."""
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
            stick = stick and _sticks(0.0, drive, f_m, P[_FRICTION + 5 * j + 4])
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
@jitable
def _row(base, r):
    """(ω_b, ω_b') at stage row r; a one-row table is a constant base motion."""
    row = base[r if len(base) > 1 else 0]
    return (row[0], row[1], row[2]), (row[3], row[4], row[5])


@jitable
def _prescribe(presc, r, on, q, v, acc):
    """q, v and acc with the prescribed axes' θ, θ', θ'' at stage row r."""
    for j in range(3):
        if on[j]:
            row = presc[r][j]
            q = _with(q, j, row[0])
            v = _with(v, j, row[1])
            acc = _with(acc, j, row[2])
    return q, v, acc


@jitable
def _add(x, dx, c):
    return (x[0] + c * dx[0], x[1] + c * dx[1], x[2] + c * dx[2])


@jitable
def _stage(P, base, presc, r, p_on, any_p, q, v, i, u, on, acc, sign):
    """One RK4 evaluation at stage row r: (θ', θ'', i', the gyros)."""
    if any_p:
        q, v, acc = _prescribe(presc, r, p_on, q, v, acc)
    wb, wbd = _row(base, r)
    trig = _trig(q)
    a, di, _, _ = _accels_at(P, wb, wbd, trig, v, i, u, on, acc, sign)
    return v, a, di, _gyros(trig, v, wb)


@jitable
def _rk4_sum(x, h, k1, k2, k3, k4):
    c = h / 6.0
    return (x[0] + c * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
            x[1] + c * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
            x[2] + c * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]))


def _example_step():
    """Arguments of the types `Plant` passes the compiled step."""
    state = np.zeros(9)
    return (np.ones(_FRICTION_ON + 1), 1, 0.0, 1e-3, 1e-3, np.zeros((1, 6)), np.zeros(3, dtype=np.bool_),
            np.zeros((1, 3, 3)), np.zeros(3), state[0:3], state[3:6], state[6:9], np.zeros(3))


@entry(example=_example_step)
def step(P, n, t_start, t_end, h_sub, base, p_on, presc, u, theta, theta_dot, current, sign):
    """Advance one control period: returns [θ, θ', i_out, ∫ g dt over the period] (12,); updates
    `sign` (the sliding friction's sign per axis) in place. base: (2n+1, 6) [ω_b, ω_b'] at the
    stage times, or (1, 6) when constant; presc: (2n+1, 3, 3) [θ, θ', θ''] of the axes with p_on[j]
    at the stage times."""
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
            out[6 + j] = _static_current_A(uu[j], v[j], P[m + 1], P[m + 2], P[m + 3])
    return out
