"""Sliding-mode control on the axis's nominal model (SPEC §3 `smc`; with a CMAC, `cmac_control.py`).

SMC: e = θ − θ_ref, s = e' + c e, and with θ'' = A(θ') + B u,

    u = (θ_ref'' − c e' − η s/(|s| + δ0 + δ1|e|) − A(θ'))/B,

which on the nominal plant gives s' = −η s/(|s| + δ0 + δ1|e|): outside the boundary layer
|s| ≤ δ0 + δ1|e| the sliding variable falls at least at η/2, so it reaches the layer in finite time
(≤ 2|s(0)|/η), inside it decays exponentially. The smooth switching function replaces sgn(s).

The output splits into the equivalent control (θ_ref'' − c e' − A(θ'))/B, the nominal model's
answer, and the switching term −η s/(|s| + δ0 + δ1|e|)/B, the correction for what the model leaves
out. `correction_V`, what a CMAC beside it learns (`cmac_control.py`), is the switching term inside
the boundary layer λ = δ0 + δ1|e| and the switching term times λ/|s| outside it.
"""

from __future__ import annotations

import math

from arssp_hil.control.nominal import AxisMeas, AxisNominal, AxisRef


class SMC:
    """The sliding-mode law above; `s` keeps the last sliding variable (rad/s), `correction_V` the
    part of the last output a CMAC may learn (module docstring)."""

    def __init__(self, nominal: AxisNominal, c: float, eta: float, delta0: float, delta1: float,
                 output_limit_V: float = math.inf):
        self.nominal = nominal
        self.c, self.eta = float(c), float(eta)
        self.delta0, self.delta1 = float(delta0), float(delta1)
        self.output_limit_V = float(output_limit_V)
        self._inv_B = 1.0 / nominal.B
        self._damping = nominal.damping_per_s
        self.s = self.correction_V = 0.0

    def reset(self) -> None:
        """SMC has no memory beyond the last sliding variable."""
        self.s = self.correction_V = 0.0

    def step(self, ref: AxisRef, meas: AxisMeas) -> float:
        """One control period: the sliding-mode voltage, clipped to ±output_limit_V."""
        e = meas.angle_rad - ref.angle_rad
        e_dot = meas.rate_rad_s - ref.rate_rad_s
        c = self.c
        s = e_dot + c * e
        self.s = s
        layer = self.delta0 + self.delta1 * abs(e)
        switching_V = -self.eta * s / (abs(s) + layer) * self._inv_B
        A = -self._damping * meas.rate_rad_s
        self.correction_V = switching_V if abs(s) <= layer else switching_V * layer / abs(s)
        u = (ref.accel_rad_s2 - c * e_dot - A) * self._inv_B + switching_V
        limit = self.output_limit_V
        return min(limit, max(-limit, u))
