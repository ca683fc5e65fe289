"""Brushless torque motor and gear per axis (SPEC §2, paper eqs. 19–20).

    L i' = u − k_e n θ' − R i          T_motor = n k_t i − b_m θ'

u armature voltage (V), θ' axis rate (rad/s; the motor turns n times faster), i current (A).
With L = 0 (the paper gives none; the profile default) the current is static:
i = (u − k_e n θ')/R. The functions are plain arithmetic, so they take floats or numpy arrays;
the ones on scalar parameters are marked `jitable` (`jit`): the plant's step runs them.
"""

from dataclasses import dataclass

from arssp_hil.errors import UsageError
from arssp_hil.model.jit import jitable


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
    return _static_current_A(u_V, rate_rad_s, p.k_e, p.n, p.R_ohm)


def current_rate_A_s(p, u_V, rate_rad_s, current_A):
    """i' = (u − k_e n θ' − R i)/L for L > 0."""
    return _current_rate_A_s(u_V, rate_rad_s, current_A, p.k_e, p.n, p.R_ohm, p.L_H)


def axis_torque_Nm(p, current_A, rate_rad_s):
    """T_motor = n k_t i − b_m θ' at the axis."""
    return _axis_torque_Nm(current_A, rate_rad_s, p.k_t, p.n, p.b_m)


@jitable
def _static_current_A(u_V, rate_rad_s, k_e, n, R_ohm):
    return (u_V - k_e * n * rate_rad_s) / R_ohm


@jitable
def _current_rate_A_s(u_V, rate_rad_s, current_A, k_e, n, R_ohm, L_H):
    return (u_V - k_e * n * rate_rad_s - R_ohm * current_A) / L_H


@jitable
def _axis_torque_Nm(current_A, rate_rad_s, k_t, n, b_m):
    return n * k_t * current_A - b_m * rate_rad_s
