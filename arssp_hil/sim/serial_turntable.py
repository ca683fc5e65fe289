"""Virtual two-axis turntable on a pty, speaking drivers/turntable_commands.yaml (SPEC §4).

The service thread answers every command line at once; motion happens only in `advance(dt_s)`,
called by the rig once per control cycle (before the plant's step over the same period), so the table
moves in the bench's virtual time; `base_state_within(fraction)` gives the table top at any moment
of that period (the motion is continuous: the rate linear within each substep, the angle its
integral). Position
and rate reads report the encoder; `base_state()` gives the true motion of the table top (encoder plus
the rotation-accuracy error) as the plant's base motion: outer axis = roll, inner axis = pitch, base
angles [roll, pitch, 0] in the gimbal's Y–X–Z sequence. Motion state is shared under one lock.

Decisions where the SPEC is silent: the twin's maximum rate is exactly Table 1's 90°/s; the interlock
is open at power-up (the operator, or a bench the profile allows to arm remotely, closes it);
opening it brings every axis to OFF (braking to rest); a demand needs its mode (POS/RATE/SINE) and a
closed interlock; the sine runs about the angle the axis
had when SINE was commanded, and is refused when its peak, peak rate or peak acceleration exceeds a
limit; a non-zero rate (or slew rate) below the 0.01°/s minimum is refused.

Hold jitter (`dither_rad`, the profile's `sensors.turntable_dither_arcsec`): a real table's encoder
does not read one constant angle at rest — its servo holds the axis within a count or so. The twin's
reported angle (`POS?`) is the encoder's plus −1, 0 or +1 times `dither_rad`, drawn once per control
period and axis from a stream seeded by `seed` (so lockstep stays bit-identical, however often and
whenever the angle is read); the table top itself (`base_state()`) and the status bits do not see it.

Fault hooks: `open_interlock()` — the enclosure door opens: the interlock opens and stays open
(`ILK CLOSE` is refused with error 201 while the door is open, as a real interlock cannot be armed
then); `garble_replies(count, n_bytes)` — the next `count` commands
each get one reply replaced by a line of `n_bytes` high-bit noise bytes (every other reply, so the
driver's resend of that command is answered cleanly; the command itself is carried out);
`go_silent(commands)` — the next `commands` command lines (0: all from now on) are lost unanswered
and not carried out.
"""

import math
import threading

import numpy as np

from arssp_hil import __version__
from arssp_hil.drivers.serial_tables import TurntableTable, turntable_table
from arssp_hil.model.base_motion import euler_base_state
from arssp_hil.units import arcsec_to_rad, deg_to_rad, rad_to_deg

from .serial_pty import PtyDevice
from .serial_turntable_axis import TurntableAxis
from .twins import TurntableTwinBase


class _Refused(Exception):
    def __init__(self, code: int, message: str):
        super().__init__(message)
        self.code = code


class TurntableTwin(TurntableTwinBase):
    """The turntable's virtual twin. `slave_path` is the port to open; `close()` ends it."""

    DITHER_BLOCK = 1024  # control periods of hold jitter drawn at a time

    def __init__(self, seed: int = 0, baudrate: int = 115200, framing: tuple[int, str, int] | None = None,
                 table: TurntableTable | None = None, dither_rad: float = 0.0):
        self.table = table or turntable_table()
        limits = self.table.limits
        self._angle_limit_deg = float(limits["angle_deg"])
        self._max_rate_deg_s = float(limits["max_rate_deg_s"])
        self._min_rate_deg_s = float(limits["min_rate_deg_s"])
        self._accel_deg_s2 = float(limits["accel_deg_s2"])
        phases = np.random.default_rng(seed).uniform(0.0, 2.0 * math.pi, size=len(self.table.axis_names))
        self._axes = {
            number: TurntableAxis(
                angle_limit_rad=deg_to_rad(self._angle_limit_deg),
                max_rate_rad_s=deg_to_rad(self._max_rate_deg_s),
                accel_rad_s2=deg_to_rad(self._accel_deg_s2),
                accuracy_rad=arcsec_to_rad(float(limits["accuracy_arcsec"])),
                in_position_rad=deg_to_rad(float(limits["in_position_deg"])),
                error_phase_rad=float(phase),
            )
            for number, phase in zip(sorted(self.table.axis_names), phases)
        }
        self._lock = threading.Lock()
        self._base_state = None   # the table top's BaseState, until the next advance or command
        self._advanced_to = None  # each axis's (angle, rate, acceleration) after the last advance
        self.t_s = 0.0
        self.advances = 0         # advance() calls so far
        self.interlock_open = self.table.power_up_interlock == self.table.interlock_words["open"]
        self.door_open = False  # `open_interlock()`: the interlock cannot be closed
        self.lines_answered = 0
        self.errors_sent = 0
        self.garbage_replies_sent = 0
        self.lines_ignored = 0
        self._garble_left = 0
        self._garble_bytes = 0
        self._garble_this = True
        self._silent_left = 0.0
        self._noise = np.random.default_rng([int(seed), 0x6A])
        self.dither_rad = float(dither_rad)
        self._dither_rng = np.random.default_rng([int(seed), 0x7D])
        self._dither_counts, self._dither_next = [], 0  # a block of draws as lists of ints
        self._dither = dict.fromkeys(self._axes, 0.0)  # this period's hold jitter per axis, rad
        self._pty = PtyDevice("turntable", baudrate, framing or self.table.framing,
                              self.table.max_line_bytes, self._on_line)
        self.slave_path = self._pty.slave_path

    # --- the rig's side -------------------------------------------------------------------------
    def advance(self, dt_s: float) -> None:
        """Move both axes through dt_s of virtual time."""
        with self._lock:
            for axis in self._axes.values():
                axis.advance(self.t_s, dt_s)
            self.t_s += dt_s
            self.advances += 1
            state = [(a.angle_rad, a.rate_rad_s, a.accel_now_rad_s2) for a in self._axes.values()]
            if state != self._advanced_to:  # else the table top's BaseState is the one it had
                self._base_state, self._advanced_to = None, state
            if self.dither_rad:
                self._next_dither()

    def motion(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """True base angles, rates and accelerations [roll, pitch, 0] (rad, rad/s, rad/s²)."""
        with self._lock:
            return self._motion()

    def base_state(self):
        """The table top's motion as the plant's `BaseState`, computed once per advance or command
        (the plant samples it at every stage of its step)."""
        with self._lock:
            if self._base_state is None:
                self._base_state = euler_base_state(*self._motion())
            return self._base_state

    def moved(self) -> bool:
        """Whether the table moved at any moment of the last advance (else its state held throughout)."""
        with self._lock:
            return any(axis.moved() for axis in self._axes.values())

    def base_state_within(self, fraction: float):
        """The table top's `BaseState` at `fraction` (0…1) of the last advance (each axis's rate
        linear within its substeps, the angle its integral); 1 is `base_state()`."""
        if fraction >= 1.0:
            return self.base_state()
        with self._lock:
            roll, pitch = (self._axes[self.table.axis_numbers[name]].true_motion(fraction) for name in ("roll", "pitch"))
        return euler_base_state((roll[0], pitch[0], 0.0), (roll[1], pitch[1], 0.0), (roll[2], pitch[2], 0.0))

    def open_interlock(self) -> None:
        """The enclosure door opens: the interlock opens, every axis brakes to OFF, and the interlock
        cannot be closed again (fault injection)."""
        with self._lock:
            self.door_open = True
            self._do_interlock(self.table.interlock_words["open"])
            self._base_state = None

    def garble_replies(self, count: int, n_bytes: int) -> None:
        """Line noise: one reply in each of the next `count` commands arrives as garbage."""
        with self._lock:
            self._garble_left, self._garble_bytes, self._garble_this = int(count), int(n_bytes), True

    def go_silent(self, commands: int = 0) -> None:
        """Stop answering the next `commands` command lines (0: permanently)."""
        with self._lock:
            self._silent_left = math.inf if commands <= 0 else int(commands)

    def encoder_angles_rad(self) -> dict[str, float]:
        """The angles the table reports (hold jitter included), by axis name."""
        with self._lock:
            return {self.table.axis_names[n]: self._reported_rad(n) for n in self._axes}

    def close(self) -> None:
        self._pty.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _next_dither(self) -> None:
        """This period's hold jitter: −1, 0 or +1 count per axis (module doc)."""
        if self._dither_next == len(self._dither_counts):
            self._dither_counts = self._dither_rng.integers(-1, 2, size=(self.DITHER_BLOCK, len(self._axes))).tolist()
            self._dither_next = 0
        counts = self._dither_counts[self._dither_next]
        self._dither_next += 1
        self._dither = {n: float(c) * self.dither_rad for n, c in zip(self._axes, counts)}

    def _reported_rad(self, number: int) -> float:
        return self._axes[number].angle_rad + self._dither[number]

    def _motion(self):
        roll, pitch = (self._axes[self.table.axis_numbers[name]].true_motion() for name in ("roll", "pitch"))
        return (np.array([roll[0], pitch[0], 0.0]), np.array([roll[1], pitch[1], 0.0]),
                np.array([roll[2], pitch[2], 0.0]))

    # --- the wire side --------------------------------------------------------------------------
    def _on_line(self, raw: bytes) -> None:
        with self._lock:
            if self._silent_left:
                self._silent_left -= 1
                self.lines_ignored += 1
                return
        try:
            reply = self._answer(raw)
        except _Refused as refusal:
            self.errors_sent += 1
            reply = self.table.error.format(code=refusal.code, message=str(refusal))
        self.lines_answered += 1
        self._pty.write(self._garbled() or self.table.encode(reply))

    def _garbled(self) -> bytes | None:
        """This reply's garbage line while a garble burst lasts (every other reply), else None."""
        with self._lock:
            if not self._garble_left:
                return None
            garble, self._garble_this = self._garble_this, not self._garble_this
            if not garble:
                return None
            self._garble_left -= 1
            self.garbage_replies_sent += 1
            noise = bytes(self._noise.integers(0x80, 0x100, self._garble_bytes, dtype=np.uint8))
        return noise + self.table.terminator.encode(self.table.encoding)

    def _refuse(self, meaning: str, detail: str) -> _Refused:
        return _Refused(self.table.error_code(meaning), detail)

    def _answer(self, raw: bytes) -> str:
        if len(raw) > self.table.max_line_bytes:
            raise self._refuse("bad arguments", f"line longer than {self.table.max_line_bytes} bytes")
        try:
            line = raw.decode(self.table.encoding).strip().upper()
        except UnicodeDecodeError:
            raise self._refuse("unknown command", "not ASCII") from None
        keyword = line.split(" ", 1)[0]
        command = self.table.by_keyword.get(keyword)
        if command is None:
            raise self._refuse("unknown command", f"unknown command {keyword[:16]}")
        fields = command.send.parse(line)
        if fields is None:
            raise self._refuse("bad arguments", f"{keyword} takes {', '.join(command.send.fields) or 'none'}")
        args = {name: self._convert(name, text) for name, text in fields.items()}
        with self._lock:
            result = getattr(self, f"_do_{command.name}")(**args)
            self._base_state = None
        return self.table.ok if command.reply is None else command.reply.format(**result)

    def _convert(self, name: str, text: str):
        kind = self.table.field_types[name]
        try:
            if kind == "int":
                value = int(text)
            elif kind == "float":
                value = float(text)
                if not math.isfinite(value):
                    raise ValueError(text)
            else:
                value = text.strip()
        except ValueError:
            raise self._refuse("bad arguments", f"{name} {text[:16]!r} is not a {kind}") from None
        if name == "axis" and value not in self._axes:
            raise self._refuse("unknown axis", f"axis {value}")
        return value

    def _motion_allowed(self, axis: int) -> TurntableAxis:
        if self.interlock_open:
            raise self._refuse("interlock open", "motion refused while the interlock is open")
        return self._axes[axis]

    def _needs_mode(self, axis: TurntableAxis, mode: str) -> None:
        if axis.mode != mode:
            raise self._refuse("axis not in the mode this demand needs", f"needs MODE {mode}, axis is {axis.mode}")

    def _beyond(self, what: str, value: float, limit: float, unit: str) -> _Refused:
        return self._refuse("demand beyond limit", f"{what} {value:.6f} {unit} beyond limit {limit:.6f} {unit}")

    def _check_rate(self, what: str, rate_deg_s: float) -> None:
        if abs(rate_deg_s) > self._max_rate_deg_s:
            raise self._beyond(what, rate_deg_s, self._max_rate_deg_s, "deg/s")
        if 0.0 < abs(rate_deg_s) < self._min_rate_deg_s:
            raise self._refuse("demand beyond limit",
                               f"{what} {rate_deg_s:.6f} deg/s below minimum rate {self._min_rate_deg_s:.6f} deg/s")

    def _do_identify(self):
        return {"maker": "ARSSP-HIL", "model": "TURNTABLE-TWIN-2AX", "serial": "SIM0001", "firmware": __version__}

    def _do_set_mode(self, axis, mode):
        if mode not in self.table.modes:
            raise self._refuse("bad arguments", f"mode {mode[:8]} not one of {'/'.join(self.table.modes)}")
        target = self._axes[axis] if mode == "OFF" else self._motion_allowed(axis)
        target.set_mode(mode, self.t_s)

    def _do_get_mode(self, axis):
        return {"mode": self._axes[axis].mode}

    def _do_position(self, axis, angle_deg):
        target = self._motion_allowed(axis)
        self._needs_mode(target, "POS")
        if abs(angle_deg) > self._angle_limit_deg:
            raise self._beyond("position demand", angle_deg, self._angle_limit_deg, "deg")
        target.target_rad = deg_to_rad(angle_deg)

    def _do_rate(self, axis, rate_deg_s):
        target = self._motion_allowed(axis)
        self._needs_mode(target, "RATE")
        self._check_rate("rate demand", rate_deg_s)
        target.rate_demand_rad_s = deg_to_rad(rate_deg_s)

    def _do_sine(self, axis, amplitude_deg, frequency_hz):
        target = self._motion_allowed(axis)
        self._needs_mode(target, "SINE")
        if amplitude_deg < 0.0 or frequency_hz <= 0.0:
            raise self._refuse("bad arguments", "amplitude must be >= 0 and frequency > 0")
        omega = 2.0 * math.pi * frequency_hz
        peak_deg = abs(rad_to_deg(target.angle_rad)) + amplitude_deg
        if peak_deg > self._angle_limit_deg:
            raise self._beyond("sine peak", peak_deg, self._angle_limit_deg, "deg")
        if amplitude_deg * omega > self._max_rate_deg_s:
            raise self._beyond("sine peak rate", amplitude_deg * omega, self._max_rate_deg_s, "deg/s")
        if amplitude_deg * omega**2 > self._accel_deg_s2:
            raise self._beyond("sine peak acceleration", amplitude_deg * omega**2, self._accel_deg_s2, "deg/s2")
        target.start_sine(deg_to_rad(amplitude_deg), omega, self.t_s)

    def _do_slew_rate(self, axis, rate_deg_s):
        if rate_deg_s <= 0.0:
            raise self._refuse("bad arguments", "slew rate must be > 0")
        self._check_rate("slew rate", rate_deg_s)
        self._axes[axis].slew_rate_rad_s = deg_to_rad(rate_deg_s)

    def _do_read_position(self, axis):
        return {"angle_deg": f"{rad_to_deg(self._reported_rad(axis)):.6f}"}

    def _do_read_rate(self, axis):
        return {"rate_deg_s": f"{rad_to_deg(self._axes[axis].rate_rad_s):.6f}"}

    def _do_read_status(self, axis):
        target = self._axes[axis]
        flags = {
            "enabled": target.mode != "OFF",
            "in_position": target.in_position(),
            "moving": target.rate_rad_s != 0.0,
            "at_limit": target.at_limit(),
            "interlock_open": self.interlock_open,
        }
        return {"bits": sum(1 << self.table.status_bits[name] for name, on in flags.items() if on)}

    def _do_read_limits(self, axis):
        lim = self._angle_limit_deg
        return {"min_deg": f"{-lim:.6f}", "max_deg": f"{lim:.6f}",
                "max_rate_deg_s": f"{self._max_rate_deg_s:.6f}", "accel_deg_s2": f"{self._accel_deg_s2:.6f}"}

    def _do_interlock(self, state):
        words = self.table.interlock_words
        if state == words["open"]:
            self.interlock_open = True
            for target in self._axes.values():
                target.set_mode("OFF", self.t_s)
        elif state == words["close"]:
            if self.door_open:
                raise self._refuse("interlock open", "enclosure door open: the interlock cannot be armed")
            self.interlock_open = False
        else:
            raise self._refuse("bad arguments", f"ILK takes {words['open']} or {words['close']}")

    def _do_read_interlock(self):
        words = self.table.interlock_words
        return {"state": words["open"] if self.interlock_open else words["closed"]}

    def _do_stop(self):
        for target in self._axes.values():
            target.set_mode("OFF", self.t_s)
