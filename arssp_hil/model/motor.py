"""Brushless torque motor and gear per axis (SPEC §2, paper eqs. 19–20).

    L i' = u − k_e n θ' − R i          T_motor = n k_t i − b_m θ'

u armature voltage (V), θ' axis rate (rad/s; the motor turns n times faster), i current (A).
With L = 0 (the paper gives none; the profile default) the current is static:
i = (u − k_e n θ')/R. The functions are plain arithmetic, so they take floats or numpy arrays.
"""

from dataclasses import dataclass

from arssp_hil.errors import UsageError


@dataclass(frozen=True)
class MotorParams:
    """One axis: k_t N·m/A, k_e V·s/rad (at the motor), gear ratio n, R_ohm Ω, L_H H, b_m N·m·s/rad."""

    k_t: float
    k_e: float
    n: float
    R_ohm: float
    L_H: float = 0.0
    b_m: float = 0.0

    def __post_init__(self):
        if not self.R_ohm > 0.0:
            raise UsageError(f"MotorParams.R_ohm: must be > 0, got {self.R_ohm}")
        if self.L_H < 0.0 or self.b_m < 0.0:
            raise UsageError(f"MotorParams: L_H and b_m must be >= 0, got {self.L_H}, {self.b_m}")

    @property
    def volts_per_Nm(self) -> float:
        """R/(n k_t): the voltage that gives 1 N·m at the axis with the axis at rest (static current)."""
        return self.R_ohm / (self.n * self.k_t)


def static_current_A(p, u_V, rate_rad_s):
    """i = (u − k_e n θ')/R, the current when L = 0 (or in steady state)."""
    return (u_V - p.k_e * p.n * rate_rad_s) / p.R_ohm


def current_rate_A_s(p, u_V, rate_rad_s, current_A):
    """i' = (u − k_e n θ' − R i)/L for L > 0."""
    return (u_V - p.k_e * p.n * rate_rad_s - p.R_ohm * current_A) / p.L_H


def axis_torque_Nm(p, current_A, rate_rad_s):
    """T_motor = n k_t i − b_m θ' at the axis."""
    return p.n * p.k_t * current_A - p.b_m * rate_rad_s
