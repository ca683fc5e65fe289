"""The jog's last check: the turntable's axis against the platform's axis of the same name.

With every drive at zero demand, the table turns the jogged axis at `TABLE_RATE_RAD_S` (RATE mode,
through the run's `TurntableQueue`: the interlock armed first as a run arms it, no cycle waiting
for a line in realtime). The platform sees its base turn in its own sensors: the gyro gives the
frame's inertial rate, the encoder the frame's angle against the base, so gyro − encoder rate is the
base's rate about that axis (small angles), whatever the frame itself did. It must have the table's
sign and at least `SEEN_FRACTION` of its rate. Only roll and pitch have a table axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from arssp_hil.runtime.turntable_queue import TurntableQueue

TABLE_AXES = ("roll", "pitch")
TABLE_RATE_RAD_S = math.radians(2.0)
SEEN_FRACTION = 0.5  # the base rate the platform sees, at least this fraction of the table's
MIN_SECONDS = 0.2


@dataclass(frozen=True)
class TableResult:
    """The table's commanded rate and the base rate the platform saw (rad/s), the verdict."""

    axis: str
    table_rate_rad_s: float
    base_rate_rad_s: float
    verdict: str


def judge_table(axis: str, table_rate: float, base_rate: float) -> str:
    """`ok` or the one-line reason the table's axis and the platform's do not agree."""
    seen = f"{math.degrees(base_rate):+.3f} °/s against the table's {math.degrees(table_rate):+.3f} °/s"
    if abs(base_rate) < SEEN_FRACTION * abs(table_rate):
        return (f"the platform's {axis} does not see the turntable's {axis} turn ({seen}): check which table "
                f"axis is under which platform axis (the command table's axes) and the mounting")
    if np.sign(base_rate) != np.sign(table_rate):
        return (f"turntable {axis} turns the platform's base about -{axis} ({seen}): the table's and the "
                f"platform's {axis} point opposite ways — mount the platform so they agree or reverse the "
                f"table axis's direction at its controller (no profile key holds the table's sign)")
    return "ok"


class TableCheck:
    """The table phase of a jog of `axis`: `cycles` cycles of `dt_s` on `driver` (the turntable's
    `TurntableDriver`); `remote` arming as the profile allows, `wait` for each reply in lockstep."""

    def __init__(self, axis: str, driver, remote: bool, wait: bool, dt_s: float, cycles: int,
                 accel_rad_s2: float):
        self.axis, self.dt_s, self.cycles = axis, dt_s, cycles
        self.queue = TurntableQueue(driver, wait=wait)
        self._remote = remote
        self._settle_cycles = int(math.ceil(2 * TABLE_RATE_RAD_S / accel_rad_s2 / dt_s))  # twice the ramp
        self._moving = None  # the Reply of the rate demand
        self._window = []  # (encoder, gyro) per cycle once the table turns at its rate
        self.cycle = 0  # `TurntableQueue`'s hooks read the loop's cycle

    def before_sync(self, k: int) -> None:
        """Cycle `k` of the phase is about to start: the table's reply taken (its first: the demands
        queued)."""
        self.cycle = k
        if k == 0:
            self.queue.arm_interlock(self._remote)
            self.queue.setting("set_mode", self.axis, "RATE")
            self._moving = self.queue.setting("set_rate", self.axis, TABLE_RATE_RAD_S)
        self.queue.before_sync(self)

    def after_io(self, encoder_rad: float, gyro_rad_s: float) -> None:
        """The cycle's readings of the axis; the next line to the table written."""
        if self._moving.done and self.cycle - self._moving.cycle >= self._settle_cycles:
            self._window.append((encoder_rad, gyro_rad_s))
        self.queue.after_io(self)

    def result(self) -> TableResult:
        if len(self._window) < 2:
            return TableResult(self.axis, TABLE_RATE_RAD_S, 0.0, f"turntable {self.axis}: not at its rate "
                               f"within the check's {self.cycles * self.dt_s:g} s (raise --seconds)")
        encoder, gyro = (np.array(column) for column in zip(*self._window))
        duration_s = (len(encoder) - 1) * self.dt_s
        base_rate = float(gyro[1:].mean()) - float(encoder[-1] - encoder[0]) / duration_s
        return TableResult(self.axis, TABLE_RATE_RAD_S, base_rate,
                           judge_table(self.axis, TABLE_RATE_RAD_S, base_rate))
