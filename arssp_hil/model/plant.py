"""The simulated plant: gimbal dynamics + motors + friction + base motion, one control period a step.

Integrator: classical 4th-order Runge–Kutta on (θ, θ', i) with `substeps` equal substeps per
control period, the voltage u held over the period (zero-order hold, as the amplifier does).
Why RK4: the smooth part (rigid-body gyroscopic coupling, back-EMF) should not leak energy — with
no input it conserves kinetic energy to ~1e-14 relative over 10 s at 0.25 ms — and the motor's
electrical pole −R/L (when L > 0) is inside RK4's stability region only if R h / L ≤ 2.5, which
is checked (raise `substeps` for a fast pole). Why substeps: the friction is not smooth. The
Karnopp stick/slip decision and the sign of the sliding friction are made at each substep
boundary and frozen inside the substep, so no discontinuity falls inside an RK4 stage; the
substep h = dt/substeps is the time resolution of stick, slip and velocity reversal.

Stiction at a substep boundary: an axis is a stick candidate when |θ'| < α or its rate has
reversed against the sign of the friction it slid with. Candidates are held (θ' = 0, θ'' = 0)
and their holding torque D_j = T_j − h_j − Σ_k M_jk θ''_k (the reaction the bearing must give,
with the other axes' accelerations solved) is compared with F_m; while any exceeds F_m, the
axis with the largest excess breaks away with friction F_m opposing D_j (the Stribeck curve
signed by sgn D_j), and the rest are re-tested.

Prescribed axes: for the axis set P with θ_P, θ'_P, θ''_P given by callables `t_s -> (θ, θ', θ'')`,
the free axes F solve M_FF θ''_F = T_F − h_F − M_FP θ''_P, with θ_P, θ'_P taken from the
prescription at every stage time; θ_P follows the prescription exactly. Held (stuck) axes are
treated the same way with θ'' = 0.

Boresight: the camera looks along the azimuth frame's +Z axis (nadir). Pitch (about X), roll
(about Y) and base turns about base X and Y all tilt it; azimuth turns about it.
`boresight_error_rad` is the camera frame's rotation since t = 0 in inertial coordinates (the
base frame at zero base angles), about inertial X and Y.

Gyros: `gyro_rates` are the three rates at the end of the step (a point sample);
`gyro_mean_rates` their mean over the step, ∫ g dt / dt, integrated beside the state with the same
RK4 stages (what an integrating gyro board reports: drivers/README.md "Sensor board"): it sees every
motion within the period, a joint that sticks mid-period included.

Compiled kernel: by default `step` runs `plant_kernel.step`, a numba translation of the Python
step below, bit-identical to it; the Python code stays the reference. `ARSSP_HIL_JIT=0` (or
`Plant(..., jit=False)`) runs the Python step and never imports numba. The base motion and the
prescribed callables stay Python: they are evaluated at the step's stage times (a `Still` base,
or one that says it is `constant_within_step` this step, once; a prescribed callable with a
`samples(times)` method, the rig's `HermiteSegment`, gives all of them in one call) and handed to
the kernel as arrays, so `prescribed` may change between steps as before.
`jit.load_kernel` loads the kernel from numba's disk cache, or compiles it.
"""

import math
from dataclasses import dataclass

import numpy as np

from arssp_hil import AXES
from arssp_hil.errors import ProfileError, UsageError
from arssp_hil.model.base_motion import Still
from arssp_hil.model.dynamics import GimbalDynamics, solve3
from arssp_hil.model.friction import StribeckParams, sliding_friction_Nm, sticks
from arssp_hil.model.jit import jit_enabled, load_kernel
from arssp_hil.model.kinematics import _ZERO3, _as3, gyro_rates
from arssp_hil.model.motor import MotorParams, axis_torque_Nm, current_rate_A_s, static_current_A

_RK4_ELECTRICAL_LIMIT = 2.5   # max R h / L, inside RK4's real-axis stability bound 2.785


@dataclass(frozen=True)
class PlantParams:
    """Inertias ((Jrx,Jry,Jrz), (Jpx,Jpy,Jpz), (Jyx,Jyy,Jyz)) kg·m², three motors, three frictions."""

    inertia_kg_m2: tuple
    motors: tuple
    friction: tuple
    dt_s: float = 1e-3
    substeps: int = 4
    friction_enabled: bool = True

    def __post_init__(self):
        if not (self.dt_s > 0.0 and int(self.substeps) == self.substeps and self.substeps >= 1):
            raise UsageError(f"PlantParams: need dt_s > 0 and whole substeps >= 1, got "
                             f"{self.dt_s}, {self.substeps}")
        h = self.dt_s / self.substeps
        for axis, m in zip(AXES, self.motors):
            if m.L_H > 0.0 and m.R_ohm * h / m.L_H > _RK4_ELECTRICAL_LIMIT:
                need = math.ceil(m.R_ohm * self.dt_s / (_RK4_ELECTRICAL_LIMIT * m.L_H))
                raise UsageError(f"plant.motors.{axis}.L_H: electrical time constant L/R = "
                                 f"{m.L_H / m.R_ohm:.3g} s is too short for substeps "
                                 f"{self.substeps}; use plant.substeps >= {need}")

    def dynamics(self):
        """The GimbalDynamics of these inertias."""
        return GimbalDynamics(*self.inertia_kg_m2)

    @classmethod
    def from_profile(cls, data):
        """From a validated profile dict: data["plant"] and data["sample_time_s"] (see sim.yaml)."""
        problems = []

        def get(path):
            node = data
            for key in path.split("."):
                if not isinstance(node, dict) or key not in node:
                    problems.append(f"{path}: missing")
                    return None
                node = node[key]
            return node

        inertia, motors, friction = [], [], []
        for axis in AXES:
            inertia.append(get(f"plant.inertia_kg_m2.{axis}"))
            for path, kind, out in ((f"plant.motors.{axis}", MotorParams, motors),
                                    (f"plant.friction.{axis}", StribeckParams, friction)):
                block = get(path)
                if block is None:
                    continue
                try:
                    out.append(kind(**block))
                except (TypeError, UsageError) as exc:
                    problems.append(f"{path}: {exc}")
        dt_s, substeps = get("sample_time_s"), get("plant.substeps")
        if problems:
            raise ProfileError(problems)
        try:
            return cls(tuple(tuple(float(v) for v in j) for j in inertia), tuple(motors),
                       tuple(friction), float(dt_s), int(substeps),
                       bool(data["plant"].get("friction_enabled", True)))
        except UsageError as exc:
            raise ProfileError([str(exc)]) from None


class Plant:
    """The three-axis plant advanced one control period per `step(u_V)`; deterministic.

    State: t_s, theta (rad), theta_dot (rad/s), current_A — numpy (3,), order roll, pitch, azimuth.
    `prescribed` maps axis index → callable t_s -> (θ, θ', θ''). `theta0_rad`, `theta_dot0_rad_s`
    set the initial state of the free axes. `jit`: True the compiled kernel, False the Python
    step, None (default) `jit_enabled()`.
    """

    def __init__(self, params, base_motion, prescribed=None, theta0_rad=None,
                 theta_dot0_rad_s=None, jit=None):
        self.params = params
        self.base_motion = base_motion
        self.prescribed = dict(prescribed or {})
        for j, fn in self.prescribed.items():
            if j not in (0, 1, 2) or not callable(fn):
                raise UsageError(f"Plant prescribed: expected axis index 0, 1 or 2 → callable "
                                 f"t_s -> (θ, θ', θ''), got {j!r}: {fn!r}")
        self._dyn = params.dynamics()
        self._h = params.dt_s / params.substeps
        self._steps = 0
        self._cache = {}
        self.t_s = 0.0
        q = list(_as3(theta0_rad if theta0_rad is not None else _ZERO3))
        v = list(_as3(theta_dot0_rad_s if theta_dot0_rad_s is not None else _ZERO3))
        self._apply_prescribed(0.0, q, v)
        self.theta, self.theta_dot = np.array(q), np.array(v)
        self._u = (0.0, 0.0, 0.0)
        self.current_A = np.array(self._currents_out(v, [0.0, 0.0, 0.0]))
        self._sign = [0.0, 0.0, 0.0]     # sign of the sliding friction in the last substep
        self._base_turn = (None, None)  # (base angles, C_by(base angles)): kept while the base holds still
        self._cam0 = self._camera_from_inertial()
        self._boresight, self._boresight_step = (0.0, 0.0), -1
        self._gyro_turn = None           # ∫ g dt over the last step (3,); None before the first
        kernel = load_kernel() if (jit_enabled() if jit is None else jit) else None
        self._kernel = kernel.step if kernel is not None else None
        if kernel is not None:
            self._kernel_gyro = kernel.gyro_rates
            self._stage_times = kernel.stage_times
            self._sign = np.zeros(3)
            self._packed = kernel.pack_params(params)
            self._still = self._still_row = None
            self._row_of = None  # the BaseState `_base_row` holds (a turntable at rest keeps its one)
            self._no_prescription = (np.zeros(3, dtype=np.bool_), np.zeros((1, 3, 3)))

    # -- public ------------------------------------------------------------------------------
    def step(self, u_V):
        """Advance one control period dt_s with u_V (3,) held (zero-order hold)."""
        if self._kernel is not None:
            self._step_kernel(u_V)
            return
        self._u = _as3(u_V)
        q, v = list(self.theta.tolist()), list(self.theta_dot.tolist())
        i = list(self.current_A.tolist())
        n, h = self.params.substeps, self._h
        t_start, t_end = self._steps * self.params.dt_s, (self._steps + 1) * self.params.dt_s
        self._cache.clear()
        turn = [0.0, 0.0, 0.0]           # ∫ g dt over the step
        for k in range(n):
            t0, t1 = t_start + k * h, (t_start + (k + 1) * h if k + 1 < n else t_end)
            fixed = self._friction_modes(t0, q, v, i)
            q, v, i, turn = self._rk4(t0, t1, q, v, i, turn, fixed)
            self._apply_prescribed(t1, q, v)
        self._gyro_turn = np.array(turn)
        self._steps += 1
        self.t_s = t_end
        self.theta, self.theta_dot = np.array(q), np.array(v)
        self.current_A = np.array(self._currents_out(v, i))

    def base_state(self):
        """The base's BaseState at t_s."""
        return self.base_motion.sample(self.t_s)

    def gyro_rates(self):
        """The three gyros [ω_r[1], ω_p[0], ω_y[2]] (rad/s), exact."""
        omega_b = self.base_state().omega_b
        if self._kernel is None:
            return gyro_rates(self.theta, self.theta_dot, omega_b)
        return np.array(self._kernel_gyro(*self.theta.tolist(), *self.theta_dot.tolist(), *_as3(omega_b)))

    def gyro_mean_rates(self):
        """The three gyros' mean over the last step, ∫ g dt / dt (rad/s); before the first step
        the rates themselves."""
        if self._gyro_turn is None:
            return self.gyro_rates()
        return self._gyro_turn / self.params.dt_s

    def encoder_angles(self):
        """The three encoder angles θ (rad), exact."""
        return self.theta.copy()

    def boresight_error_rad(self):
        """(x, y): the camera frame's rotation since t = 0 about inertial X and Y (rad), computed
        once per step (the autocollimator and the cycle record both read it)."""
        if self._boresight_step != self._steps:
            self._boresight, self._boresight_step = self._boresight_now(), self._steps
        return self._boresight

    def _boresight_now(self):
        c, c0 = self._camera_from_inertial(), self._cam0
        # δ = Cᵀ C0 (row-major 9-tuples), the rotation since t = 0; its axis–angle vector from the
        # skew part and the trace
        d = [c[i] * c0[j] + c[3 + i] * c0[3 + j] + c[6 + i] * c0[6 + j] for i in range(3) for j in range(3)]
        vx, vy, vz = 0.5 * (d[7] - d[5]), 0.5 * (d[2] - d[6]), 0.5 * (d[3] - d[1])
        s = math.sqrt(vx * vx + vy * vy + vz * vz)
        angle = math.atan2(s, 0.5 * (d[0] + d[4] + d[8] - 1.0))
        scale = angle / s if s > 1e-300 else 1.0
        return vx * scale, vy * scale

    # -- internals ---------------------------------------------------------------------------
    def _step_kernel(self, u_V):
        """`step` by plant_kernel.step, the inputs sampled at the stage times."""
        n, dt, steps = self.params.substeps, self.params.dt_s, self._steps
        t_start, t_end = float(steps * dt), float((steps + 1) * dt)   # one kernel signature
        times = None
        bm = self.base_motion
        if bm is self._still:
            base = self._still_row
        elif isinstance(bm, Still):          # constant: one row for every stage
            b = bm.sample(t_start)
            self._still, self._still_row = bm, np.array([[*_as3(b.omega_b), *_as3(b.omega_b_dot)]])
            base = self._still_row
        elif getattr(bm, "constant_within_step", False):   # the same at every stage time of this step
            b = bm.sample(t_start)
            if b is not self._row_of:
                self._row_of, self._base_row = b, np.array([[*_as3(b.omega_b), *_as3(b.omega_b_dot)]])
            base = self._base_row
        else:
            times = self._stage_times(t_start, t_end, self._h, n).tolist()
            base = np.empty((len(times), 6))
            for r, t in enumerate(times):
                b = bm.sample(t)
                base[r, :3] = b.omega_b
                base[r, 3:] = b.omega_b_dot
        if self.prescribed:
            times = times or self._stage_times(t_start, t_end, self._h, n).tolist()
            p_on = np.zeros(3, dtype=np.bool_)
            presc = np.zeros((len(times), 3, 3))
            for j, fn in self.prescribed.items():
                p_on[j] = True
                samples = getattr(fn, "samples", None)   # all stage times in one call, flat (HermiteSegment)
                if samples is not None:
                    presc[:, j, :].flat = samples(times)
                else:
                    presc[:, j, :] = [fn(t) for t in times]   # one assignment an axis: no per-cell copy
        else:
            p_on, presc = self._no_prescription
        out = self._kernel(self._packed, n, t_start, t_end, self._h, base, p_on, presc,
                           np.asarray(u_V, dtype=np.float64), self.theta, self.theta_dot,
                           self.current_A, self._sign)
        self._steps = steps + 1
        self.t_s = t_end
        self.theta, self.theta_dot, self.current_A = out[0:3], out[3:6], out[6:9]
        self._gyro_turn = out[9:12]

    def _camera_from_inertial(self):
        """C_by(θ) C_by(base angles), inertial → camera, 9 floats row by row."""
        angles, turn = self._base_turn
        base_angles = self.base_state().angles_rad
        if base_angles is not angles:
            turn = _turn_ypz(_IDENTITY9, _as3(base_angles))
            self._base_turn = (base_angles, turn)
        return _turn_ypz(turn, _as3(self.theta))

    def _apply_prescribed(self, t, q, v):
        for j, fn in self.prescribed.items():
            q[j], v[j], _ = (float(x) for x in fn(t))

    def _sample(self, t):
        """(ω_b, ω_b', {axis: θ''}) at t, cached within a step."""
        hit = self._cache.get(t)
        if hit is None:
            b = self.base_motion.sample(t)
            acc = {j: float(fn(t)[2]) for j, fn in self.prescribed.items()}
            hit = self._cache[t] = (_as3(b.omega_b), _as3(b.omega_b_dot), acc)
        return hit

    def _currents_out(self, v, i):
        return [i[j] if m.L_H > 0.0 else static_current_A(m, self._u[j], v[j])
                for j, m in enumerate(self.params.motors)]

    def _loads(self, t, q, v, i, signs):
        """(rhs = T_motor − friction − h, M, i') at one state; friction only where signs[j] != 0."""
        fr, u = self.params.friction, self._u
        wb, wbd, _ = self._sample(t)
        rhs, di = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
        for j, m in enumerate(self.params.motors):
            if m.L_H > 0.0:
                cur = i[j]
                di[j] = current_rate_A_s(m, u[j], v[j], cur)
            else:
                cur = static_current_A(m, u[j], v[j])
            rhs[j] = axis_torque_Nm(m, cur, v[j])
            if signs[j]:
                rhs[j] -= sliding_friction_Nm(fr[j], v[j], signs[j])
        trig = (math.cos(q[0]), math.sin(q[0]), math.cos(q[1]), math.sin(q[1]),
                math.cos(q[2]), math.sin(q[2]))
        hb = self._dyn._torques(trig, v, _ZERO3, wb, wbd)
        return ([rhs[0] - hb[0], rhs[1] - hb[1], rhs[2] - hb[2]], self._dyn._mass_rows(trig), di)

    def _accels(self, t, q, v, i, fixed):
        """θ'' with the axes in `fixed` (index → θ'') constrained; returns (θ'', i', rhs, M)."""
        signs = [0.0 if j in fixed else self._sign[j] for j in range(3)]
        rhs, mm, di = self._loads(t, q, v, i, signs)
        return _constrained_solve(mm, rhs, fixed), di, rhs, mm

    def _friction_modes(self, t0, q, v, i):
        """Decide stick/slip for this substep; zero the rates of held axes; return the fixed axes."""
        acc_p = self._sample(t0)[2]
        fixed = dict(acc_p)
        if not self.params.friction_enabled:
            self._sign = [0.0, 0.0, 0.0]
            return fixed
        fr = self.params.friction
        free = [j for j in range(3) if j not in acc_p]
        prev, sign = self._sign, [0.0, 0.0, 0.0]
        for j in free:
            sign[j] = float((v[j] > 0.0) - (v[j] < 0.0))
        self._sign = sign
        cand = [j for j in free if abs(v[j]) < fr[j].alpha_rad_s or v[j] * prev[j] < 0.0]
        v_held = list(v)
        while cand:
            for j in cand:
                v_held[j] = 0.0
            trial = {**fixed, **{j: 0.0 for j in cand}}
            a, _, rhs, mm = self._accels(t0, q, v_held, i, trial)
            drive = {j: rhs[j] - sum(mm[j][k] * a[k] for k in range(3)) for j in cand}
            excess = {j: abs(d) - fr[j].F_m_Nm for j, d in drive.items()}
            if all(sticks(fr[j], 0.0, d) for j, d in drive.items()):
                break
            worst = max(excess, key=excess.get)
            cand.remove(worst)
            v_held[worst] = v[worst]
            sign[worst] = float((drive[worst] > 0.0) - (drive[worst] < 0.0))
        for j in cand:
            v[j] = 0.0
            sign[j] = 0.0
            fixed[j] = 0.0
        return fixed

    def _rk4(self, t0, t1, q, v, i, turn, fixed_p):
        """One RK4 substep of (θ, θ', i) and of `turn`, the gyros' integral ∫ g dt."""
        h = t1 - t0
        tm = t0 + 0.5 * h

        def f(t, qs, vs, is_):
            fixed = fixed_p
            if self.prescribed:
                qs, vs = list(qs), list(vs)
                self._apply_prescribed(t, qs, vs)
                fixed = {**fixed_p, **self._sample(t)[2]}
            a, di, _, _ = self._accels(t, qs, vs, is_, fixed)
            return vs, a, di, gyro_rates(qs, vs, self._sample(t)[0]).tolist()

        def add(x, dx, c):
            return [x[0] + c * dx[0], x[1] + c * dx[1], x[2] + c * dx[2]]

        k1 = f(t0, q, v, i)
        k2 = f(tm, add(q, k1[0], 0.5 * h), add(v, k1[1], 0.5 * h), add(i, k1[2], 0.5 * h))
        k3 = f(tm, add(q, k2[0], 0.5 * h), add(v, k2[1], 0.5 * h), add(i, k2[2], 0.5 * h))
        k4 = f(t1, add(q, k3[0], h), add(v, k3[1], h), add(i, k3[2], h))
        out = []
        for x, n in ((q, 0), (v, 1), (i, 2), (turn, 3)):
            out.append([x[j] + h / 6.0 * (k1[n][j] + 2.0 * k2[n][j] + 2.0 * k3[n][j] + k4[n][j])
                        for j in range(3)])
        return out


def _turn_ypz(m, angles):
    """C_py(a2) C_rp(a1) C_br(a0) @ M (the gimbal's turns: about Y, then X, then Z; the frames of
    kinematics.c_br, c_rp and c_py), M and the result as 9 floats row by row."""
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = m
    c, s = math.cos(angles[0]), math.sin(angles[0])     # C_br: rows 0 and 2
    m00, m01, m02, m20, m21, m22 = (c * m00 - s * m20, c * m01 - s * m21, c * m02 - s * m22,
                                    s * m00 + c * m20, s * m01 + c * m21, s * m02 + c * m22)
    c, s = math.cos(angles[1]), math.sin(angles[1])     # C_rp: rows 1 and 2
    m10, m11, m12, m20, m21, m22 = (c * m10 + s * m20, c * m11 + s * m21, c * m12 + s * m22,
                                    c * m20 - s * m10, c * m21 - s * m11, c * m22 - s * m12)
    c, s = math.cos(angles[2]), math.sin(angles[2])     # C_py: rows 0 and 1
    m00, m01, m02, m10, m11, m12 = (c * m00 + s * m10, c * m01 + s * m11, c * m02 + s * m12,
                                    c * m10 - s * m00, c * m11 - s * m01, c * m12 - s * m02)
    return m00, m01, m02, m10, m11, m12, m20, m21, m22


_IDENTITY9 = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


def _constrained_solve(mm, rhs, fixed):
    """θ'' with θ''_C = fixed, and M_FF θ''_F = rhs_F − M_FC θ''_C for the free axes F."""
    if not fixed:
        return list(solve3(mm, rhs))
    free = [j for j in range(3) if j not in fixed]
    a = [fixed.get(j, 0.0) for j in range(3)]
    if not free:
        return a
    b = [rhs[j] - sum(mm[j][c] * a[c] for c in fixed) for j in free]
    if len(free) == 3:
        return list(solve3(mm, b))
    if len(free) == 1:
        j = free[0]
        a[j] = b[0] / mm[j][j]
        return a
    j, k = free
    det = mm[j][j] * mm[k][k] - mm[j][k] * mm[k][j]
    a[j] = (b[0] * mm[k][k] - mm[j][k] * b[1]) / det
    a[k] = (mm[j][j] * b[1] - mm[k][j] * b[0]) / det
    return a
