"""`arssp-hil rig jog AXIS`: the first motion on a rig, one axis at a time, with its sign checks.

Before anything starts it refuses what a run refuses (on an external backend, a CAN channel not
found) and warns where a run warns (lockstep against wall-clock devices). The backend opens as a
run's does (`open_backend`: the same start-up, heartbeat consumers armed, drives enabled last) and
every exit leaves the drives in the safe state (`Backend.safe_stop`, then `close`). Open loop: AXIS
gets `torque_limit_pct` % of its `voltage_limit_V` (on a CST drive the torque that voltage gives,
`BenchCan.send_voltages`) for a quarter of the time, then nothing, then the negative of it, then
nothing; the other axes get zero demand throughout. A pulse ends for good once the axis leaves its
travel window, `TRAVEL_FRACTION` of its `limits_deg` (`travel_window_rad`), or, begun outside it
(the last pulse's coast), gets further out than it has been since it began.

Per pulse, on the encoder rate (angle change over the pulse / its duration: cycles × period in
lockstep, the monotonic clock in realtime, where the devices keep wall time) and the axis's gyro
(mean over the pulse; the base rate, ~0 on a still base, is not subtracted):
(a) the encoder rate has the command's sign; (b) the gyro rate has the encoder rate's sign; then
(c) the turntable's axis of the same name against the platform's (roll, pitch: `table_check.py`). A
mismatch, or an axis that does not move, is `SignMismatch` (exit 3) naming what to flip: a sensor's
sign is the profile key `devices.sensor_boards.encoder_sign.AXIS` / `gyro_sign.AXIS` (±1, applied
as each board frame is decoded), the motor's is the drive's.
"""

from __future__ import annotations

import math
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from arssp_hil import AXES
from arssp_hil.errors import OperatorStop, SafetyTrip, UsageError
from arssp_hil.protocols.runner import RunOptions
from arssp_hil.runtime.backend import open_backend
from arssp_hil.runtime.pacing import default_pacing, lockstep_warning, make_pacer
from arssp_hil.runtime.presence import refuse_missing
from arssp_hil.runtime.turntable_queue import remote_arming

from .table_check import MIN_SECONDS as TABLE_MIN_SECONDS
from .table_check import TABLE_AXES, TableCheck, TableResult

TRAVEL_FRACTION = 0.25  # a pulse stops once the axis has moved this fraction of its nearer limit
MIN_TRAVEL_RAD = 1e-4  # less than this over a pulse (≈ 21″) is "did not move"
GYRO_SEEN_FRACTION = 0.2  # a gyro rate below this fraction of the encoder rate does not see the motion
MAX_SECONDS = 60.0
MIN_CYCLES_PER_PULSE = 10

# The profile keys a sign fix goes into (+1 / -1 per axis, applied as each board frame is decoded)
ENCODER_SIGN_KEY = "devices.sensor_boards.encoder_sign.{axis}"
GYRO_SIGN_KEY = "devices.sensor_boards.gyro_sign.{axis}"


class SignMismatch(SafetyTrip):
    """A jog found a sign convention wrong, or the axis did not move."""


@dataclass(frozen=True)
class Pulse:
    """One pulse's result: the command (V), the encoder and gyro rates (rad/s), the verdict."""

    axis: str
    command_V: float
    encoder_rate_rad_s: float
    gyro_rate_rad_s: float
    verdict: str


def check_args(axis: str, torque_limit_pct: float, seconds: float, dt_s: float) -> None:
    """UsageError (exit 2) for an unknown axis, a percentage outside (0, 100], or a duration too
    short for four phases of `MIN_CYCLES_PER_PULSE` cycles or longer than `MAX_SECONDS`."""
    if axis not in AXES:
        raise UsageError(f"unknown axis {axis!r}; known: {', '.join(AXES)}")
    if not (math.isfinite(torque_limit_pct) and 0.0 < torque_limit_pct <= 100.0):
        raise UsageError(f"--torque-limit {torque_limit_pct:g}: must be a percentage in (0, 100]")
    shortest = 4 * MIN_CYCLES_PER_PULSE * dt_s
    if not (math.isfinite(seconds) and shortest <= seconds <= MAX_SECONDS):
        raise UsageError(f"--seconds {seconds:g}: must be between {shortest:g} and {MAX_SECONDS:g}")


def judge(axis: str, command_V: float, encoder_rate: float, gyro_rate: float, duration_s: float,
          signs: tuple[int, int] = (1, 1)) -> str:
    """`ok` or the one-line reason a pulse fails (what to flip, and where); `signs`: the profile's
    (encoder, gyro) signs of `axis` the readings were taken with."""
    if abs(encoder_rate) * duration_s < MIN_TRAVEL_RAD:
        return (f"{axis} did not move (encoder {math.degrees(encoder_rate):+.4f} °/s at "
                f"{command_V:+.4g} V): check the drive is enabled and raise --torque-limit")
    encoder_agrees = np.sign(encoder_rate) == np.sign(command_V)
    gyro_seen = abs(gyro_rate) >= GYRO_SEEN_FRACTION * abs(encoder_rate)
    gyro_agrees = gyro_seen and np.sign(gyro_rate) == np.sign(encoder_rate)
    gyro_with_command = gyro_seen and np.sign(gyro_rate) == np.sign(command_V)
    if encoder_agrees and gyro_agrees:
        return "ok"
    if encoder_agrees and not gyro_seen:
        return (f"{axis} gyro does not see the motion ({math.degrees(gyro_rate):+.4f} °/s against the "
                f"encoder's {math.degrees(encoder_rate):+.4f} °/s): check the board's axis and mounting")
    if encoder_agrees:
        return (f"{axis} gyro sign is reversed against its encoder: flip the gyro's sign, set "
                f"{GYRO_SIGN_KEY.format(axis=axis)}: {-signs[1]:+d} (it is {signs[1]:+d})")
    if gyro_with_command:
        return (f"{axis} encoder sign is reversed (the gyro agrees with the command, the encoder does "
                f"not): flip the encoder's sign, set {ENCODER_SIGN_KEY.format(axis=axis)}: {-signs[0]:+d} "
                f"(it is {signs[0]:+d})")
    return (f"{axis} turns against its command (encoder and gyro agree with each other, not with the "
            f"command): flip the motor's direction at the drive (polarity 0x607E or two motor phases; "
            f"the profile has no motor sign key)")


def travel_window_rad(data: dict, axis: str) -> tuple[float, float]:
    """The angles (rad) a pulse keeps `axis` within: `TRAVEL_FRACTION` of its `limits_deg`."""
    low, high = (TRAVEL_FRACTION * math.radians(v) for v in data["axes"][axis]["limits_deg"])
    return low, high


def _phases(n_cycles: int) -> list[int]:
    """The command's sign per cycle: +1 for the first quarter, 0, −1 for the third, 0."""
    q = n_cycles // 4
    return [1] * q + [0] * q + [-1] * q + [0] * (n_cycles - 3 * q)


def _raise_stop(signum, _frame):
    raise OperatorStop(f"{signal.Signals(signum).name} received (operator stop)")


@dataclass(frozen=True)
class JogResult:
    """The two pulses, the pacing used, the pacer's statistics (`pacing.JitterStats.as_dict`), the
    turntable check (None: `table_skipped` says why)."""

    pulses: list
    pacing: str
    loop: dict
    table: TableResult | None = None
    table_skipped: str | None = None  # why the turntable was not checked


def jog(profile, axis: str, torque_limit_pct: float, seconds: float, seed: int = 0,
        pacing: str | None = None, check_command: str = "arssp-hil devices check",
        table: bool = True) -> JogResult:
    """Jog `axis` on `profile`'s devices (`pacing` None: the profile's default), then, with `table`
    and a table axis of that name, the turntable check (`table_check.py`). Before anything starts,
    as a run does: on an external backend every CAN channel (and with the table check every serial
    port) is looked for (`refuse_missing`, `check_command` says why one is missing), and lockstep
    against wall-clock devices is warned about on stderr. SignMismatch (exit 3) after the safe stop
    when any check fails; the drives end in the safe state on every exit."""
    data = profile.data
    dt_s = float(data["sample_time_s"])
    check_args(axis, torque_limit_pct, seconds, dt_s)
    j = AXES.index(axis)
    u_V = torque_limit_pct / 100.0 * float(data["axes"][axis]["voltage_limit_V"])
    low_rad, high_rad = travel_window_rad(data, axis)
    opts = RunOptions(protocol="jog", profile=profile, out_dir=Path("."), pacing=pacing or default_pacing(data),
                      seed=seed, can_log="none")
    if (warning := lockstep_warning(data, opts.pacing)) is not None:
        print(f"arssp-hil: warning: {warning}", file=sys.stderr)
    with_table = table and axis in TABLE_AXES
    if data["backend"] == "external":
        refuse_missing(data, serial=with_table, check_command=check_command)
    signs = _phases(int(round(seconds / dt_s)))
    table_check = None
    windows = {1: [], -1: []}  # per pulse sign: (t_s, encoder, gyro) per cycle it was commanded
    ended = {1: False, -1: False}  # the axis left the travel window during that pulse
    realtime = opts.pacing == "realtime"  # the devices' time is the wall clock's, else cycles × dt
    old = {sig: signal.signal(sig, _raise_stop) for sig in (signal.SIGTERM, signal.SIGHUP)}
    try:
        pacer = make_pacer(opts.pacing, dt_s)
        pacer.prepare()  # before the drives are enabled
        try:
            backend = open_backend(opts, "jog", instruments=with_table)
        except BaseException:
            pacer.stop()
            raise
        try:
            try:
                pacer.start()
                u = np.zeros(3)
                for k, sign in enumerate(signs):
                    pacer.wait()
                    t_s = time.monotonic() if realtime else k * dt_s
                    sample = backend.io.collect(backend.io.sync())
                    theta, rate = float(sample.encoder_rad[j]), float(sample.gyro_rad_s[j])
                    u[j] = 0.0
                    if sign and not ended[sign]:
                        excess = max(0.0, theta - high_rad, low_rad - theta)  # how far outside the window
                        allowed = excess if not windows[sign] else min(allowed, excess)
                        if excess <= allowed:  # inside, or no further out than it has been in this pulse
                            windows[sign].append((t_s, theta, rate))
                            u[j] = sign * u_V
                        else:
                            ended[sign] = True
                    backend.io.send_voltages(u)
                if with_table:
                    table_check = _table_phase(backend, axis, j, data, realtime, dt_s, len(signs), pacer)
            finally:
                try:
                    backend.safe_stop()   # first: nothing after this may keep the drives enabled
                finally:
                    if (summary := backend.stopped_summary()) is not None:
                        print(summary, file=sys.stderr)
                    pacer.stop()
            loop = pacer.stats()
        finally:
            backend.close()
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
    reading_signs = (int((data["devices"]["sensor_boards"].get("encoder_sign") or {}).get(axis, 1)),
                     int((data["devices"]["sensor_boards"].get("gyro_sign") or {}).get(axis, 1)))
    window_deg = f"[{math.degrees(low_rad):+.3g}°, {math.degrees(high_rad):+.3g}°]"
    pulses = [_result(axis, sign * u_V, windows[sign], reading_signs, window_deg, ended[sign]) for sign in (1, -1)]
    table_result = table_check.result() if table_check is not None else None
    failed = [p.verdict for p in pulses if p.verdict != "ok"]
    if table_result is not None and table_result.verdict != "ok":
        failed.append(table_result.verdict)
    if failed:
        raise SignMismatch(failed[0])
    return JogResult(pulses, opts.pacing, loop, table_result,
                     None if with_table else ("--no-table" if axis in TABLE_AXES else "the turntable has no "
                                                                                      f"{axis} axis"))


def _table_phase(backend, axis: str, j: int, data: dict, realtime: bool, dt_s: float, jog_cycles: int,
                 pacer) -> TableCheck:
    """The turntable check's cycles (a quarter of the jog's, at least `table_check.MIN_SECONDS`),
    every drive at zero demand."""
    driver = backend.instruments.turntable
    cycles = max(jog_cycles // 4, int(math.ceil(TABLE_MIN_SECONDS / dt_s)))
    check = TableCheck(axis, driver, remote_arming(data), wait=not realtime, dt_s=dt_s, cycles=cycles,
                       accel_rad_s2=driver.accel_limit_rad_s2)
    zero = np.zeros(3)
    for k in range(cycles):
        pacer.wait()
        check.before_sync(k)
        sample = backend.io.collect(backend.io.sync())
        backend.io.send_voltages(zero)
        check.after_io(float(sample.encoder_rad[j]), float(sample.gyro_rad_s[j]))
    return check


def _result(axis: str, command_V: float, window, signs: tuple[int, int], window_deg: str,
            ended: bool) -> Pulse:
    """A pulse's rates from its cycles' (t_s, encoder, gyro) samples, and its verdict (`ended`: the
    travel window cut it short)."""
    if len(window) < 2 or (ended and len(window) < MIN_CYCLES_PER_PULSE):
        where = f" (it stood at {math.degrees(window[0][1]):+.3g}°)" if window else ""
        return Pulse(axis, command_V, 0.0, 0.0, f"{axis}: the pulse ended after {len(window)} cycles, moving out of "
                     f"the jog's travel window {window_deg} ({TRAVEL_FRACTION:g} of axes.{axis}.limits_deg)"
                     f"{where}: bring the axis nearer 0 or lower --torque-limit")
    t_s, enc, gyro = (np.array(column) for column in zip(*window))
    duration_s = float(t_s[-1] - t_s[0])
    encoder_rate = float(enc[-1] - enc[0]) / duration_s
    gyro_rate = float(gyro[1:].mean())
    return Pulse(axis, command_V, encoder_rate, gyro_rate,
                 judge(axis, command_V, encoder_rate, gyro_rate, duration_s, signs))


def table(result: JogResult, torque_limit_pct: float) -> str:
    """The console table: axis, commanded, encoder rate, gyro rate (°/s), verdict; then the loop's
    pacing and measured SYNC-to-SYNC period."""
    pulses, loop = result.pulses, result.loop
    rows = [("axis", "commanded", "encoder rate", "gyro rate", "verdict")]
    for p in pulses:
        rows.append((p.axis, f"{math.copysign(torque_limit_pct, p.command_V):+g} % ({p.command_V:+.3f} V)",
                     f"{math.degrees(p.encoder_rate_rad_s):+.3f} °/s",
                     f"{math.degrees(p.gyro_rate_rad_s):+.3f} °/s", p.verdict))
    widths = [max(len(r[i]) for r in rows) for i in range(5)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]
    t = result.table
    lines.append(f"turntable axis against platform axis: not checked ({result.table_skipped})" if t is None else
                 f"turntable {t.axis} {math.degrees(t.table_rate_rad_s):+.3f} °/s, the platform's base "
                 f"{math.degrees(t.base_rate_rad_s):+.3f} °/s (gyro − encoder rate): {t.verdict}")
    if loop.get("period_mean_s") is not None:
        misses = f", {loop['deadline_misses']} deadline misses" if result.pacing == "realtime" else ""
        lines.append(f"pacing {result.pacing}: {loop['syncs_paced']} SYNCs, SYNC-to-SYNC period mean "
                     f"{loop['period_mean_s'] * 1e3:.3f} ms, std {loop['period_std_s'] * 1e3:.3f} ms, max "
                     f"{loop['period_max_s'] * 1e3:.3f} ms{misses}")
    return "\n".join(lines)
