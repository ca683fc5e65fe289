"""A CMAC feedforward beside a feedback controller: `cmac-pid` and `smc-cmac` (SPEC §3, eq. 36).

u = clip(u_n(θ_ref) + u_fb): the CMAC, addressed by the reference angle, gives the feedforward u_n;
the feedback controller (PID or SMC) gives u_fb. After each period the CMAC learns toward
u_n + ε with ε the feedback's *correction* `correction_V` (feedback-error learning), so that what the
correction keeps having to supply at a reference moves into the feedforward:

- PID: the correction is its whole output u_p (it has no model), so the target is the applied u:
  the paper's "traditional CMAC + PID".
- SMC: the correction is only the switching term −η s/(|s| + δ0 + δ1|e|)/B (faded out by λ/|s|
  outside the boundary layer λ = δ0 + δ1|e|: the reaching phase's push is not model error, and
  integrating it winds the CMAC up during a step), not the equivalent control
  (θ_ref'' − c e' − A(θ'))/B. The equivalent control is the nominal model's answer, computed
  exactly each period from the measured rate; a CMAC addressed by the reference angle that learned
  it would integrate its rate-dependent parts into angle feedback. With back-EMF in the model
  (decoupling off) the −A/B term is positive rate feedback of (n² k_t k_e/R + b_m)/(J B); integrated
  by the CMAC it became positive angle feedback, and on paper-2023 (damping 53 /s > c = 30 /s) the
  axis ran away. The switching term is what the model did not explain: at rest under an unmodelled
  torque d it settles at −d/B, and the CMAC integrating it is integral action on s, which drives s,
  and so e, to zero (a stable second-order loop in s for any η_cmac > 0).

Saturation: the CMAC learns only the part of the correction that was applied. When the clip takes
off an excess u − clip(u) of the correction's sign, the correction less that excess is learned (for
the PID the classic rule, target = the applied u), nothing when the excess is larger; when the clip
cuts the other way (the model's share saturated against the correction), the correction is learned
as it is.
"""

from __future__ import annotations

import math

from arssp_hil.control.cmac import CMAC
from arssp_hil.control.nominal import AxisMeas, AxisRef


class CmacControl:
    """u = clip(u_n(θ_ref) + u_fb), the CMAC learning the feedback's `correction_V`; volts."""

    def __init__(self, feedback, cmac: CMAC, output_limit_V: float = math.inf):
        self.feedback, self.cmac = feedback, cmac
        self.output_limit_V = float(output_limit_V)
        self.u_n = 0.0
        self.u_fb = 0.0

    def reset(self) -> None:
        """Reset the feedback controller and forget everything the CMAC learned."""
        self.feedback.reset()
        self.cmac.reset()
        self.u_n = self.u_fb = 0.0

    def step(self, ref: AxisRef, meas: AxisMeas) -> float:
        """One control period; `u_n` and `u_fb` keep the two parts for recording."""
        u_n = self.u_n = self.cmac.output(ref.angle_rad)
        u_fb = self.u_fb = self.feedback.step(ref, meas)
        limit = self.output_limit_V
        u = u_n + u_fb
        applied = min(limit, max(-limit, u))
        correction = self.feedback.correction_V
        excess = u - applied
        if excess * correction > 0.0:  # the clip took (some of) the correction off
            correction = correction - excess if abs(correction) > abs(excess) else 0.0
        self.cmac.learn(u_n + correction)
        return applied
