"""Stribeck friction with Karnopp stiction at an axis (SPEC §2, paper eqs. 21–22).

Sliding: F = [F_c + (F_m − F_c) e^(−|v|/v_s)] sgn(v) + k_v v (opposes motion; at v → 0 it tends
to ±F_m, the breakaway torque). Sticking (Karnopp): with |v| < α and the driving torque — the
torque the axis bearing must react to hold the axis still — within ±F_m, the axis holds still
(v = 0) and friction equals the driving torque; otherwise it breaks away with friction F_m
opposing the driving torque. How the plant applies this over a step is in `plant`. The functions
on scalar parameters are marked `jitable` (`jit`): the plant's step runs them.
"""

import math
from dataclasses import dataclass

from arssp_hil.errors import UsageError
from arssp_hil.model.jit import jitable


@dataclass(frozen=True)
class StribeckParams:
    """Coulomb F_c_Nm, breakaway F_m_Nm ≥ F_c, Stribeck speed v_s_rad_s, viscous k_v_Nms, band alpha_rad_s."""

    F_c_Nm: float
    F_m_Nm: float
    v_s_rad_s: float
    k_v_Nms: float
    alpha_rad_s: float

    def __post_init__(self):
        if not 0.0 <= self.F_c_Nm <= self.F_m_Nm:
            raise UsageError(f"StribeckParams: need 0 <= F_c_Nm <= F_m_Nm, got "
                             f"{self.F_c_Nm}, {self.F_m_Nm}")
        if not (self.v_s_rad_s > 0.0 and self.alpha_rad_s > 0.0 and self.k_v_Nms >= 0.0):
            raise UsageError("StribeckParams: v_s_rad_s and alpha_rad_s must be > 0, "
                             f"k_v_Nms >= 0, got {self.v_s_rad_s}, {self.alpha_rad_s}, "
                             f"{self.k_v_Nms}")


def sliding_friction_Nm(p, rate_rad_s, sign=None):
    """The Stribeck curve at rate v, signed by sgn(v), or by `sign` (±1) when given."""
    s = (rate_rad_s > 0.0) - (rate_rad_s < 0.0) if sign is None else sign
    return _sliding_friction_Nm(rate_rad_s, s, p.F_c_Nm, p.F_m_Nm, p.v_s_rad_s, p.k_v_Nms)


def sticks(p, rate_rad_s, driving_Nm):
    """Karnopp stick test: |v| < α and |driving torque| ≤ F_m."""
    return _sticks(rate_rad_s, driving_Nm, p.F_m_Nm, p.alpha_rad_s)


@jitable
def _sliding_friction_Nm(rate_rad_s, sign, F_c_Nm, F_m_Nm, v_s_rad_s, k_v_Nms):
    level = F_c_Nm + (F_m_Nm - F_c_Nm) * math.exp(-abs(rate_rad_s) / v_s_rad_s)
    return level * sign + k_v_Nms * rate_rad_s


@jitable
def _sticks(rate_rad_s, driving_Nm, F_m_Nm, alpha_rad_s):
    return abs(rate_rad_s) < alpha_rad_s and abs(driving_Nm) <= F_m_Nm
