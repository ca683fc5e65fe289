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

The step: `plant_kernel.step`, one function on floats, tuples and arrays, compiled by default
(`jit`) and run as Python with `ARSSP_HIL_JIT=0` (or `Plant(..., jit=False)`; numba is then never
imported) — the same code either way, so the two agree bit for bit. The base motion and the
prescribed callables stay Python: they are evaluated at the step's stage times (a `Still` base, or
one that says it is `constant_within_step` this step, once; a prescribed callable with a
`samples(times)` method, the rig's `HermiteSegment`, gives all of them in one call) and handed to
the step as tables, so `prescribed` may change between steps.
"""

import math
from dataclasses import dataclass

import numpy as np

from arssp_hil import AXES
from arssp_hil.errors import ProfileError, UsageError
from arssp_hil.model import plant_kernel
from arssp_hil.model.base_motion import Still
from arssp_hil.model.dynamics import GimbalDynamics
from arssp_hil.model.friction import StribeckParams
from arssp_hil.model.jit import compiled, jit_enabled
from arssp_hil.model.kinematics import _ZERO3, _as3, gyros_of
from arssp_hil.model.motor import MotorParams, static_current_A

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
    set the initial state of the free axes. `jit`: True the compiled step, False the step as Python,
    None (default) `jit_enabled()`.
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
        self._h = params.dt_s / params.substeps
        self._steps = 0
        self.t_s = 0.0
        q = list(_as3(theta0_rad if theta0_rad is not None else _ZERO3))
        v = list(_as3(theta_dot0_rad_s if theta_dot0_rad_s is not None else _ZERO3))
        for j, fn in self.prescribed.items():
            q[j], v[j], _ = (float(x) for x in fn(0.0))
        self.theta, self.theta_dot = np.array(q), np.array(v)
        self.current_A = np.array([0.0 if m.L_H > 0.0 else static_current_A(m, 0.0, v[j])
                                   for j, m in enumerate(params.motors)])
        self._base_turn = (None, None)  # (base angles, C_by(base angles)): kept while the base holds still
        self._cam0 = self._camera_from_inertial()
        self._boresight, self._boresight_step = (0.0, 0.0), -1
        self._gyro_turn = None           # ∫ g dt over the last step (3,); None before the first
        self._still = self._still_row = None
        self._row_of = None  # the BaseState `_base_row` holds (a turntable at rest keeps its one)
        self.jit = jit_enabled() if jit is None else bool(jit)   # whether the step runs compiled
        entries = (plant_kernel.step, gyros_of, plant_kernel.stage_times)
        self._step_fn, self._gyros, self._stage_times = (
            tuple(compiled(f) for f in entries) if self.jit else entries)
        # the tables the step takes: arrays compiled; nested lists as Python, whose floats and
        # bools are faster there than numpy's scalars
        self._table = _same if self.jit else np.ndarray.tolist
        self._packed = self._table(plant_kernel.pack_params(params))
        self._sign = self._table(np.zeros(3))      # the sliding friction's sign per axis, last substep
        self._no_prescription = (self._table(np.zeros(3, dtype=np.bool_)), self._table(np.zeros((1, 3, 3))))

    # -- public ------------------------------------------------------------------------------
    def step(self, u_V):
        """Advance one control period dt_s with u_V (3,) held (zero-order hold)."""
        n, dt, steps = self.params.substeps, self.params.dt_s, self._steps
        t_start, t_end = float(steps * dt), float((steps + 1) * dt)   # one compiled signature
        if self.base_motion is self._still:
            base, times = self._still_row, None
        else:
            base, times = self._base_table(t_start, t_end)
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
            p_on, presc = self._table(p_on), self._table(presc)
        else:
            p_on, presc = self._no_prescription
        u, q, v, i = np.asarray(u_V, dtype=np.float64), self.theta, self.theta_dot, self.current_A
        if not self.jit:
            u, q, v, i = u.tolist(), q.tolist(), v.tolist(), i.tolist()
        out = self._step_fn(self._packed, n, t_start, t_end, self._h, base, p_on, presc, u, q, v, i, self._sign)
        self._steps = steps + 1
        self.t_s = t_end
        self.theta, self.theta_dot, self.current_A = out[0:3], out[3:6], out[6:9]
        self._gyro_turn = out[9:12]

    def base_state(self):
        """The base's BaseState at t_s."""
        return self.base_motion.sample(self.t_s)

    def gyro_rates(self):
        """The three gyros [ω_r[1], ω_p[0], ω_y[2]] (rad/s), exact."""
        omega_b = self.base_state().omega_b
        return np.array(self._gyros(*self.theta.tolist(), *self.theta_dot.tolist(), *_as3(omega_b)))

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
    def _base_table(self, t_start, t_end):
        """([ω_b, ω_b'] rows at the step's stage times, or one row when constant over the step;
        the stage times when sampled, else None). A `Still` base's row is kept: `step` reuses it."""
        bm = self.base_motion
        if isinstance(bm, Still):          # constant: one row for every stage
            b = bm.sample(t_start)
            self._still, self._still_row = bm, self._one_row(b)
            return self._still_row, None
        if getattr(bm, "constant_within_step", False):   # the same at every stage time of this step
            b = bm.sample(t_start)
            if b is not self._row_of:
                self._row_of, self._base_row = b, self._one_row(b)
            return self._base_row, None
        times = self._stage_times(t_start, t_end, self._h, self.params.substeps).tolist()
        base = np.empty((len(times), 6))
        for r, t in enumerate(times):
            b = bm.sample(t)
            base[r, :3] = b.omega_b
            base[r, 3:] = b.omega_b_dot
        return self._table(base), times

    def _one_row(self, b):
        """The one-row table of a BaseState b: the base motion for every stage of a step."""
        return self._table(np.array([[*_as3(b.omega_b), *_as3(b.omega_b_dot)]]))

    def _camera_from_inertial(self):
        """C_by(θ) C_by(base angles), inertial → camera, 9 floats row by row."""
        angles, turn = self._base_turn
        base_angles = self.base_state().angles_rad
        if base_angles is not angles:
            turn = _turn_ypz(_IDENTITY9, _as3(base_angles))
            self._base_turn = (base_angles, turn)
        return _turn_ypz(turn, _as3(self.theta))


def _same(x):
    return x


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
