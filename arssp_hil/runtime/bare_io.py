"""The bare-model cycle I/O: the plant stepped directly, no buses, the devices' wire values.

It keeps the virtual stack's timing exactly: the voltage computed in cycle k is applied at SYNC k+1
for one period, and the measurements of cycle k+1 are taken after that step. And it reads what the
wire would carry: each axis's sensors through the same `VirtualSensorBoard` the CAN rig uses (bias,
noise from the same seeded stream, faults, DBC quantization and clamp, decoded by cantools'
conversion), the voltage rounded to the RPDO's mV and the current to the TPDO's mA. So in voltage
mode a bare run reproduces the full stack's cycles (docs/decisions/bare-equals-stack.md);
what it leaves out is the frames themselves (loss, delay, counters, EMCY) and the CST mode's
torque conversion.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arssp_hil import AXES
from arssp_hil.sim.can_sensor_board import boards_for, gyro_truth

BOARD_FAULTS = ("stuck-encoder",)  # the board faults the bare model takes (no frames: no mute, no counter)


@dataclass
class CycleSample:
    """What the bench reads in one cycle (the same fields the CAN facade returns)."""

    encoder_rad: np.ndarray
    gyro_rad_s: np.ndarray
    current_A: np.ndarray
    missing: tuple = ()


def wire_mV(u_V) -> np.ndarray:
    """The voltages as the amplifier applies them from RPDO1: rounded to whole mV."""
    return np.array([int(round(float(u) * 1000.0)) * 1e-3 for u in u_V])


def wire_mA(i_A) -> np.ndarray:
    """The currents as TPDO1 reports them: rounded to whole mA."""
    return np.array([int(round(float(i) * 1000)) * 1e-3 for i in i_A])


class BareIO:
    """Cycle I/O straight onto a `Plant`: sync() steps it with the last voltages; `boards` (by axis)
    measure it as the CAN rig's boards do (fault injection acts on them, `inject_fault`)."""

    def __init__(self, plant, data: dict, seed: int):
        self.plant = plant
        self.cycle = 0
        self._u_V = np.zeros(3)
        self.boards = boards_for(data, seed)
        self._gyro_truth = gyro_truth(data.get("sensors", {}))   # the plant method the gyros read

    def sync(self) -> int:
        self.plant.step(self._u_V)
        self.cycle += 1
        return self.cycle

    def collect(self, cycle: int) -> CycleSample:
        angles, rates = self.plant.encoder_angles(), getattr(self.plant, self._gyro_truth)()
        enc, gyro = np.zeros(3), np.zeros(3)
        for j, axis in enumerate(AXES):
            board = self.boards[axis]
            angle_raw, rate_raw, _, _ = board.measure(float(angles[j]), float(rates[j]))
            enc[j], gyro[j] = board.to_si(angle_raw, rate_raw)
        return CycleSample(enc, gyro, wire_mA(self.plant.current_A))

    def send_voltages(self, u_V, targets=None) -> None:
        """`targets` (for prescribed axes) is not needed: the bare plant has the prescription itself."""
        self._u_V = wire_mV(u_V)

    def inject_fault(self, axis: str, kind: str) -> None:
        """A board fault the bare model can take (`BOARD_FAULTS`)."""
        if kind not in BOARD_FAULTS:
            raise ValueError(f"the bare model takes board faults {BOARD_FAULTS}, not {kind!r}")
        self.boards[axis].inject_fault(kind)

    def quick_stop(self) -> None:
        self._u_V = np.zeros(3)

    def close(self) -> None:
        pass
