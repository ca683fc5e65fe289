"""Holding the boresight still while the turntable moves the base (pointing-accuracy, isolation): the
references of the hold (every axis's frame at inertial angle 0), which autocollimator component is
each axis's residual, and moving a turntable axis to a target under the loop."""

from __future__ import annotations

from arssp_hil.errors import DeviceTimeout
from arssp_hil.protocols.references import zero
from arssp_hil.units import rad_to_deg

REFS = (zero, zero, zero)
RESIDUAL_COMPONENT = {"pitch": 0, "roll": 1}  # autocollimator X ↔ pitch, Y ↔ roll
POLL_CYCLES = 20  # turntable status is polled every 20 ms of bench time


def move_axis(loop, tt, axis, target_rad, rate_rad_s, dt_s):
    """Command the turntable axis to target and run the loop until it reports in position, every
    POLL_CYCLES cycles asked through the session's `TurntableQueue` (`tt`): the start angle, the
    move and each status read split phase, so no realtime cycle waits for the line."""
    start = tt.query("position", axis)
    tt.setting("move_to", axis, target_rad, rate_rad_s)
    status, since = None, 0
    while not (status is not None and status.done and status.value["in_position"]):
        loop.run(1, REFS)
        since += 1
        if start.done:
            budget = int((abs(target_rad - start.value) / rate_rad_s + 2.0) / dt_s)
            if loop.cycle - start.cycle > budget:
                raise DeviceTimeout(f"turntable {axis} axis not in position at {rad_to_deg(target_rad):.3f}° "
                                    f"after {budget * dt_s:.1f} s of bench time")
        if since >= POLL_CYCLES and (status is None or status.done):  # one status read asked at a time
            status, since = tt.query("status", axis), 0
