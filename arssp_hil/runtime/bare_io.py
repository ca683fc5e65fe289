"""The bare-model cycle I/O: the plant stepped directly, no buses, exact measurements.

It keeps the virtual stack's timing exactly: the voltage computed in cycle k is applied at SYNC k+1
for one period, and the measurements of cycle k+1 are taken after that step. So bare and full-stack
runs differ only by what the buses add (quantization, noise, frames), not by a delay.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class CycleSample:
    """What the bench reads in one cycle (the same fields the CAN facade returns)."""

    encoder_rad: np.ndarray
    gyro_rad_s: np.ndarray
    current_A: np.ndarray
    missing: tuple = ()


class BareIO:
    """Cycle I/O straight onto a `Plant`: sync() steps it with the last voltages."""

    def __init__(self, plant):
        self.plant = plant
        self.cycle = 0
        self._u_V = np.zeros(3)

    def sync(self) -> int:
        self.plant.step(self._u_V)
        self.cycle += 1
        return self.cycle

    def collect(self, cycle: int) -> CycleSample:
        return CycleSample(self.plant.encoder_angles(), self.plant.gyro_rates(), np.array(self.plant.current_A))

    def send_voltages(self, u_V, targets=None) -> None:
        """`targets` (for prescribed axes) is not needed: the bare plant has the prescription itself."""
        self._u_V = np.array(u_V, dtype=float)

    def quick_stop(self) -> None:
        self._u_V = np.zeros(3)

    def close(self) -> None:
        pass
