"""Per-axis signals and the axis's nominal model θ'' = A(θ') + B u (SPEC §3, the SMC's model).

The nominal model is the axis alone, at zero angles, with the static motor law (L = 0):
`T = n k_t (u − k_e n θ')/R − b_m θ'`, so `B = n k_t/(R J)` and `A = −(n² k_t k_e/R + b_m) θ'/J`.
J is the zero-angle diagonal of the inertia matrix M (SPEC §2): roll Jry+Jpy+Jyy, pitch Jpx+Jyx,
azimuth Jyz. Coupling, friction and base motion are what the model leaves out.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import NamedTuple

from arssp_hil import AXES
from arssp_hil.control.knowledge import controller_model
from arssp_hil.errors import UsageError


class AxisRef(NamedTuple):
    """One axis's reference: angle, rate and acceleration (rad, rad/s, rad/s²)."""

    angle_rad: float
    rate_rad_s: float
    accel_rad_s2: float


class AxisMeas(NamedTuple):
    """One axis's measured controlled variable and its rate (rad, rad/s)."""

    angle_rad: float
    rate_rad_s: float


@dataclass(frozen=True)
class AxisNominal:
    """Axis inertia and motor constants; `A(rate)` and `B` of θ'' = A + B u."""

    J_kg_m2: float
    n: float
    k_t: float
    k_e: float
    R_ohm: float
    b_m: float

    @property
    def B(self) -> float:
        """Acceleration per volt, rad/s² per V."""
        return self.n * self.k_t / (self.R_ohm * self.J_kg_m2)

    @property
    def damping_per_s(self) -> float:
        """Back-EMF plus viscous damping over inertia, 1/s: A = −damping_per_s · θ'."""
        return (self.n * self.n * self.k_t * self.k_e / self.R_ohm + self.b_m) / self.J_kg_m2

    def A(self, rate_rad_s: float) -> float:
        """The drift term of θ'' = A + B u at axis rate `rate_rad_s`, rad/s²."""
        return -self.damping_per_s * rate_rad_s

    def without_back_emf(self) -> "AxisNominal":
        """The same axis with k_e = 0: for use when another block (the decoupler) cancels back-EMF."""
        return replace(self, k_e=0.0)

    @classmethod
    def from_profile(cls, data: dict, axis: str) -> "AxisNominal":
        """The nominal model of `axis` ('roll', 'pitch', 'azimuth') from a validated profile dict's
        controller model (`knowledge.controller_model`: `model:`, never `plant:` itself)."""
        if axis not in AXES:
            raise UsageError(f"unknown axis {axis!r}; known axes: {', '.join(AXES)}")
        model = controller_model(data)
        inertia = model["inertia_kg_m2"]
        _, j_ry, _ = inertia["roll"]
        j_px, j_py, _ = inertia["pitch"]
        j_yx, j_yy, j_yz = inertia["azimuth"]
        J = {"roll": j_ry + j_py + j_yy, "pitch": j_px + j_yx, "azimuth": j_yz}[axis]
        motor = model["motors"][axis]
        return cls(J_kg_m2=float(J), n=float(motor["n"]), k_t=float(motor["k_t"]),
                   k_e=float(motor["k_e"]), R_ohm=float(motor["R_ohm"]), b_m=float(motor["b_m"]))


def axis_nominals(data: dict) -> list[AxisNominal]:
    """The nominal models of the three axes (roll, pitch, azimuth) of a validated profile dict."""
    return [AxisNominal.from_profile(data, axis) for axis in AXES]
