"""Cross-feedback decoupling (paper section 3.3, Figure 5; SPEC §3 `decoupler`).

Each period, from the measured θ, θ' (encoders) and ω_b (from the gyros, SPEC §2), and the
filtered derivatives θ'' and ω_b' (backward difference through a first-order low-pass at
`derivative_filter_hz`), the nominal model gives each axis's coupling torque

    τ_c,i = h_i(θ, θ', ω_b, ω_b') + Σ_{j≠i} M_ij(θ) θ''_j

(interaxle and base coupling, and the inertia the other axes' accelerations put on axis i), and the
decoupler adds the voltage that supplies it, u_i = R_i/(n_i k_t,i) · τ_c,i, plus the back-EMF
k_e,i n_i θ'_i when `back_emf` (the motor then acts as a pure torque source to the controllers; build
their nominal models without back-EMF, see `AxisNominal.without_back_emf`). The first period after
`reset()` has no history: its derivatives are zero.

`inertial=True` is the decoupler for controllers that hold each frame's inertial angle φ_i
(pointing, `ControlLaw(measure="inertial")`). φ_i'' = θ_i'' + c_i, c_i the frame's carried
acceleration (its inertial acceleration about its own axis less its joint's: the base's and the outer
joints' share, `kinematics._carried`, from θ, θ', the filtered θ'' and ω_b, ω_b'), so
T_i = M_ii φ_i'' + [h_i + Σ_{j≠i} M_ij θ''_j − M_ii c_i] and the decoupler supplies the bracket: what
axis i needs for its frame to stand still in inertial space while the base and the other joints move
as they do (a frame carried by its base's acceleration about its own axis needs nothing). Back-EMF
stays on the joint rate θ' (the motor's physics). docs/control.md "The inertial decoupler".
"""

from __future__ import annotations

import numpy as np

from arssp_hil.control.pid import lowpass_gain
from arssp_hil.errors import UsageError
from arssp_hil.model.dynamics import GimbalDynamics
from arssp_hil.model.motor import MotorParams

_NONE_CARRIED = (0.0, 0.0, 0.0)


class CrossFeedbackDecoupler:
    """u_V = R/(n k_t) (h + M_offdiag θ'' [− diag(M) c if inertial]) [+ k_e n θ'], per axis;
    works on floats for speed."""

    def __init__(self, nominal: GimbalDynamics, motors, dt_s: float,
                 derivative_filter_hz: float, back_emf: bool = True, inertial: bool = False):
        motors = list(motors)
        if len(motors) != 3 or not all(isinstance(m, MotorParams) for m in motors):
            raise UsageError("CrossFeedbackDecoupler motors: expected three MotorParams "
                             "(roll, pitch, azimuth)")
        self.nominal = nominal
        self.dt_s = float(dt_s)
        self.back_emf = bool(back_emf)
        self.inertial = bool(inertial)
        self._a = lowpass_gain(self.dt_s, derivative_filter_hz)
        self._volt_per_Nm = tuple(m.volts_per_Nm for m in motors)
        self._emf = tuple((m.k_e * m.n if self.back_emf else 0.0) for m in motors)
        self.reset()

    def reset(self) -> None:
        """Forget the derivative filters' history."""
        self._prev_rate = None
        self._prev_wb = None
        self._qdd = [0.0, 0.0, 0.0]
        self._wbd = [0.0, 0.0, 0.0]
        self._coupling = (0.0, 0.0, 0.0)

    @property
    def theta_ddot(self) -> np.ndarray:
        """The filtered axis accelerations θ'' of the last step, rad/s²."""
        return np.array(self._qdd)

    @property
    def omega_b_dot(self) -> np.ndarray:
        """The filtered base acceleration ω_b' of the last step, rad/s²."""
        return np.array(self._wbd)

    @property
    def coupling_Nm(self) -> np.ndarray:
        """The coupling torques τ_c of the last step, N·m."""
        return np.array(self._coupling)

    def step(self, theta, theta_dot, omega_b) -> np.ndarray:
        """The decoupling voltages (3,) for this period's measurements, V."""
        return np.array(self.voltages(_floats(theta), _floats(theta_dot), _floats(omega_b)))

    def voltages(self, q, qd, wb) -> tuple:
        """`step` on sequences of three Python floats (θ, θ', ω_b), the voltages as a tuple."""
        qdd, wbd = self._qdd, self._wbd
        if self._prev_rate is not None:
            a, inv_dt = self._a, 1.0 / self.dt_s
            pq, pw = self._prev_rate, self._prev_wb
            for i in range(3):
                qdd[i] += a * ((qd[i] - pq[i]) * inv_dt - qdd[i])
                wbd[i] += a * ((wb[i] - pw[i]) * inv_dt - wbd[i])
        self._prev_rate, self._prev_wb = qd, wb
        if self.inertial:
            h, m, c = self.nominal.bias_mass_rows_carried(q, qd, qdd, wb, wbd)
        else:  # the paper's: no carried accelerations (x − M_ii·0.0 is x, bit for bit)
            (h, m), c = self.nominal.bias_and_mass_rows(q, qd, wb, wbd), _NONE_CARRIED
        (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = m
        tau = (h[0] + m01 * qdd[1] + m02 * qdd[2] - m00 * c[0],
               h[1] + m10 * qdd[0] + m12 * qdd[2] - m11 * c[1],
               h[2] + m20 * qdd[0] + m21 * qdd[1] - m22 * c[2])
        self._coupling = tau
        k, emf = self._volt_per_Nm, self._emf
        return (k[0] * tau[0] + emf[0] * qd[0], k[1] * tau[1] + emf[1] * qd[1],
                k[2] * tau[2] + emf[2] * qd[2])


def _floats(x):
    """A 3-vector as a tuple of Python floats."""
    if isinstance(x, np.ndarray):
        return tuple(x.tolist())
    return (float(x[0]), float(x[1]), float(x[2]))
